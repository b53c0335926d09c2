"""The receding-horizon loop shared by the MPC trackers: reference sampling, warm start, fallback.

A tracker here takes a plain reference (arrays of x, y, yaw, s, curvature, speed in the world
frame), so it does not depend on how the global path was made. Each control tick:

1. project the robot onto the reference (tracked within a window of the last match, so it never jumps rows) and
   express its yaw next to the unwrapped path heading (no 2π jumps from the estimator);
2. sample reference states on a schedule from the robot's projection: the reference speed,
   reached from the present speed at the rover's acceleration (s_k = s₀ + Σ v_k dt), whatever
   the previous plan did, so a slow plan lags its reference points (which costs: ``w_lag`` in
   the NMPC) instead of hiding the path ahead. (Points that followed the previous plan's own
   speeds, floored at half the reference speed, let a slowing plan see less and less of the
   path, and in a recorded turn tighter than the rover's minimum radius standing still became
   its optimum: a stall, ``tests/navigators/test_mpc_tracker.py``.) Near the end the reference
   speed ramps down to zero just past the end;
3. warm-start the solver from the previous plan shifted by the control period (fractional
   shifts interpolate);
4. solve; a failed or late solve (``cfg.time_budget``) replays the shifted previous plan for
   up to ``cfg.fallback_steps`` ticks, then hands over to pure pursuit. Every switch is logged
   (``logging`` and :attr:`RecedingHorizonTracker.events`) — nothing raises in the loop.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from optnav.geometry import Path
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.config import MPCConfig
from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig

log = logging.getLogger("optnav.mpc")

NX, NU = 5, 2  # state [x, y, θ, v, δ], input [a, δ̇]
STOP_MARGIN = 0.5  # [m] the end-of-path speed profile reaches zero this far past the end


@dataclass(frozen=True, eq=False, kw_only=True)
class PathReference(Path):
    """A reference path sampled densely: a :class:`optnav.geometry.Path` (world-frame ``xy``
    [m], ``yaw`` [rad] unwrapped, arc length ``s`` [m], curvature κ [1/m], and its
    projection) with the reference ``speed`` [m/s] and optional signed corridor limits
    (left > 0) of the lateral offset [m] (±inf where there is no corridor, e.g. in headland
    turns)."""

    speed: np.ndarray
    corridor_left: np.ndarray | None = None
    corridor_right: np.ndarray | None = None
    is_turn: np.ndarray | None = None

    @classmethod
    def from_arrays(
        cls,
        xy: np.ndarray,
        yaw: np.ndarray,
        s: np.ndarray,
        curvature: np.ndarray,
        speed: np.ndarray,
        corridor_left: np.ndarray | None = None,
        corridor_right: np.ndarray | None = None,
        is_turn: np.ndarray | None = None,
    ) -> "PathReference":
        xy = np.asarray(xy, dtype=float)
        n = len(xy)
        if xy.ndim != 2 or xy.shape[1] != 2 or n < 2:
            raise ValueError(f"reference xy must have shape (M≥2, 2), got {xy.shape}")
        arrs = [np.asarray(a, dtype=float).reshape(-1) for a in (yaw, s, curvature, speed)]
        for name, a in zip(("yaw", "s", "curvature", "speed"), arrs):
            if len(a) != n:
                raise ValueError(f"reference {name} has {len(a)} samples, xy has {n}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"reference {name} contains NaN/inf")
        if np.any(np.diff(arrs[1]) <= 0):
            raise ValueError("reference arc length s must be strictly increasing")
        cl = None if corridor_left is None else np.asarray(corridor_left, dtype=float).reshape(-1)
        cr = None if corridor_right is None else np.asarray(corridor_right, dtype=float).reshape(-1)
        it = None if is_turn is None else np.asarray(is_turn, dtype=bool).reshape(-1)
        return cls(xy=xy.copy(), s=arrs[1], yaw=np.unwrap(arrs[0]), curvature=arrs[2], speed=arrs[3],
                   corridor_left=cl, corridor_right=cr, is_turn=it)

    @classmethod
    def from_route(cls, route: Any, corridor_half_width: float | None = None) -> "PathReference":
        """From a route: ``xy, yaw, s, curvature, speed, is_turn`` arrays, e.g.
        :class:`optnav.sim2d.route.Route`. ``corridor_half_width`` [m]: symmetric corridor in
        rows (where ``is_turn`` is False)."""
        cl = cr = None
        if corridor_half_width is not None:
            turn = np.asarray(route.is_turn, bool)
            cl = np.where(turn, np.inf, corridor_half_width)
            cr = np.where(turn, -np.inf, -corridor_half_width)
        return cls.from_arrays(route.xy, route.yaw, route.s, route.curvature, route.speed, cl, cr, route.is_turn)

    def sample(self, s: np.ndarray) -> np.ndarray:
        """Reference states at arc lengths ``s`` (clamped to the path) → (K, 6) columns
        x, y, yaw, speed, curvature, δ_ref placeholder (filled by the tracker)."""
        cols = self.along(s, *self._columns[:2], self.yaw, self.speed, self.curvature)
        return np.column_stack([*cols, np.zeros(len(cols[0]))])

    def corridor(self, s: np.ndarray) -> np.ndarray | None:
        """(K, 2) signed lateral limits (left, right) at arc lengths ``s``; None if no corridor."""
        if self.corridor_left is None or self.corridor_right is None:
            return None
        idx = np.clip(np.searchsorted(self.s, s), 0, len(self.s) - 1)  # piecewise: inf must not be interpolated
        return np.stack([self.corridor_left[idx], self.corridor_right[idx]], axis=1)


@dataclass
class MPCSolution:
    """What a solver returns: predicted states X (N+1, 5) and inputs U (N, 2)."""

    success: bool
    X: np.ndarray
    U: np.ndarray
    status: str = ""
    iterations: int = 0
    solve_time: float = 0.0  # wall time [s]


class MPCSolver(Protocol):
    name: str
    horizon: int
    dt: float

    def solve(
        self,
        x0: np.ndarray,
        u_prev: np.ndarray,
        ref: np.ndarray,
        corridor: np.ndarray | None,
        warm: tuple[np.ndarray, np.ndarray] | None,
    ) -> MPCSolution: ...


@dataclass
class TrackerCommand:
    """One tick of the tracker: set-points for the low level, and where they came from."""

    steer: float  # steering set-point δ [rad]
    speed: float  # speed set-point [m/s]
    accel: float  # planned acceleration a₀ [m/s²]
    steer_rate: float  # planned δ̇₀ [rad/s]
    source: str  # 'mpc' | 'shifted' | 'pure_pursuit'
    solve_time: float  # [s], 0 when no solve ran
    s: float  # arc length of the robot's projection [m]
    lateral: float  # signed lateral offset from the reference [m]
    done: bool = False  # end of the reference reached
    event: str = ""


@dataclass
class TrackerStats:
    solves: int = 0
    failed: int = 0
    late: int = 0
    shifted: int = 0
    pure_pursuit: int = 0
    solve_times: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    cpu_times: list[float] = field(default_factory=list)  # process CPU time per solve [s] (robust to a loaded machine)


class PlanBounds:
    """The hard bounds of the MPC plans: a ∈ [−a_brake, a_max], |δ̇| ≤ δ̇_max on every input,
    v ∈ [v_min, v_max], |δ| ≤ δ_max on the predicted states z₁…z_N (z₀ is the measurement)."""

    def __init__(self, cfg: MPCConfig, vehicle: VehicleParams) -> None:
        self.u_lo = np.array([-vehicle.max_decel, -vehicle.max_steer_rate])
        self.u_hi = np.array([vehicle.max_accel, vehicle.max_steer_rate])
        self.x_lo = np.array([cfg.v_min, -vehicle.max_steer])  # on (v, δ)
        self.x_hi = np.array([min(cfg.v_max, vehicle.max_speed), vehicle.max_steer])

    def state_bounds(self, x0: np.ndarray, n: int, h: float, v_floor: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of (v, δ) on z₁…z_N, each (N, 2): the hard bounds — with ``v_floor`` (N,) [m/s] a
        per-stage lower speed bound above v_min (the NMPC's progress floor) — widened only where the
        measured x0 is already outside them to what the input limits can recover by stage k
        (a robot at 1.1 m/s cannot be at 0.8 m/s 0.1 s later, nor a standing one at 0.1 m/s) —
        otherwise the problem is infeasible."""
        k = np.arange(1, n + 1)[:, None] * h
        rate_dn = np.array([self.u_lo[0], self.u_lo[1]])  # most negative change per second of (v, δ)
        rate_up = np.array([self.u_hi[0], self.u_hi[1]])
        v_d = x0[3:5]
        x_lo = np.broadcast_to(self.x_lo, (n, 2)).copy()
        if v_floor is not None:
            x_lo[:, 0] = np.maximum(x_lo[:, 0], v_floor)
        hi = np.maximum(self.x_hi, v_d + rate_dn * k)
        lo = np.minimum(x_lo, v_d + rate_up * k)
        return lo, hi

    def project(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray, tol: float = 1e-3, h: float | None = None,
                v_floor: np.ndarray | None = None) -> bool:
        """Clip the plan onto the bounds in place (removes solver-tolerance violations) and set
        X[0] = x0; False if it is not finite, starts more than ``tol`` away from x0, or broke a
        bound by more than ``tol``. With ``h`` the state bounds are :meth:`state_bounds` (``v_floor`` passed on)."""
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            return False
        if np.max(np.abs(X[0] - x0)) > tol:
            return False
        X[0] = x0
        x_lo, x_hi = (self.x_lo, self.x_hi) if h is None else self.state_bounds(x0, len(X) - 1, h, v_floor)
        worst = 0.0
        for arr, lo, hi in ((U, self.u_lo, self.u_hi), (X[1:, 3:5], x_lo, x_hi)):
            worst = max(worst, float(np.max(arr - hi)), float(np.max(lo - arr)))
            np.clip(arr, lo, hi, out=arr)
        return worst <= tol


def shift_plan(X: np.ndarray, U: np.ndarray, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """The plan advanced by ``shift`` prediction steps (fractional allowed): states linearly
    interpolated in time, inputs held piecewise constant; the tail repeats the last entry."""
    n = len(U)
    tk = np.arange(n + 1) + shift
    Xs = np.empty_like(X)
    for j in range(X.shape[1]):
        Xs[:, j] = np.interp(tk, np.arange(n + 1), X[:, j])
    iu = np.clip(np.floor(tk[:-1] + 1e-9).astype(int), 0, n - 1)
    return Xs, U[iu].copy()


class RecedingHorizonTracker:
    """Runs an :class:`MPCSolver` against a :class:`PathReference` with warm start and fallback.

    ``command(state, dt_ctrl)`` with state = [x, y, θ, v, δ] (world frame, SI) returns a
    :class:`TrackerCommand`; it never raises on a solver problem.
    """

    def __init__(
        self,
        solver: MPCSolver,
        cfg: MPCConfig,
        vehicle: VehicleParams,
        pure_pursuit: PurePursuitConfig | None = None,
        stop_at_end: bool = True,
    ) -> None:
        self.solver = solver
        self.cfg = cfg
        self.vehicle = vehicle
        self.pp = PurePursuit(pure_pursuit or PurePursuitConfig(), vehicle)
        self.stop_at_end = stop_at_end
        self.ref: PathReference | None = None
        self.events: list[str] = []
        # optional hook (r (K, 6), s (K,), corridor or None) -> (r, corridor): a caller's late view of
        # the horizon's reference, e.g. the hybrid's camera moving it onto the row it sees
        self.adjust: Any = None
        self.reset()

    def reset(self, ref: PathReference | None = None) -> None:
        if ref is not None:
            self.ref = ref
        self.pp.reset()
        self._hint: int | None = None
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        self._plan_age = 0.0  # prediction steps since the plan was computed
        self._u_prev = np.zeros(NU)
        self._source = "mpc"
        self.stats = TrackerStats()
        self.events = []

    def forget_plan(self) -> None:
        """Drop the previous plan (no warm start, no replay) and the last input: another controller has
        driven since it was made. Counters and events are kept."""
        self._plan = None
        self._plan_age = 0.0
        self._u_prev = np.zeros(NU)

    # ------------------------------------------------------------------ helpers
    def _event(self, msg: str) -> str:
        self.events.append(msg)
        log.warning("%s: %s", self.solver.name, msg)
        return msg

    def _reference_horizon(self, s0: float, yaw: float, v0: float) -> tuple[np.ndarray, np.ndarray | None]:
        ref, cfg, n, h = self.ref, self.cfg, self.solver.horizon, self.solver.dt
        assert ref is not None
        v_cap = min(cfg.v_max, self.vehicle.max_speed)
        k = np.arange(n + 1)
        v_ref0 = min(float(ref.along(s0, ref.speed)[0]), v_cap)
        # a schedule the rover can keep, not the previous plan's speeds (module docstring, step 2):
        # lagging it costs (w_lag), so standing still is never free
        s_ref = s0 + v_ref0 * h * k
        v_ref = np.minimum(ref.along(s_ref, ref.speed)[0], v_cap)
        v_pred = np.minimum(v_ref, max(v0, 0.0) + self.vehicle.max_accel * h * k)
        s = s0 + np.concatenate([[0.0], np.cumsum(0.5 * (v_pred[:-1] + v_pred[1:]) * h)])
        r = ref.sample(s)
        r[:, 3] = np.minimum(r[:, 3], v_cap)
        if self.stop_at_end:
            # decelerate to stop at the path end: v ≤ sqrt(2 a_soft (s_end − s))
            # zero speed STOP_MARGIN beyond the end: aiming at the end itself makes the plan
            # (whose later stages all see v_ref = 0) settle short of it and never arrive
            remaining = np.maximum(ref.s[-1] + STOP_MARGIN - s, 0.0)
            r[:, 3] = np.minimum(r[:, 3], np.sqrt(2.0 * 0.5 * self.vehicle.max_decel * remaining))
        r[:, 5] = np.arctan(r[:, 4] * self.vehicle.wheelbase)
        corr = ref.corridor(s) if cfg.corridor else None
        if self.adjust is not None:
            r, corr = self.adjust(r, s, corr)
        return r, corr

    def _pure_pursuit(self, state: np.ndarray, s0: float, dt_ctrl: float) -> tuple[float, float]:
        ref = self.ref
        assert ref is not None
        ld = self.pp.lookahead_distance(float(state[3]))
        goal_s = min(s0 + ld, ref.s[-1])
        goal = ref.point_at(goal_s)
        out = self.pp.command(state[:3], goal, dt_ctrl)
        return out.steer, out.speed

    # ------------------------------------------------------------------ main step
    def command(self, state: np.ndarray, dt_ctrl: float) -> TrackerCommand:
        if self.ref is None:
            raise ValueError("RecedingHorizonTracker.command: no reference set (call reset(ref) first)")
        state = np.asarray(state, dtype=float)
        ref, cfg, h = self.ref, self.cfg, self.solver.dt
        proj = self.ref.project(state[:2], self._hint)
        self._hint, s0, lat = proj.index, proj.s, proj.lateral
        # express the robot's yaw next to the (unwrapped) path heading: estimators wrap at ±π,
        # the plan and the reference must not see that 2π jump
        yaw_ref = float(ref.along(s0, ref.yaw)[0])
        state = state.copy()
        state[2] += 2.0 * math.pi * round((yaw_ref - state[2]) / (2.0 * math.pi))
        done = self.stop_at_end and s0 >= ref.s[-1] - 0.05  # reached the end (the runner or navigator stops)
        r, corr = self._reference_horizon(s0, float(state[2]), float(state[3]))
        warm = None
        if self._plan is not None:
            warm = shift_plan(*self._plan, self._plan_age + dt_ctrl / h)
            warm[0][0] = state  # the measured state starts the horizon
        t0, c0 = time.perf_counter(), time.process_time()
        event = ""
        try:
            sol = self.solver.solve(state, self._u_prev, r, corr, warm)
            elapsed = time.perf_counter() - t0
            ok = bool(sol.success) and np.all(np.isfinite(sol.U)) and np.all(np.isfinite(sol.X))
            why = "" if ok else f"solver failed ({sol.status})"
            self.stats.iterations.append(int(sol.iterations))
        except Exception as exc:  # never let a solver problem reach the control loop
            elapsed = time.perf_counter() - t0
            sol, ok, why = None, False, f"solver raised {type(exc).__name__}: {exc}"
        self.stats.cpu_times.append(time.process_time() - c0)
        self.stats.solves += 1
        self.stats.solve_times.append(elapsed)
        if ok and cfg.enforce_time_budget and elapsed > cfg.time_budget:
            ok, why = False, f"solve late ({elapsed * 1e3:.1f} ms > budget {cfg.time_budget * 1e3:.0f} ms)"
            self.stats.late += 1
        elif not ok:
            self.stats.failed += 1

        if ok:
            assert sol is not None
            self._plan, self._plan_age = (sol.X, sol.U), 0.0
            if self._source != "mpc":
                event = self._event(f"t-step {self.stats.solves}: back to mpc")
            self._source = "mpc"
            X, U, age = sol.X, sol.U, 0.0
        else:
            self._plan_age += dt_ctrl / h
            if self._plan is not None and self._plan_age / (dt_ctrl / h) <= cfg.fallback_steps:
                X, U, age = self._plan[0], self._plan[1], self._plan_age
                if self._source != "shifted":
                    event = self._event(f"{why}; replaying shifted previous plan")
                self._source = "shifted"
                self.stats.shifted += 1
            else:
                steer, speed = self._pure_pursuit(state, s0, dt_ctrl)
                if self._source != "pure_pursuit":
                    event = self._event(f"{why}; no usable plan, falling back to pure pursuit")
                self._source = "pure_pursuit"
                self.stats.pure_pursuit += 1
                self._plan = None
                rate = (steer - state[4]) / dt_ctrl
                self._u_prev = np.array([(speed - state[3]) / max(dt_ctrl, 1e-3), rate])
                self._u_prev = np.clip(self._u_prev, [-self.vehicle.max_decel, -self.vehicle.max_steer_rate],
                                       [self.vehicle.max_accel, self.vehicle.max_steer_rate])
                if done:
                    speed = 0.0
                return TrackerCommand(steer, speed, float(self._u_prev[0]), float(self._u_prev[1]), "pure_pursuit",
                                      elapsed, s0, lat, done, event)

        k = min(int(math.floor(age + 1e-9)), len(U) - 1)
        u0 = U[k]
        # set-points one control period ahead along the plan
        tq = age + dt_ctrl / h
        grid = np.arange(len(X))
        lead = self.vehicle.steer_time_constant if cfg.steer_lead is None else cfg.steer_lead
        steer = float(np.interp(tq + lead / h, grid, X[:, 4]))  # ahead by the servo lag
        speed = float(np.interp(tq, grid, X[:, 3]))
        self._u_prev = np.asarray(u0, dtype=float).copy()
        if done:
            speed = 0.0
        return TrackerCommand(steer, speed, float(u0[0]), float(u0[1]), self._source, elapsed, s0, lat, done, event)
