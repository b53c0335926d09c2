"""The parts two or more navigators share, written once.

* set-up: the two-stage EKF localiser on the vehicle's wheel odometry (:func:`make_localizer`),
  the PID speed loop at the control period (:func:`speed_pid`) and the runner's on the wheel
  encoders (:class:`SpeedLoop`, for controllers that command a target speed), the localiser's GPS counters
  as log columns (:func:`gps_counts`);
* frames: robot-frame ↔ world transforms and carrying points seen from an earlier pose
  (:func:`to_frame`, :func:`from_frame`, :func:`carry`);
* vision: camera frame → perception result (:func:`make_perception`), and the latest frames'
  goal and boundary points carried into the robot frame now (:class:`SeenPath`,
  :class:`PathMemory`) — the visual and hybrid navigators;
* the DWA step (:class:`DWAStep`, :data:`DWA_INFO_KEYS`) — the visual and hybrid navigators.

Nothing here imports ``optnav.sim2d``; perception (torch for the U-Net) and the DWA (JAX) are
imported when a navigator that needs them is built.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.estimation.localizer import Localizer
from optnav.estimation.odometry import WheelOdometry
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.pid import PID, PIDConfig

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

# ------------------------------------------------------------------ set-up


def make_localizer(scenario: Scenario) -> Localizer:
    """The two-stage EKF (local: encoders + IMUs; global: + GPS) of ``scenario.ekf``, on wheel
    odometry and with the GPS antenna where ``scenario.vehicle`` says they are."""
    v = scenario.vehicle
    odo = WheelOdometry(v.encoder_ticks_per_rev, v.wheel_radius, v.track_width, v.wheelbase)
    return Localizer(scenario.ekf, odo, antenna_x=v.antenna_x, antenna_z=v.antenna_z)


def speed_pid(cfg: PIDConfig, dt: float, **update: Any) -> PID:
    """The PID speed loop of ``cfg`` run every ``dt`` [s] (the control period); ``update``
    overrides further :class:`PIDConfig` keys."""
    return PID(cfg.model_copy(update={"dt": dt, **update}))


class SpeedLoop:
    """The runner's low-level speed loop for :attr:`optnav.messages.Action.speed`: the PID of
    ``scenario.pid`` (every ``dt`` [s]) on the rear-wheel encoder speed, as a motor driver
    closes its loop on its own encoders — no estimator, no GPS."""

    def __init__(self, scenario: Scenario, dt: float) -> None:
        v = scenario.vehicle
        self.odometry = WheelOdometry(v.encoder_ticks_per_rev, v.wheel_radius, v.track_width, v.wheelbase)
        self.pid = speed_pid(scenario.pid, dt)
        self.dt = dt
        self.speed = 0.0  # last measured forward speed [m/s]

    def step(self, target: float, encoders: Any) -> float:
        """Motor command in [-1, 1] toward ``target`` [m/s]; ``encoders`` is the tick's reading or None."""
        if encoders is not None:
            reading = self.odometry.update(encoders)
            if reading is not None:
                self.speed = reading.speed
        return self.pid.step(float(target), self.speed, self.dt)


def gps_counts(localizer: Localizer) -> dict[str, float]:
    """The localiser's GPS fixes so far, fused / rejected by the gate / dropped (NaN or no fix)."""
    c = localizer.counters
    return {
        "gps_fused": float(c.gps_fused),
        "gps_rejected": float(c.gps_rejected),
        "gps_dropped": float(c.gps_dropped_nan + c.gps_dropped_quality),
    }


# ------------------------------------------------------------------ frames and poses


def to_frame(pose: np.ndarray, xy_world: np.ndarray) -> np.ndarray:
    """World points (…, 2) → the frame of ``pose`` = (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(xy_world, dtype=float) - pose[:2]
    out = np.empty_like(d)  # filled column by column: np.stack's overhead is most of the cost at K ≈ 10
    out[..., 0] = c * d[..., 0] + s * d[..., 1]
    out[..., 1] = -s * d[..., 0] + c * d[..., 1]
    return out


def from_frame(pose: np.ndarray, xy_local: np.ndarray) -> np.ndarray:
    """Points (…, 2) in the frame of ``pose`` → world."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    p = np.asarray(xy_local, dtype=float)
    out = np.empty(p.shape, dtype=float)
    out[..., 0] = pose[0] + c * p[..., 0] - s * p[..., 1]
    out[..., 1] = pose[1] + s * p[..., 0] + c * p[..., 1]
    return out


def carry(points: np.ndarray, pose_then: np.ndarray, pose_now: np.ndarray) -> np.ndarray:
    """Robot-frame points seen at ``pose_then`` → robot frame at ``pose_now`` (odometry poses)."""
    return to_frame(pose_now, from_frame(pose_then, points))


# ------------------------------------------------------------------ vision


class Perception:
    """CameraFrame → PerceptionResult for ``scenario.perception.mode`` ('unet', 'oracle' or
    'error-model'), built once per controller; :meth:`reset` gives each episode its own random
    stream (the oracle's faults, the error model's residual sequence), drawn from the episode's
    seed, so the trials of an experiment do not share one perception error sequence."""

    def __init__(self, scenario: Scenario) -> None:
        import importlib

        from optnav.perception.config import PERCEPTION_MODES

        spec = PERCEPTION_MODES[scenario.perception.mode]
        self.needs_image = spec.reads != "frame"  # the oracle and the error model read the ground-truth mask only
        module, name = spec.impl.split(":")
        cls = getattr(importlib.import_module(module), name)  # imported when needed: torch only for the U-Net
        seed = {"seed": scenario.seed} if spec.seeded else {}
        self.impl: Any = cls(scenario.camera, scenario.perception, **seed)
        self._fn = self.impl.process if spec.reads == "frame" else (lambda frame: self.impl.process(frame.image))

    def __call__(self, frame) -> Any:
        return self._fn(frame)

    def reset(self, seed: int) -> None:
        """Restart the random stream from ``seed`` (an episode's controller seed; the U-Net has none)."""
        reseed = getattr(self.impl, "reseed", None)
        if reseed is not None:
            reseed(int(np.random.SeedSequence([int(seed), PERCEPTION_STREAM]).generate_state(1)[0]))


PERCEPTION_STREAM = 5  # tag of the perception stream derived from a controller seed


def make_perception(scenario: Scenario) -> Perception:
    """The scenario's :class:`Perception` (call it on a CameraFrame; ``reset(seed)`` per episode)."""
    return Perception(scenario)


@dataclass(frozen=True)
class SeenPath:
    """One frame's perception, with the local-odometry pose it was seen from."""

    t: float
    pose: np.ndarray  # local odometry (x, y, yaw) at the frame
    result: Any  # optnav.perception.runtime.pipeline.PerceptionResult

    @property
    def obstacles(self) -> np.ndarray:
        return np.asarray(self.result.obstacles[: self.result.n_obstacles], dtype=float)


class PathMemory:
    """The latest frames' goal and boundary points, carried into the current robot frame."""

    def __init__(self, memory: float) -> None:
        self.memory = memory
        self.frames: deque[SeenPath] = deque()
        self.last: SeenPath | None = None  # newest frame with a path
        self.last_reason = ""

    def add(self, seen: SeenPath) -> None:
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


# ------------------------------------------------------------------ the DWA step

DWA_INFO_KEYS = ("dwa_v", "dwa_steer", "dwa_omega", "dwa_admissible", "dwa_clearance", "dwa_ms", "goal_x", "goal_y", "n_obstacles")


class DWAStep:
    """Goal + obstacles (robot frame now) → DWA plan → (steer, target speed); keeps δ₀ between ticks.

    A plan is held for one control interval ``dwa.interval`` [s] (the paper's camera period,
    5 fps): the dynamic window assumes the command is constant over the interval, so the
    planner runs at that rate, not at every 50 ms control tick (``__call__`` with ``t``)."""

    def __init__(self, scenario: Scenario) -> None:
        from optnav.planners.dwa import cached_dwa

        self.cfg: DWAConfig = scenario.dwa
        self.dwa = cached_dwa(self.cfg, scenario.vehicle)  # compiled once per process, not per episode
        self.reset()

    def reset(self) -> None:
        self.last_steer = 0.0
        self._held: tuple[float, Any, dict[str, float]] | None = None  # (plan time [s], plan, info)

    def release(self) -> None:
        """Drop the held plan: the next call plans."""
        self._held = None

    def warm_up(self) -> None:
        """Compile once before the run, so the first tick is not a multi-second outlier."""
        self.dwa.plan(0.0, 0.0, (2.0, 0.0), None)

    def held(self, t: float) -> tuple[Any, dict[str, float]] | None:
        """The held plan and its info at time ``t`` [s] while ``dwa.interval`` has not passed since it
        was made (what :meth:`__call__` returns then, whatever its goal and obstacles), else None: a
        caller asks first and builds the goal and obstacles only for a tick that plans."""
        if self._held is not None and t < self._held[0] + self.cfg.interval - 1e-9:
            _, plan, info = self._held
            return plan, dict(info, dwa_ms=0.0, dwa_replanned=0.0)
        return None

    def __call__(self, v0: float, goal: np.ndarray, obstacles: np.ndarray, t: float | None = None) -> tuple[Any, dict[str, float]]:
        """The plan for speed ``v0`` [m/s], ``goal`` (2,) and ``obstacles`` (M, 2) [m, robot frame];
        at time ``t`` [s] the last plan is returned until ``dwa.interval`` has passed since it was made."""
        if t is not None:
            held = self.held(t)
            if held is not None:
                return held
        t0 = time.perf_counter()
        plan = self.dwa.plan(max(v0, 0.0), self.last_steer, goal, obstacles)
        ms = (time.perf_counter() - t0) * 1e3
        self.last_steer = plan.steer
        info = {
            "dwa_v": plan.v, "dwa_steer": plan.steer, "dwa_omega": plan.omega, "dwa_admissible": float(plan.n_admissible),
            "dwa_clearance": plan.clearance if math.isfinite(plan.clearance) else -1.0, "dwa_ms": ms,
            "goal_x": float(goal[0]), "goal_y": float(goal[1]), "n_obstacles": float(len(obstacles)), "dwa_replanned": 1.0,
        }
        if t is not None:
            self._held = (float(t), plan, info)
        return plan, info
