"""The paper's first solution (§2.3): follow a recorded GPS path with EKF + pure pursuit + PID.

Per control tick (20 Hz):

1.–2. the building block :class:`~optnav.navigators.path_tracking.GPSPathTracking`: the
   two-stage EKF fuses the tick's encoder, IMU and GPS readings (until it is initialised and
   the navsat datum is set, the robot holds still), and the recorded path (lat/lon fixes →
   UTM → spline, 3 cm) is expressed in the EKF's world frame through the navsat transform;
3. pure pursuit on the *estimated* pose → steering δ and the target speed k/|δ|;
4. the PID speed loop on the estimated speed → motor command.

A lost fix (an outage, NaN fixes, fixes the gate rejects: none fused for
``navigation.lost_fix.gps_timeout``) is waited out (:mod:`optnav.navigators.waiting`): the robot
dead-reckons on the EKF (at ``creep_speed`` where one is set) for at most
``dead_reckoning_timeout``, then holds (brakes on, ``info['waiting'] = 1``, a
``"wait: …"`` event) until a fix is fused and the EKF's position std is within
``max_dead_reckoning_sigma`` again (``"resume after …"``), and past ``wait_timeout`` stops with
the reason ("stopped safely: gave up after waiting …").

The run is done when the estimate passes the end of the path. The per-tick ``info`` carries
the estimate in the field frame (``est_x``, ``est_y``, ``est_yaw``) and its error against
the ground truth (``est_err_m``) — the truth is used for that log only, never for control.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field

from optnav.config import Section
from optnav.messages import Action, EpisodeContext, Observation, builder
from optnav.navigators.common import speed_pid
from optnav.navigators.path_tracking import INFO_KEYS as TRACKING_KEYS
from optnav.navigators.path_tracking import GPSPathTracking
from optnav.navigators.waiting import FixWatch, LostFixConfig, SourceWait
from optnav.planners.global_path import GlobalPath, GlobalPathConfig
from optnav.planners.pid import PIDConfig
from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

INFO_KEYS = TRACKING_KEYS + ("v_target", "lookahead", "alpha", "waiting")
_ACTION = builder(Action)  # Action(motor, steer, info, events, done, stop_reason, speed), every field: the per-tick one


class NavigationConfig(Section):
    """GPS navigator settings (scenario section ``navigation``)."""

    path: GlobalPathConfig = GlobalPathConfig()
    end_tolerance: float = Field(0.0, ge=0.0, le=10.0, description="done when the estimate is this close to (or past) the path's end [m]")
    speed_source: Literal["ekf", "encoders"] = Field("ekf", description="speed fed to the PID: 'ekf' or raw 'encoders'")
    record_rtk_fixed: bool = Field(
        True,
        description="the recording run of gps_trials, hybrid_trials and tracker_comparison keeps RTK fix throughout "
        "(sensors.gps.float_probability = 0 for it), as a researcher re-drives a recording that dropped to float: "
        "a float stretch is a path offset of tens of centimetres (±0.3 m across a headland turn) that every trial "
        "would follow; the trials keep the scenario's GPS",
    )
    record_outages: bool = Field(
        True,
        description="the scheduled GPS outages (sensors.gps.outages) happen in the recording run too, which the "
        "path builder then refuses if it cannot bridge them; false: only the trials lose the fix (an ablation of "
        "outages while navigating, on a recording made without them)",
    )
    recorder: Literal["truth", "operator"] = Field(
        "truth",
        description="who drives the recording run of gps_trials, hybrid_trials and tracker_comparison: 'truth' (the "
        "reference driver, on the true pose) or 'operator' (a remote-control operator walking behind: reaction delay, "
        "intermittent corrections, a noisy view of the row, turns by eye; section 'operator')",
    )
    lost_fix: LostFixConfig = LostFixConfig()


class GPSNavigator:
    """Controller protocol: ``reset(ctx)``, ``step(obs) -> Action``. Factory: ``GPSNavigator(scenario)``.

    ``wait_for_fix=False``: no lost-fix policy of its own (a navigator that embeds this one and
    decides itself what a lost fix means, as the hybrid does)."""

    name = "gps"
    needs_camera = False
    waypoints = None  # not a recorder
    follows_waypoints = True  # reset() builds the path from ctx.waypoints

    def __init__(self, scenario: Scenario, wait_for_fix: bool = True) -> None:
        self.scenario = scenario
        self.vehicle = scenario.vehicle
        self.nav: NavigationConfig = scenario.navigation
        self.pp_cfg: PurePursuitConfig = scenario.pure_pursuit
        self.pid_cfg: PIDConfig = scenario.pid
        self.tracking: GPSPathTracking | None = None
        self.lost: LostFixConfig = self.nav.lost_fix
        self.wait_for_fix = wait_for_fix and self.lost.policy == "wait"

    # ------------------------------------------------------------------ protocol

    def reset(self, ctx: EpisodeContext) -> None:
        self.dt = ctx.dt
        self.tracking = GPSPathTracking.from_context(self.scenario, ctx, who="controller 'gps'")
        self.localizer = self.tracking.localizer
        self.path_field = self.tracking.path_field
        self.pp = PurePursuit(self.pp_cfg, self.vehicle)
        self._pursue: tuple[Any, Any, Any, list[float]] | None = None  # the compiled goal + steering (optnav.planners.pursuit_kernels) with the compiled EKF
        if self.tracking._fast:
            from optnav.planners import pursuit_kernels

            params = pursuit_kernels.parameters(self.pp_cfg, self.vehicle)
            self._pursue = (pursuit_kernels.pursue_goal, pursuit_kernels.steer_and_speed, params, params.tolist())
        self.pid = speed_pid(self.pid_cfg, ctx.dt)
        self.fix = FixWatch(self.lost.gps_timeout)
        self.wait = SourceWait(self.lost.wait_timeout, "the GPS fix")
        self.lost_since: float | None = None  # dead-reckoning without a fix since [s]
        self.stopping = ""  # the reason, once the robot brakes to end the run
        self.last_steer = 0.0
        self._length: tuple[Any, float] = (None, 0.0)  # (the estimate's path, its length [m])

    @property
    def path(self) -> GlobalPath | None:
        """The recorded path in the EKF world frame (None until the navsat datum is set)."""
        return self.tracking.path if self.tracking is not None else None

    def step(self, obs: Observation) -> Action:
        est = self.tracking.update(obs)
        if est is None:
            info = {k: math.nan for k in INFO_KEYS}  # the same columns, in the same order, every tick
            info.update(self.tracking.idle_info())
            info.update(v_target=0.0, waiting=0.0)
            self.pid.reset()
            return Action(motor=0.0, steer=0.0, info=info)
        pose, v_est, proj = est.pose, est.speed, est.projection
        if self._pursue is not None:
            out_steer, out_speed, out_alpha, out_lookahead = self._pursue_fast(proj.s, v_est)
        else:
            goal = self.pp.goal_on_path(est.path, proj.s, max(v_est, 0.0))
            out = self.pp.command(pose, goal, self.dt)
            out_steer, out_speed, out_alpha, out_lookahead = out.steer, out.speed, out.alpha, out.lookahead
        info = est.info  # this tick's own dict: TRACKING_KEYS in order, then the keys below (INFO_KEYS)
        info["v_target"] = float(out_speed)
        info["lookahead"] = float(out_lookahead)
        info["alpha"] = float(out_alpha)
        info["waiting"] = 0.0
        path = est.path
        if path is not self._length[0]:  # PathEstimate.remaining with the path's length read once
            self._length = (path, path.length)
        if float(self._length[1] - proj.s) <= self.nav.end_tolerance:
            return Action(motor=0.0, steer=out_steer, info=info, events=est.events, done=True, stop_reason="path end reached")
        if not self.wait_for_fix:
            return _ACTION(self.pid.step(out_speed, v_est, self.dt), out_steer, info, est.events, False, "", None)
        events = list(est.events)
        state = self._fix_state(obs.t, float(info["est_sigma_m"]), events)
        steer, v_target = out_steer, float(out_speed)
        if state in ("hold", "stop"):  # brakes: the speed loop holds 0 m/s, the wheels stay as they are
            steer, v_target = self.last_steer, 0.0
            info["waiting"] = float(state == "hold")
            if state == "stop" and abs(v_est) <= self.lost.stop_speed:
                return Action(motor=0.0, steer=steer, info=info, events=tuple(events), done=True,
                              stop_reason=f"stopped safely: {self.stopping}")
        elif state == "creep" and self.lost.creep_speed is not None:
            v_target = min(v_target, self.lost.creep_speed)
        info["v_target"] = v_target
        self.last_steer = steer
        # Action(motor, steer, info, events): every field given, a motor and no speed (optnav.messages.builder)
        return _ACTION(self.pid.step(v_target, v_est, self.dt), steer, info, tuple(events), False, "", None)

    def _pursue_fast(self, s: float, v_est: float) -> tuple[float, float, float, float]:
        """:meth:`PurePursuit.goal_on_path` + :meth:`~PurePursuit.command` → (steer, speed, alpha, lookahead) of
        :class:`PurePursuitOutput`: the goal in one compiled call (:func:`optnav.planners.pursuit_kernels.pursue_goal`)
        from the estimate's pose as floats (:attr:`GPSPathTracking.pose_floats`), the law on floats; the same state
        (the last steer) kept."""
        assert self._pursue is not None
        goal, law, params, plist = self._pursue
        pp = self.pp
        tr = self.tracking
        x, y, yaw = tr.pose_floats
        gx, gy, alpha = goal(tr.columns, params, float(s), max(v_est, 0.0), x, y, yaw)
        steer, v, ld = law(plist, gx, gy, alpha, pp._last_steer, self.dt)
        pp._last_steer = steer
        return steer, v, alpha, ld

    def _fix_state(self, t: float, sigma: float, events: list[str]) -> str:
        """This tick's answer to a lost fix: ``"track"`` (a fix fused lately), ``"creep"`` (dead-reckoning
        at ``creep_speed``), ``"hold"`` (brakes on, waiting for the fix) or ``"stop"`` (gave up).
        ``sigma``: the EKF's position std [m]."""
        c = self.lost
        gps_ok = self.fix.ok(t, self.localizer.counters)
        if self.stopping:
            return "stop"
        outcome = ""  # SourceWait.check's answer while no wait runs; the message only for a running one
        if self.wait.active:
            back = f"GPS fix back (position std {sigma:.2f} m)" if gps_ok and sigma <= c.max_dead_reckoning_sigma else ""
            outcome = self.wait.check(t, back, events)
        if outcome == "wait":
            return "hold"
        if outcome == "give up":
            self.stopping = self.wait.reason
            return "stop"
        if gps_ok:
            if self.lost_since is not None and outcome != "resume":
                events.append(f"GPS fix back after {t - self.lost_since:.1f} s of dead-reckoning")
            self.lost_since = None
            return "track"
        if self.lost_since is None:
            self.lost_since = t
            cap = f" at {c.creep_speed:.2f} m/s at most" if c.creep_speed is not None else ""
            events.append(f"GPS lost (no fix fused for {self.fix.age(t):.1f} s): dead-reckoning{cap}")
        drove = t - self.lost_since
        lost = ""
        if drove >= c.dead_reckoning_timeout:
            lost = f"GPS lost: dead-reckoned {drove:.1f} s"
        elif sigma > c.max_dead_reckoning_sigma:
            lost = f"GPS lost: dead-reckoning std {sigma:.2f} m > {c.max_dead_reckoning_sigma:.2f} m after {drove:.1f} s"
        if not lost:
            return "creep"
        if c.wait_timeout > 0.0:
            self.wait.start(t, lost, events)
            return "hold"
        self.stopping = lost
        events.append(f"stop: {lost}")
        return "stop"
