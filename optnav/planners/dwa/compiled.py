"""The DWA planner on the compiled kernel (``dwa.backend = "numba"``): the JAX planner's interface, no JAX.

:class:`CompiledDWA` has :class:`optnav.planners.dwa.planner.DWA`'s ``plan`` and ``evaluate``
(same inputs, robot frame at planning time; same outputs, as NumPy arrays); every call runs
:func:`optnav.planners.dwa.kernel.evaluate` on buffers allocated once per planner. The
obstacles are the given points (finite rows, after the mask), not a padded array: the pad
``dwa.obstacle_pad`` is still the most points a plan takes, as for the JAX planner.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa import kernel as K
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.footprint import Footprint, distance_field, footprint_distance
from optnav.planners.dwa.window import DWAPlan, brake_plan, grid_fractions

CRITIC_NAMES = ("heading", "clearance", "velocity")  # the terms the kernel computes, in the planner's order


def pack_params(cfg: DWAConfig, vehicle: VehicleParams, fp: Footprint) -> np.ndarray:
    """The kernel's float64 parameter vector (layout: the ``P_*`` indices of :mod:`~optnav.planners.dwa.kernel`)."""
    v_max = cfg.speed_cap(vehicle.max_speed)
    p = np.zeros(K.N_PARAMS)
    p[K.P_VMIN], p[K.P_VMAX] = min(cfg.v_min, v_max), v_max
    p[K.P_ACC], p[K.P_DEC], p[K.P_INTERVAL] = vehicle.max_accel, vehicle.max_decel, cfg.interval
    p[K.P_DMAX], p[K.P_DDOT], p[K.P_L] = vehicle.max_steer, vehicle.max_steer_rate, vehicle.wheelbase
    p[K.P_HORIZON], p[K.P_DS], p[K.P_MARGIN] = cfg.horizon, cfg.clearance_ds, cfg.safety_margin
    c = cfg.critics
    p[K.P_W_HEAD], p[K.P_W_CLEAR], p[K.P_W_VEL], p[K.P_CAP] = c.heading.weight, c.clearance.weight, c.velocity.weight, c.clearance.cap
    p[K.P_CX], p[K.P_HX], p[K.P_HY], p[K.P_CR] = fp.cx, fp.hx, fp.hy, fp.circle_r
    x0, _, y0, _ = cfg.field_extent
    p[K.P_FX0], p[K.P_FY0], p[K.P_FRES] = x0, y0, cfg.field_resolution
    return p


class CompiledDWA:
    """Stateless DWA planner for one (config, vehicle) on the numba kernel (float64).

    ``plan(v0, steer0, goal_xy, obstacles, mask)`` → :class:`DWAPlan`; ``evaluate(...)`` every
    candidate's terms, as the JAX planner's ``evaluate`` returns them. The kernel compiles on the
    first call of the process (numba caches it on disk)."""

    backend = "numba"

    def __init__(self, cfg: DWAConfig | None = None, vehicle: VehicleParams | None = None) -> None:
        self.cfg = cfg or DWAConfig()
        self.vehicle = vehicle or VehicleParams()
        self.cfg.check_size(self.vehicle.max_speed)  # before any array is allocated
        names = tuple(name for name, _ in self.cfg.critics)
        if names != CRITIC_NAMES:  # a new critic needs its term in the kernel too
            raise ValueError(f"dwa.backend = 'numba' computes the critics {CRITIC_NAMES}, not {names}; use dwa.backend = 'jax'")
        self.footprint = Footprint.from_vehicle(self.vehicle, self.cfg.footprint_circles)
        self._prm = pack_params(self.cfg, self.vehicle, self.footprint)
        self._fv = grid_fractions(self.cfg.v_samples, 1.0).astype(np.float64)
        self._fd = grid_fractions(self.cfg.steer_samples, 0.5).astype(np.float64)
        self._cxs = np.asarray(self.footprint.circle_x, dtype=np.float64)
        self._n_s = self.cfg.n_arc_samples(self.vehicle.max_speed)
        if self.cfg.obstacle_mode == "field":
            self._mode = K.FOOT_FIELD
        else:
            self._mode = K.FOOT_RECT if self.cfg.footprint == "rectangle" else K.FOOT_CIRCLES
        pad = self.cfg.obstacle_pad
        self._obs = np.zeros((pad, 2))
        self._work = np.empty(2 * pad + self.cfg.steer_samples * (3 + 10 * self._n_s))
        self._cand = np.empty((9, self.cfg.n_candidates))
        self._no_grid = np.zeros((2, 2), dtype=np.float32)

    def _points(self, obstacles: Any, mask: Any) -> np.ndarray:
        """The finite robot-frame points (M, 2) float64 the plan avoids (after ``mask``)."""
        if obstacles is None:
            return np.zeros((0, 2))
        pts = np.asarray(obstacles, dtype=np.float64).reshape(-1, 2)
        if mask is not None:
            m = np.asarray(mask, dtype=bool).reshape(-1)
            if m.shape[0] != pts.shape[0]:
                raise ValueError(f"obstacle mask has {m.shape[0]} entries for {pts.shape[0]} points")
            pts = pts[m]
        return pts if np.isfinite(pts).all() else pts[np.isfinite(pts).all(axis=1)]

    def _run(self, v0: float, steer0: float, goal_xy: Any, obstacles: Any, mask: Any) -> int:
        """One kernel call on (v0, δ0, goal, obstacles); fills the candidate buffer, returns the best index (−1: none)."""
        pts = self._points(obstacles, mask)
        grid, n = self._no_grid, 0
        if self._mode == K.FOOT_FIELD:
            if self.cfg.ignore_inside:
                pts = pts[footprint_distance(pts, self.footprint, "circles", xp=np) > self.cfg.safety_margin]
            grid = distance_field(pts, self.cfg)
        else:
            n = pts.shape[0]
            if n > self.cfg.obstacle_pad:
                raise ValueError(
                    f"{n} obstacle points exceed dwa.obstacle_pad = {self.cfg.obstacle_pad}; raise the pad or use dwa.obstacle_mode = 'field'"
                )
            self._obs[:n] = pts
        g = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        return K.evaluate(float(v0), float(steer0), float(g[0]), float(g[1]), self._obs, n, grid, self._mode,
                          self.cfg.ignore_inside, self._prm, self._fv, self._fd, self._cxs, self._n_s, self._work, self._cand)

    def evaluate(self, v0: float, steer0: float, goal_xy: Any, obstacles: Any = None, mask: Any = None) -> dict[str, np.ndarray]:
        """All candidates' arrays, with the keys of :meth:`optnav.planners.dwa.planner.DWA.evaluate` (copies)."""
        best = self._run(v0, steer0, goal_xy, obstacles, mask)
        c = self._cand.copy()
        adm = c[5] > 0.5
        out = dict(v=c[0], steer=c[1], omega=c[2], clearance=c[3], free_dist=c[4], admissible=adm, total=c[8],
                   best=np.array(max(best, 0)), n_admissible=np.array(int(adm.sum())))
        for name, raw in (("heading", c[6]), ("clearance", c[7]), ("velocity", c[0])):
            out[f"term_{name}"] = _normalized(raw, adm)
        return out

    def plan(self, v0: float, steer0: float, goal_xy: Any, obstacles: Any = None, mask: Any = None) -> DWAPlan:
        """Best admissible (v, ω) from speed v0 [m/s], steering δ0 [rad], goal and obstacles (robot frame)."""
        if not np.all(np.isfinite(np.asarray(goal_xy, dtype=float))):
            raise ValueError(f"DWA goal must be finite, got {goal_xy!r}")
        best = self._run(v0, steer0, goal_xy, obstacles, mask)
        if best < 0:
            return brake_plan(self.cfg, self.vehicle, v0, steer0)
        c = self._cand
        return DWAPlan(v=float(c[0, best]), omega=float(c[2, best]), steer=float(c[1, best]), index=best,
                       score=float(c[8, best]), n_admissible=int(np.count_nonzero(c[5] > 0.5)),
                       clearance=float(c[3, best]), ok=True)


def _normalized(raw: np.ndarray, adm: np.ndarray) -> np.ndarray:
    """Min–max normalised to [0, 1] over the admissible candidates (0 if they tie): the kernel's rule, for ``evaluate``."""
    if not adm.any():
        return np.zeros_like(raw)
    lo, hi = raw[adm].min(), raw[adm].max()
    span = hi - lo
    return (raw - lo) / span if math.isfinite(span) and span > 0 else np.zeros_like(raw)
