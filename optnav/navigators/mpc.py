"""MPC tracking controllers for the episode runner: NMPC or LTV-MPC instead of pure pursuit.

Controllers ``"nmpc"`` (:class:`NMPCNavigator`) and ``"ltv_mpc"`` (:class:`LTVMPCNavigator`)
follow the protocol of :mod:`optnav.experiments.episode` (``reset(ctx)``, ``step(obs) -> Action``).
Per control tick:

1. the pose and speed come from the GPS navigator's two-stage EKF and the recorded path
   (``mpc.localization = "ekf"``, the default: the same estimator and global path as the
   pure-pursuit navigator), or from the ground truth and the desired route
   (``"truth"``: an oracle for planning studies);
2. the steering angle δ, not measured, is estimated from the commands through the servo
   model (first-order lag + rate limit of :class:`~optnav.models.vehicle.VehicleParams`);
3. :class:`~optnav.planners.mpc.receding_horizon.RecedingHorizonTracker` solves the MPC (with
   its fallbacks: shifted plan, then pure pursuit);
4. the steering set-point is the plan's δ one control period ahead; the speed plan drives
   the PID speed loop's set-point (``mpc.output = "pid"``) or the motor command directly
   (``"motor"``: feed-forward of the planned speed + ``accel_gain`` × planned acceleration).

The reference speed along a recorded path is the paper's speed law applied to the path's
curvature (v = k/|atan(κL)|, clipped to [v_min, v_max]), capped where the (smoothed) path turns
faster than ``mpc.rate_margin`` of the steering actuator's rate can follow at that speed
(:func:`steer_rate_cap`), limited forward and backward by the vehicle's acceleration and braking
so the plan slows down before a turn.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optnav.config import ConfigError
from optnav.geometry import wrap_angle
from optnav.messages import Action, EpisodeContext, Observation
from optnav.navigators.common import gps_counts, speed_pid
from optnav.planners.mpc.config import MPCConfig
from optnav.planners.pid import PIDConfig
from optnav.planners.pure_pursuit import PurePursuitConfig
from optnav.planners.mpc.receding_horizon import PathReference, RecedingHorizonTracker

STALL_TIME = 3.0  # [s] set-point ≥ STALL_SPEED with the robot below it this long → logged event
STALL_SPEED = 0.1  # [m/s]

INFO_KEYS = (
    "est_x", "est_y", "est_yaw", "est_err_m", "est_yaw_err", "gps_fused", "gps_rejected", "gps_dropped", "v_est", "steer_est", "v_target", "steer_target",
    "accel_plan", "path_s", "path_lateral", "mpc_solve_ms", "mpc_source",
)
SOURCE_CODE = {"mpc": 0.0, "shifted": 1.0, "pure_pursuit": 2.0}
END_STOP_RADIUS = 1.0  # [m] stopped (1 s) this close to the path's end also counts as arrived
TURN_CURVATURE = 0.1  # [1/m] path samples above this (dilated by 0.5 m) count as turns: no corridor


def make_solver(name: str, cfg: MPCConfig, vehicle: Any) -> Any:
    """An MPC solver by name: 'ipopt' | 'fatrop' | 'rti' (CasADi NMPC), 'rti_gn' (Gauss–Newton
    real-time iteration on OSQP) or 'ltv_mpc' (OSQP, linearized along the reference)."""
    if name in ("ltv_mpc", "rti_gn"):
        from optnav.planners.mpc.ltv import LTVMPC

        return LTVMPC(cfg, vehicle, linearize_about="reference" if name == "ltv_mpc" else "plan")
    from optnav.planners.mpc.nmpc import NMPC

    return NMPC(cfg, vehicle, solver=name)


def steer_rate_cap(s: np.ndarray, curvature: np.ndarray, wheelbase: float, max_steer_rate: float, margin: float,
                   smoothing: float, v_floor: float) -> np.ndarray:
    """The fastest speed [m/s] along a path (s, curvature) at which ``margin`` of the steering rate
    ``max_steer_rate`` [rad/s] keeps up with the path's curvature rate
    (:func:`optnav.planners.speed_profile.steering_rate_speed`), on the curvature smoothed over
    ``smoothing`` [m] (a Gaussian of that σ: a recorded path's curvature carries the operator's and
    the fixes' noise, which no tracker follows), never below ``v_floor``."""
    from scipy.ndimage import gaussian_filter1d

    from optnav.planners.speed_profile import steering_rate_speed

    s, k = np.asarray(s, float), np.asarray(curvature, float)
    if len(s) < 3:
        return np.full(len(s), np.inf)
    sigma = smoothing / max(float(np.median(np.diff(s))), 1e-6)
    ks = gaussian_filter1d(k, sigma, mode="nearest") if sigma > 0 else k
    return np.maximum(steering_rate_speed(ks, np.gradient(ks, s), wheelbase, max_steer_rate, margin), v_floor)


def speed_profile(s: np.ndarray, curvature: np.ndarray, wheelbase: float, pp: PurePursuitConfig,
                  v_cap: float, accel: float, decel: float, rate_cap: np.ndarray | None = None) -> np.ndarray:
    """Reference speed [m/s] along a path: the speed law on atan(κL), capped by ``rate_cap`` (N,)
    [m/s] where given (:func:`steer_rate_cap`), then forward/backward passes so |dv/dt| stays
    within ``accel`` / ``decel`` (v dv/ds = a)."""
    steer = np.abs(np.arctan(curvature * wheelbase))
    v_max = min(pp.v_max, v_cap)
    v = np.where(steer < 1e-9, v_max, np.clip(pp.speed_gain / np.maximum(steer, 1e-9), pp.v_min, v_max))
    if rate_cap is not None:
        v = np.minimum(v, rate_cap)
    ds = np.diff(s)
    v2 = v**2
    for i in range(len(v) - 2, -1, -1):  # braking before slow sections (one pass at reset only)
        v2[i] = min(v2[i], v2[i + 1] + 2.0 * decel * ds[i])
    for i in range(1, len(v)):
        v2[i] = min(v2[i], v2[i - 1] + 2.0 * accel * ds[i - 1])
    return np.sqrt(v2)


def rate_cap_of(cfg: MPCConfig, vehicle: Any, s: np.ndarray, curvature: np.ndarray) -> np.ndarray | None:
    """:func:`steer_rate_cap` with the ``mpc`` section's ``rate_margin`` / ``rate_smoothing`` and the
    vehicle's steering rate (None with ``rate_margin = 0``: the speed law alone)."""
    if cfg.rate_margin <= 0.0:
        return None
    return steer_rate_cap(s, curvature, vehicle.wheelbase, vehicle.max_steer_rate, cfg.rate_margin, cfg.rate_smoothing,
                          max(cfg.v_progress, cfg.v_min))


def turn_mask_from_curvature(s: np.ndarray, curvature: np.ndarray, dilate: float = 0.5) -> np.ndarray:
    """Samples within ``dilate`` [m] of a sample with |κ| > TURN_CURVATURE."""
    hot = np.abs(curvature) > TURN_CURVATURE
    if not np.any(hot):
        return hot
    idx = np.flatnonzero(hot)
    near = np.searchsorted(s[idx], s)
    lo = np.abs(s - s[idx[np.clip(near - 1, 0, len(idx) - 1)]])
    hi = np.abs(s - s[idx[np.clip(near, 0, len(idx) - 1)]])
    return np.minimum(lo, hi) <= dilate


class MPCNavigator:
    """An MPC tracker as a controller. Factory: ``MPCNavigator(scenario, method)``, method
    'nmpc' (solver from ``mpc.solver``) or 'ltv_mpc'."""

    needs_camera = False
    waypoints = None  # not a recorder
    follows_waypoints = True  # tracks the recorded GPS path

    def __init__(self, scenario: Any, method: str = "nmpc") -> None:
        self.scenario = scenario
        self.vehicle = scenario.vehicle
        self.cfg: MPCConfig = scenario.mpc
        self.pp_cfg: PurePursuitConfig = scenario.pure_pursuit
        self.pid_cfg: PIDConfig = scenario.pid
        self.method = method
        if method not in ("nmpc", "ltv_mpc"):
            raise ConfigError(f"MPC method '{method}': choose 'nmpc' or 'ltv_mpc'")
        self.solver: Any = make_solver(self.cfg.solver if method == "nmpc" else "ltv_mpc", self.cfg, self.vehicle)
        self.name = f"nmpc-{self.cfg.solver}" if method == "nmpc" else "ltv_mpc"
        self.tracker = RecedingHorizonTracker(self.solver, self.cfg, self.vehicle, self.pp_cfg)

    # ------------------------------------------------------------------ reference
    def _reference(self, xy: np.ndarray, yaw: np.ndarray, s: np.ndarray, curvature: np.ndarray,
                   speed: np.ndarray | None, is_turn: np.ndarray | None, row_spacing: float) -> PathReference:
        v = self.vehicle
        if speed is None:
            speed = speed_profile(s, curvature, v.wheelbase, self.pp_cfg, min(self.cfg.v_max, v.max_speed),
                                  0.5 * v.max_accel, 0.5 * v.max_decel, rate_cap_of(self.cfg, v, s, curvature))
        if is_turn is None:
            is_turn = turn_mask_from_curvature(s, curvature)
        cl = cr = None
        if self.cfg.corridor:
            half = 0.5 * row_spacing
            cl, cr = np.where(is_turn, np.inf, half), np.where(is_turn, -np.inf, -half)
        return PathReference.from_arrays(xy, yaw, s, curvature, speed, cl, cr, is_turn)

    # ------------------------------------------------------------------ protocol
    def reset(self, ctx: EpisodeContext) -> None:
        self.ctx = ctx
        self.dt = ctx.dt
        self.geo = ctx.geo
        # The re-anchored speed plan asks the PID for at most speed_reanchor + a_max·dt above
        # the measured speed, so a stalled robot (climbing out of a gully) sees an error of
        # about that size for as long as it is stuck: the PID integrates such a persisting
        # error (optnav.planners.pid), so the motor builds what the climb needs.
        self.pid = speed_pid(self.pid_cfg, ctx.dt)
        self.steer_est = 0.0
        self.steer_cmd = 0.0
        self.v_set: float | None = None
        self._stopped_ticks = 0
        self._stall_ticks = 0
        self._row_spacing = self.scenario.field.row_spacing
        self._end_tol = 0.3
        self.gps = None
        if self.cfg.localization == "ekf":
            from optnav.navigators.gps import GPSNavigator

            self.gps = GPSNavigator(self.scenario)
            self.gps.reset(ctx)  # builds the recorded path and the localizer; refuses missing waypoints
            self._end_tol = self.gps.nav.end_tolerance
            self.path = None
        else:
            r = ctx.route
            self.path = r
            self.tracker.reset(self._reference(r.xy, r.yaw, r.s, r.curvature, np.asarray(r.speed, float),
                                               np.asarray(r.is_turn, bool), self._row_spacing))
        if self.gps is not None:
            self.tracker.reset()

    def _servo(self, steer_cmd: float) -> None:
        """Advance the steering estimate one tick toward the command (lag + rate limit)."""
        v = self.vehicle
        tau = v.steer_time_constant
        target = min(max(steer_cmd, -v.max_steer), v.max_steer)
        step = (target - self.steer_est) * (1.0 - math.exp(-self.dt / tau)) if tau > 0 else target - self.steer_est
        lim = v.max_steer_rate * self.dt
        self.steer_est += min(max(step, -lim), lim)

    def step(self, obs: Observation) -> Action:
        info = {k: math.nan for k in INFO_KEYS}
        events: tuple[str, ...] = ()
        tr = obs.truth
        if self.gps is not None:
            loc = self.gps.localizer
            loc.step(obs.t, obs.gps, obs.imu1, obs.imu2, obs.encoders)
            info.update(gps_counts(loc))
            if not loc.ready:
                self.pid.reset()
                info["v_target"] = 0.0
                return Action(motor=0.0, steer=0.0, info=info)
            if self.path is None:
                self.path = self.gps.path_field.in_frame(loc.navsat)
                p = self.path
                self.tracker.reset(self._reference(p.xy, p.yaw, p.s, p.curvature, None, None, self._row_spacing))
                events = (f"navsat datum set; {self.name} tracks the path ({p.length:.1f} m) in the EKF world frame",)
            pose = np.asarray(loc.pose, dtype=float)
            v_meas = float(loc.speed)
            est = loc.navsat.pose_to(self.geo, pose)
        else:
            pose = np.array([tr.x, tr.y, tr.yaw])
            v_meas = float(tr.vx)
            est = pose
        v_state = v_meas
        if self.cfg.output == "pid" and self.v_set is not None:
            # the PID makes the robot follow the speed set-point, so the plan continues from the
            # set-point (re-anchored when the robot falls behind) — planning from the measured
            # speed would only ever ask the PID for v_meas + a·dt and let drag win
            r = self.cfg.speed_reanchor
            v_state = min(max(self.v_set, v_meas - r), v_meas + r)
            # a robot pushed backwards (bounced off a gully edge) must not make the plan, and
            # so the PID set-point, follow it into reverse: it plans from ≥ v_min and drives on
            v_state = max(v_state, self.cfg.v_min)
        state = np.array([pose[0], pose[1], pose[2], v_state, self.steer_est])
        cmd = self.tracker.command(state, self.dt)
        if cmd.event:
            events = events + (f"{self.name}: {cmd.event}",)
        if self.cfg.output == "pid":
            motor = self.pid.step(max(cmd.speed, self.cfg.v_min) if not cmd.done else cmd.speed, v_meas, self.dt)
        else:
            c = self.pid.cfg
            motor = min(max(self.pid.feedforward(cmd.speed) + self.cfg.accel_gain * cmd.accel, c.u_min), c.u_max)
        self.steer_cmd = cmd.steer
        self.v_set = cmd.speed
        self._servo(cmd.steer)
        info.update({
            "est_x": float(est[0]), "est_y": float(est[1]), "est_yaw": float(est[2]),
            "est_err_m": math.hypot(est[0] - tr.x, est[1] - tr.y),
            "est_yaw_err": abs(wrap_angle(float(est[2]) - tr.yaw)),
            "v_est": v_meas, "steer_est": self.steer_est, "v_target": cmd.speed, "steer_target": cmd.steer,
            "accel_plan": cmd.accel, "path_s": cmd.s, "path_lateral": cmd.lateral,
            "mpc_solve_ms": 1e3 * cmd.solve_time, "mpc_source": SOURCE_CODE[cmd.source],
        })
        ref = self.tracker.ref
        assert ref is not None
        remaining = ref.s[-1] - cmd.s
        self._stopped_ticks = self._stopped_ticks + 1 if (v_meas < 0.05 and cmd.speed < 0.05) else 0
        stalled = v_meas < 0.05 and cmd.speed >= STALL_SPEED and not cmd.done
        self._stall_ticks = self._stall_ticks + 1 if stalled else 0
        if self._stall_ticks == max(1, round(STALL_TIME / self.dt)):  # once per stall: never silent
            msg = self.tracker._event(f"robot stalled at s = {cmd.s:.2f} m: speed {v_meas:.2f} m/s for {STALL_TIME:.0f} s "
                                      f"with set-point {cmd.speed:.2f} m/s (motor {motor:.2f})")
            events = events + (f"{self.name}: {msg}",)
        if remaining <= self._end_tol or (remaining <= END_STOP_RADIUS and self._stopped_ticks * self.dt >= 1.0):
            return Action(motor=0.0, steer=cmd.steer, info=info, events=events, done=True, stop_reason="path end reached")
        return Action(motor=motor, steer=cmd.steer, info=info, events=events)

    @property
    def stats(self) -> Any:
        return self.tracker.stats


def NMPCNavigator(scenario: Any) -> MPCNavigator:
    """Controller factory ``"nmpc"`` (solver from ``scenario.mpc.solver``)."""
    return MPCNavigator(scenario, "nmpc")


def LTVMPCNavigator(scenario: Any) -> MPCNavigator:
    """Controller factory ``"ltv_mpc"``."""
    return MPCNavigator(scenario, "ltv_mpc")


NMPCNavigator.follows_waypoints = LTVMPCNavigator.follows_waypoints = True  # type: ignore[attr-defined]
