"""The paper's second solution (§2.4–2.5): follow the row the camera sees with DWA.

Per camera frame: perception (U-Net, or the oracle on the ground-truth mask) → goal point on
the detected centreline ``perception.goal_distance`` (2.0 m) ahead and points sampled along
both boundaries, in the robot frame at the frame's time. The frame is stored with the
robot's local-odometry pose (wheel encoders + IMUs, the local EKF of the localizer).

Per control tick (20 Hz): the latest frames' goal and obstacles are carried into the robot
frame *now* by the odometry motion since each frame → DWA (v, ω) → steering
δ = atan(ω L / v) and target speed → PID speed loop → motor command.

The navigator stops (and reports why) when no path has been seen for ``no_path_timeout``
seconds (the row's end — the paper's visual navigation has no turning manoeuvre) or when
DWA finds no admissible velocity for ``blocked_timeout`` seconds. The path memory, the DWA
step and the set-up are shared with the hybrid navigator (:mod:`optnav.navigators.common`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
import time

import numpy as np
from pydantic import Field

from optnav.config import Section
from optnav.estimation.ekf import V
from optnav.messages import Action, EpisodeContext, Observation
from optnav.navigators.common import DWA_INFO_KEYS, DWAStep, PathMemory, SeenPath, make_localizer, make_perception, speed_pid

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario


class VisualNavConfig(Section):
    """Visual row navigation (scenario section ``visual``)."""

    memory: float = Field(0.35, ge=0.0, le=10.0, description="obstacles of frames up to this old are kept (carried by odometry) [s]")
    no_path_timeout: float = Field(0.6, gt=0.0, le=60.0, description="no path seen for this long → brake and stop [s]")
    blocked_timeout: float = Field(2.0, gt=0.0, le=60.0, description="no admissible DWA velocity, or DWA commanding below stall_speed, for this long → stop [s]")
    stall_speed: float = Field(0.05, ge=0.0, le=1.0, description="DWA speeds below this count as no way ahead (a robot crawling at full lock towards a boundary it misreads) [m/s]")
    stop_speed: float = Field(0.03, ge=0.0, le=1.0, description="speed below which a stopping robot counts as stopped [m/s]")


INFO_KEYS = DWA_INFO_KEYS + ("v_est", "v_target", "perc_ok", "perc_age", "perc_offset", "perc_heading", "perc_ms")


class VisualNavigator:
    """Controller: camera → perception → DWA → PID. Factory: ``VisualNavigator(scenario)``."""

    name = "vision"
    needs_camera = True
    waypoints = None  # not a recorder

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.cfg: VisualNavConfig = scenario.visual
        self.perception = self.perceive = make_perception(scenario)  # perceive: the frame → result step (a bench may wrap it)
        self.needs_image = self.perception.needs_image  # the runner's camera skips the colour render when False
        self.step_dwa = DWAStep(scenario)
        self.step_dwa.warm_up()

    def reset(self, ctx: EpisodeContext) -> None:
        self.dt = ctx.dt
        self.perception.reset(ctx.seed)  # each episode its own perception error stream
        self.localizer = make_localizer(self.scenario)
        self.pid = speed_pid(self.scenario.pid, ctx.dt)
        self.memory = PathMemory(self.cfg.memory)
        self.step_dwa.reset()
        self.blocked_since: float | None = None
        self.stopping: str = ""
        self.perc_ms = math.nan
        self.started: float | None = None

    def _perceive(self, obs: Observation, pose: np.ndarray) -> None:
        if obs.camera is None:
            return
        t0 = time.perf_counter()
        res = self.perceive(obs.camera)
        self.perc_ms = (time.perf_counter() - t0) * 1e3
        self.memory.add(SeenPath(obs.t, pose.copy(), res))

    def step(self, obs: Observation) -> Action:
        loc = self.localizer
        loc.step(obs.t, obs.gps, obs.imu1, obs.imu2, obs.encoders)
        info = {k: math.nan for k in INFO_KEYS}
        if not loc.initialized:  # compass averaging at standstill
            info["v_target"] = 0.0
            return Action(motor=0.0, steer=0.0, info=info)
        pose = loc.local.pose
        v_est = float(loc.local.x[V])
        if self.started is None:
            self.started = obs.t
        self._perceive(obs, pose)
        age = self.memory.age(obs.t)
        wait = obs.t - self.started if self.memory.last is None else age
        info.update(v_est=v_est, perc_age=age if math.isfinite(age) else -1.0, perc_ms=self.perc_ms)
        events: tuple[str, ...] = ()

        if self.stopping or wait > self.cfg.no_path_timeout or self.memory.last is None:
            if not self.stopping and wait > self.cfg.no_path_timeout:
                why = self.memory.last_reason or "no path detected"
                self.stopping = f"{why} for {self.cfg.no_path_timeout:.1f} s (end of row or lost row)"
                events = (f"braking: {self.stopping}",)
            return self._brake(v_est, info, events)

        held = self.step_dwa.held(obs.t)  # a plan is held over dwa.interval: the goal and obstacles only when it plans
        if held is not None:
            plan, dinfo = held
        else:
            goal = self.memory.goal(pose)
            obstacles = self.memory.obstacles(obs.t, pose, self.step_dwa.cfg.obstacle_pad)
            plan, dinfo = self.step_dwa(v_est, goal, obstacles, obs.t)
        info.update(dinfo)
        res = self.memory.last.result
        info.update(perc_ok=1.0, perc_offset=float(res.lateral_offset), perc_heading=float(res.heading_error))
        if not plan.ok or plan.v < self.cfg.stall_speed:
            self.blocked_since = obs.t if self.blocked_since is None else self.blocked_since
            if obs.t - self.blocked_since >= self.cfg.blocked_timeout:
                why = plan.reason if not plan.ok else f"DWA finds no way ahead (speed < {self.cfg.stall_speed:.2f} m/s)"
                self.stopping = f"blocked: {why} for {self.cfg.blocked_timeout:.1f} s"
                events = (f"braking: {self.stopping}",)
        else:
            self.blocked_since = None
        info["v_target"] = plan.v
        motor = self.pid.step(plan.v, v_est, self.dt)
        return Action(motor=motor, steer=plan.steer, info=info, events=events)

    def _brake(self, v_est: float, info: dict, events: tuple[str, ...]) -> Action:
        info["v_target"] = 0.0
        info["perc_ok"] = 0.0
        steer = self.step_dwa.last_steer
        if self.stopping and abs(v_est) <= self.cfg.stop_speed:
            return Action(motor=0.0, steer=steer, info=info, events=events, done=True, stop_reason=f"stopped: {self.stopping}")
        return Action(motor=self.pid.step(0.0, v_est, self.dt), steer=steer, info=info, events=events)
