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
DWA finds no admissible velocity for ``blocked_timeout`` seconds. Planners stay importable
without the simulator: nothing here imports ``optnav.sim2d``; perception is imported when
the navigator is built.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field

from optnav.config import Section
from optnav.messages import Action, EpisodeContext, Observation


class VisualNavConfig(Section):
    """Visual row navigation (scenario section ``visual``)."""

    memory: float = Field(0.35, ge=0.0, le=10.0, description="obstacles of frames up to this old are kept (carried by odometry) [s]")
    no_path_timeout: float = Field(0.6, gt=0.0, le=60.0, description="no path seen for this long → brake and stop [s]")
    blocked_timeout: float = Field(2.0, gt=0.0, le=60.0, description="no admissible DWA velocity, or DWA commanding below stall_speed, for this long → stop [s]")
    stall_speed: float = Field(0.05, ge=0.0, le=1.0, description="DWA speeds below this count as no way ahead (a robot crawling at full lock towards a boundary it misreads) [m/s]")
    stop_speed: float = Field(0.03, ge=0.0, le=1.0, description="speed below which a stopping robot counts as stopped [m/s]")


# ------------------------------------------------------------------ frames and poses


def to_frame(pose: np.ndarray, xy_world: np.ndarray) -> np.ndarray:
    """World points (…, 2) → the frame of ``pose`` = (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(xy_world, dtype=float) - pose[:2]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def from_frame(pose: np.ndarray, xy_local: np.ndarray) -> np.ndarray:
    """Points (…, 2) in the frame of ``pose`` → world."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    p = np.asarray(xy_local, dtype=float)
    return np.stack([pose[0] + c * p[..., 0] - s * p[..., 1], pose[1] + s * p[..., 0] + c * p[..., 1]], axis=-1)


def carry(points: np.ndarray, pose_then: np.ndarray, pose_now: np.ndarray) -> np.ndarray:
    """Robot-frame points seen at ``pose_then`` → robot frame at ``pose_now`` (odometry poses)."""
    return to_frame(pose_now, from_frame(pose_then, points))


@dataclass(frozen=True)
class SeenPath:
    """One frame's perception, with the local-odometry pose it was seen from."""

    t: float
    pose: np.ndarray  # local odometry (x, y, yaw) at the frame
    result: Any  # optnav.perception.pipeline.PerceptionResult

    @property
    def obstacles(self) -> np.ndarray:
        return np.asarray(self.result.obstacles[: self.result.n_obstacles], dtype=float)


class PathMemory:
    """The latest frames' goal and boundary points, carried into the current robot frame."""

    def __init__(self, memory: float) -> None:
        self.memory = memory
        self.frames: deque[SeenPath] = deque()
        self.last: SeenPath | None = None  # newest frame with a path
        self.last_any_t: float = -math.inf
        self.last_reason = ""

    def add(self, seen: SeenPath) -> None:
        self.last_any_t = seen.t
        if not seen.result.ok:
            self.last_reason = seen.result.reason
            return
        self.last = seen
        self.frames.append(seen)

    def age(self, t: float) -> float:
        return math.inf if self.last is None else t - self.last.t

    def goal(self, pose_now: np.ndarray) -> np.ndarray:
        assert self.last is not None
        return carry(np.asarray(self.last.result.goal_xy, dtype=float)[None], self.last.pose, pose_now)[0]

    def centerline(self, pose_now: np.ndarray) -> np.ndarray:
        assert self.last is not None
        return carry(np.asarray(self.last.result.centerline, dtype=float), self.last.pose, pose_now)

    def obstacles(self, t: float, pose_now: np.ndarray, limit: int) -> np.ndarray:
        """Boundary points of the frames within ``memory`` of the newest, newest first, ≤ ``limit``."""
        while self.frames and self.last is not None and self.last.t - self.frames[0].t > self.memory + 1e-9:
            self.frames.popleft()
        parts, n = [], 0
        for f in reversed(self.frames):
            pts = f.obstacles
            if n + len(pts) > limit:
                break
            parts.append(carry(pts, f.pose, pose_now) if len(pts) else pts)
            n += len(pts)
        return np.vstack(parts) if parts else np.zeros((0, 2))

    def clear(self) -> None:
        self.frames.clear()
        self.last = None


def make_perception(scenario) -> Any:
    """Callable CameraFrame → PerceptionResult for ``scenario.perception.mode`` ('unet' or 'oracle')."""
    mode = scenario.perception.mode
    if mode == "oracle":
        from optnav.perception.oracle import OraclePerception

        p = OraclePerception.from_scenario(scenario)
        return p.process
    from optnav.perception.pipeline import PathPerception

    p = PathPerception.from_scenario(scenario)
    return lambda frame: p.process(frame.image)


def local_odometry(scenario) -> Any:
    """A localizer (local EKF: encoders + IMUs; GPS fused into its global stage if given)."""
    from optnav.estimation.config import EKFConfig
    from optnav.estimation.localizer import Localizer
    from optnav.estimation.odometry import WheelOdometry

    v = scenario.vehicle
    odo = WheelOdometry(v.encoder_ticks_per_rev, v.wheel_radius, v.track_width, v.wheelbase)
    return Localizer(getattr(scenario, "ekf", None) or EKFConfig(), odo, antenna_x=v.antenna_x)


# ------------------------------------------------------------------ the DWA step shared with the hybrid navigator

DWA_INFO_KEYS = ("dwa_v", "dwa_steer", "dwa_omega", "dwa_admissible", "dwa_clearance", "dwa_ms", "goal_x", "goal_y", "n_obstacles")


class DWAStep:
    """Goal + obstacles (robot frame now) → DWA plan → (steer, target speed); keeps δ₀ between ticks."""

    def __init__(self, scenario) -> None:
        from optnav.planners.dwa.planner import cached_dwa
        from optnav.planners.dwa.config import DWAConfig

        self.cfg: DWAConfig = getattr(scenario, "dwa", None) or DWAConfig()
        self.dwa = cached_dwa(self.cfg, scenario.vehicle)  # compiled once per process, not per episode
        self.last_steer = 0.0

    def reset(self) -> None:
        self.last_steer = 0.0

    def warm_up(self) -> None:
        """Compile once before the run, so the first tick is not a multi-second outlier."""
        self.dwa.plan(0.0, 0.0, (2.0, 0.0), None)

    def __call__(self, v0: float, goal: np.ndarray, obstacles: np.ndarray) -> tuple[Any, dict[str, float]]:
        t0 = time.perf_counter()
        plan = self.dwa.plan(max(v0, 0.0), self.last_steer, goal, obstacles)
        ms = (time.perf_counter() - t0) * 1e3
        self.last_steer = plan.steer
        info = {
            "dwa_v": plan.v, "dwa_steer": plan.steer, "dwa_omega": plan.omega, "dwa_admissible": float(plan.n_admissible),
            "dwa_clearance": plan.clearance if math.isfinite(plan.clearance) else -1.0, "dwa_ms": ms,
            "goal_x": float(goal[0]), "goal_y": float(goal[1]), "n_obstacles": float(len(obstacles)),
        }
        return plan, info


# ------------------------------------------------------------------ the controller

INFO_KEYS = DWA_INFO_KEYS + ("v_est", "v_target", "perc_ok", "perc_age", "perc_offset", "perc_heading", "perc_ms")


class VisualNavigator:
    """Controller: camera → perception → DWA → PID. Factory: ``VisualNavigator(scenario)``."""

    name = "vision"
    needs_camera = True

    def __init__(self, scenario) -> None:
        from optnav.planners.pid import PID, PIDConfig

        self.scenario = scenario
        self.cfg: VisualNavConfig = getattr(scenario, "visual", None) or VisualNavConfig()
        self.perceive = make_perception(scenario)
        self.step_dwa = DWAStep(scenario)
        self.step_dwa.warm_up()
        self._pid_cls, self._pid_cfg = PID, getattr(scenario, "pid", None) or PIDConfig()

    def reset(self, ctx: EpisodeContext) -> None:
        self.dt = ctx.dt
        self.localizer = local_odometry(self.scenario)
        self.pid = self._pid_cls(self._pid_cfg.model_copy(update={"dt": ctx.dt}))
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
        from optnav.estimation.ekf import V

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

        goal = self.memory.goal(pose)
        obstacles = self.memory.obstacles(obs.t, pose, self.step_dwa.cfg.obstacle_pad)
        plan, dinfo = self.step_dwa(v_est, goal, obstacles)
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
