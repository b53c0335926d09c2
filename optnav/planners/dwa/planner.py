"""Dynamic Window Approach (Fox et al. 1997) for an Ackermann robot, vectorized in JAX.

Everything is in the robot frame at planning time (x forward, y left, rear-axle midpoint
at the origin). One planning step:

1. **Dynamic window.** Speeds reachable in one control interval I under the vehicle's
   limits, v ∈ [v₀ − a_dec I, v₀ + a_acc I] ∩ [v_min, v_max], and steering angles reachable
   under the servo rate limit, δ ∈ [δ₀ − δ̇_max I, δ₀ + δ̇_max I] ∩ [−δ_max, δ_max]. The window
   is sampled as a v × δ grid; each sample is the pair (v, ω = v tan δ / L), so every
   candidate satisfies the Ackermann bound |ω| ≤ v tan δ_max / L by construction.
2. **Rollout.** Each (v, ω) is held over the horizon T: a circular arc in closed form,
   x = s sinc(κs), y = s sin(κs/2) sinc(κs/2), θ = κs with s = v t, κ = tan δ / L
   (unnormalised sinc), for all candidates at once.
3. **Clearance.** Footprint-to-obstacle distance at arc lengths s_j = j·ds (j = 0 … J).
   All candidates of one δ column share the curvature, hence the poses: clearance is
   computed once per (δ, s_j) — n_δ·(J+1) poses instead of N·K — and each candidate takes
   the prefix minimum over the samples its own arc covers (s_j < v T + ds). Obstacles are
   transformed into each pose's frame and measured to the chassis rectangle (exact), or
   to a row of covering circles. They come as a fixed-size padded array with a mask, so
   ``jit`` compiles once per pad size; the 'field' mode instead looks distances up
   bilinearly in a grid built with ``scipy.ndimage.distance_transform_edt``.
   Obstacles already within the safety margin of the footprint at planning time are
   dropped (``ignore_inside``): the robot cannot stop before them, and keeping them would
   leave only v = 0 admissible, freezing it (e.g. entering a row slightly crooked).
4. **Admissibility.** A candidate is kept if it can stop before the first sampled
   collision on its arc: v ≤ √(2 · dist · a_dec), dist = arc length to the last
   collision-free sample (Fox's dist(v, ω), which depends on the curvature only).
5. **Objective.** Critics (:mod:`~optnav.planners.dwa.critics`, each with its own
   ``[dwa.critics.<name>]`` section): heading, clearance, velocity, each normalised over the
   admissible set, weighted by α, β, γ. The best (v, ω) is returned
   with δ = atan(ω L / v) (the sampled δ, which stays defined at v = 0).

Compute runs in float32 (JAX's default). Obstacles outside the mask are parked far away
once per call, so the O(poses × points) inner loop carries no mask.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.clearance import (
    Footprint,
    circles_clearance_field,
    circles_clearance_points,
    distance_field,
    footprint_distance,
    rect_clearance,
)
from optnav.planners.dwa.critics import Rollouts, score
from optnav.planners.dwa.window import DWAPlan, arc_lengths, brake_plan, grid_fractions, steer_from_omega, window_bounds

__all__ = ["DWA", "DWAPlan", "arc_at", "arc_lengths", "cached_dwa", "covered_samples", "grid_fractions", "steer_from_omega",
           "window_bounds"]  # the window's JAX-free parts live in window.py

_FAR = 1.0e4  # where masked-out obstacles are parked [m]


def covered_samples(v: Any, cfg: DWAConfig, n_samples: int, xp: Any = jnp) -> Any:
    """Index of the last sample an arc of speed v covers: ceil(v T / ds), clipped to J.

    The 1e-3 slack keeps float32 and float64 on the same side when v T / ds is an integer.
    """
    n = xp.ceil(v * cfg.horizon / cfg.clearance_ds - 1e-3)
    return xp.clip(n, 0, n_samples - 1).astype(xp.int32)


def arc_at(s: Any, kappa: Any) -> tuple[Any, Any, Any]:
    """Closed-form pose (x, y, θ) after arc length s [m] on curvature κ [1/m] from the origin; broadcasts."""
    th = kappa * s
    x = s * jnp.sinc(th / jnp.pi)
    y = s * jnp.sin(0.5 * th) * jnp.sinc(th / (2.0 * jnp.pi))
    return x, y, th


class DWA:
    """Stateless DWA planner for one (config, vehicle); jit-compiled once per obstacle pad size.

    ``plan(v0, steer0, goal_xy, obstacles)`` → :class:`DWAPlan`; ``evaluate(...)`` returns every
    candidate's terms (for plots, tests and the reference comparison). All inputs are in the
    robot frame at planning time. ``trace_count`` counts jit traces of ``evaluate`` and ``plan``.
    """

    def __init__(self, cfg: DWAConfig | None = None, vehicle: VehicleParams | None = None) -> None:
        self.cfg = cfg or DWAConfig()
        self.vehicle = vehicle or VehicleParams()
        self.cfg.check_size(self.vehicle.max_speed)  # before any array is allocated
        self.footprint = Footprint.from_vehicle(self.vehicle, self.cfg.footprint_circles)
        self.trace_count = {"evaluate": 0, "plan": 0}
        self._s = arc_lengths(self.cfg, self.vehicle).astype(np.float32)
        self._fv = grid_fractions(self.cfg.v_samples, 1.0).astype(np.float32)
        self._fd = grid_fractions(self.cfg.steer_samples, 0.5).astype(np.float32)
        self._core = jax.jit(self._count("evaluate", self._evaluate))
        self._choose = jax.jit(self._count("plan", self._evaluate_best))

    def _count(self, name: str, fn: Any) -> Any:
        def traced(*args: Any) -> Any:
            self.trace_count[name] += 1  # Python side effect: runs only while jit traces
            return fn(*args)

        return traced

    # -- the traced computation -------------------------------------------------------------
    def _evaluate(self, v0: Any, steer0: Any, goal: Any, obstacles: Any) -> dict[str, Any]:
        cfg, fp, L = self.cfg, self.footprint, self.vehicle.wheelbase
        v_lo, v_hi, d_lo, d_hi = window_bounds(cfg, self.vehicle, v0, steer0, xp=jnp)
        v_col = v_lo + (v_hi - v_lo) * jnp.asarray(self._fv)  # (n_v,)
        d_row = d_lo + (d_hi - d_lo) * jnp.asarray(self._fd)  # (n_δ,)
        k_row = jnp.tan(d_row) / L
        if cfg.ignore_inside and cfg.obstacle_mode == "points":
            obstacles = self._drop_inside(obstacles)

        # clearance once per (curvature, arc-length sample): (n_δ, J+1)
        s = jnp.asarray(self._s)
        x, y, th = arc_at(s[None, :], k_row[:, None])
        if cfg.obstacle_mode == "field":
            clear_s = circles_clearance_field(x, y, th, obstacles, cfg, fp)
        elif cfg.footprint == "rectangle":
            clear_s = rect_clearance(x, y, th, obstacles, fp)
        else:
            clear_s = circles_clearance_points(x, y, th, obstacles, fp)
        n_s = s.shape[0]
        hit = clear_s <= cfg.safety_margin
        first = jnp.where(hit.any(axis=1), jnp.argmax(hit, axis=1), n_s)  # (n_δ,), n_s: never
        free_col = jnp.where(first > 0, s[jnp.clip(first - 1, 0, n_s - 1)], 0.0)
        prefix_min = jax.lax.cummin(clear_s, axis=1)

        # per candidate (n_v, n_δ) → flat, v-major
        cover = covered_samples(v_col, cfg, n_s)  # (n_v,)
        clearance = prefix_min[:, cover].T  # (n_v, n_δ)
        collides = first[None, :] <= cover[:, None]
        free_dist = jnp.where(collides, free_col[None, :], jnp.inf)
        vv = jnp.broadcast_to(v_col[:, None], clearance.shape)
        kk = jnp.broadcast_to(k_row[None, :], clearance.shape)
        dd = jnp.broadcast_to(d_row[None, :], clearance.shape)
        ex, ey, eth = arc_at(vv * cfg.horizon, kk)
        flat = lambda a: a.reshape(-1)  # noqa: E731
        v, free_dist = flat(vv), flat(free_dist)
        admissible = v * v <= 2.0 * self.vehicle.max_decel * free_dist
        clearance = flat(clearance)
        r = Rollouts(
            v=v, steer=flat(dd), omega=v * flat(kk), end_x=flat(ex), end_y=flat(ey), end_yaw=flat(eth),
            clearance=jnp.where(clearance > 0.5 * _FAR, jnp.inf, clearance), free_dist=free_dist,
        )
        total, terms = score(r, goal, admissible, cfg.critics)
        best = jnp.argmax(total)
        return dict(
            v=v, steer=r.steer, omega=r.omega, clearance=r.clearance, free_dist=free_dist,
            admissible=admissible, total=total, best=best, n_admissible=admissible.sum(),
            **{f"term_{k}": val for k, val in terms.items()},
        )

    def _drop_inside(self, pts: Any) -> Any:
        """Park obstacles already within the safety margin of the footprint at the origin far away."""
        d0 = footprint_distance(pts, self.footprint, self.cfg.footprint, xp=jnp)
        return jnp.where((d0 <= self.cfg.safety_margin)[:, None], _FAR, pts)

    def _evaluate_best(self, v0: Any, steer0: Any, goal: Any, obstacles: Any) -> Any:
        """The chosen candidate packed in one small array (one device → host transfer)."""
        out = self._evaluate(v0, steer0, goal, obstacles)
        b = out["best"]
        return jnp.stack([b.astype(jnp.float32), out["n_admissible"].astype(jnp.float32), out["v"][b],
                          out["omega"][b], out["steer"][b], out["total"][b], out["clearance"][b]])

    # -- host side ------------------------------------------------------------------------
    def pad_obstacles(self, obstacles: np.ndarray | None, mask: np.ndarray | None = None) -> np.ndarray:
        """(M, 2) robot-frame points (+ optional (M,) bool mask) → (pad, 2) float32, unused rows far away."""
        P = self.cfg.obstacle_pad
        out = np.full((P, 2), _FAR, dtype=np.float32)
        if obstacles is None:
            return out
        pts = np.asarray(obstacles, dtype=np.float32).reshape(-1, 2)
        if mask is not None:
            m = np.asarray(mask, dtype=bool).reshape(-1)
            if m.shape[0] != pts.shape[0]:
                raise ValueError(f"obstacle mask has {m.shape[0]} entries for {pts.shape[0]} points")
            pts = pts[m]
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] > P:
            raise ValueError(
                f"{pts.shape[0]} obstacle points exceed dwa.obstacle_pad = {P}; raise the pad or use dwa.obstacle_mode = 'field'"
            )
        out[: pts.shape[0]] = pts
        return out

    def _obstacle_input(self, obstacles: Any, mask: Any) -> Any:
        """The compiled functions' obstacle argument: a NumPy array (the jitted call takes it as it
        is; a ``jnp.asarray`` first would dispatch an eager device op), or a padded device array as given."""
        if self.cfg.obstacle_mode == "field":
            pts = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(-1, 2)
            if mask is not None:
                pts = pts[np.asarray(mask, dtype=bool)]
            pts = pts[np.isfinite(pts).all(axis=1)]
            if self.cfg.ignore_inside:
                pts = pts[footprint_distance(pts, self.footprint, "circles", xp=np) > self.cfg.safety_margin]
            return distance_field(pts, self.cfg)
        if isinstance(obstacles, jax.Array) and obstacles.shape == (self.cfg.obstacle_pad, 2) and mask is None:
            return obstacles  # already padded on device
        return self.pad_obstacles(obstacles, mask)

    def evaluate(self, v0: float, steer0: float, goal_xy: Any, obstacles: Any = None, mask: Any = None) -> dict[str, Any]:
        """All candidates' arrays (device arrays; ``np.asarray`` them to inspect)."""
        g = np.asarray(goal_xy, dtype=np.float32).reshape(2)
        return self._core(np.float32(v0), np.float32(steer0), g, self._obstacle_input(obstacles, mask))

    def plan(self, v0: float, steer0: float, goal_xy: Any, obstacles: Any = None, mask: Any = None) -> DWAPlan:
        """Best admissible (v, ω) from speed v0 [m/s], steering δ0 [rad], goal and obstacles (robot frame)."""
        if not np.all(np.isfinite(np.asarray(goal_xy, dtype=float))):
            raise ValueError(f"DWA goal must be finite, got {goal_xy!r}")
        # NumPy inputs go straight into the compiled call (jnp.asarray / jnp.float32 would each
        # dispatch an eager device op first: a few hundred µs a plan)
        g = np.asarray(goal_xy, dtype=np.float32).reshape(2)
        packed = np.asarray(self._choose(np.float32(v0), np.float32(steer0), g, self._obstacle_input(obstacles, mask)))
        best, n_adm = int(packed[0]), int(packed[1])
        if n_adm == 0:
            return brake_plan(self.cfg, self.vehicle, v0, steer0)
        v, omega, steer, total, clear = (float(a) for a in packed[2:])
        return DWAPlan(v=v, omega=omega, steer=steer, index=best, score=total, n_admissible=n_adm,
                       clearance=clear, ok=True)


def cached_dwa(cfg: DWAConfig, vehicle: VehicleParams):
    """The process's one planner for (config, vehicle), of ``cfg.backend``: :func:`optnav.planners.dwa.cached_dwa`."""
    from optnav.planners.dwa import cached_dwa as cached

    return cached(cfg, vehicle)
