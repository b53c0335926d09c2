"""Messages between simulator, estimators and planners (like ROS message types), and the
interfaces the episode runner drives: :class:`Controller` and :class:`Camera`.

Plain frozen dataclasses so planners and estimators depend on these, not on the simulator.
Frames: world = local ENU at the field origin; body = x forward, y left; yaw CCW from x.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

# NMEA GGA fix-quality codes
FIX_NONE, FIX_SINGLE, FIX_RTK, FIX_FLOAT = 0, 1, 4, 5
FIX_NAMES = {FIX_NONE: "no fix", FIX_SINGLE: "single", 2: "DGPS", FIX_RTK: "RTK fixed", FIX_FLOAT: "RTK float"}


def fix_name(quality: int) -> str:
    """A GGA fix-quality code in words (unknown codes as ``quality N``)."""
    return FIX_NAMES.get(int(quality), f"quality {int(quality)}")


@dataclass(frozen=True)
class TrueState:
    """Ground truth of the robot at time t (rear-axle midpoint)."""

    t: float  # [s]
    x: float  # world [m]
    y: float  # world [m]
    yaw: float  # [rad]
    vx: float  # body forward speed [m/s]
    vy: float  # body lateral speed (skid) [m/s]
    yaw_rate: float  # [rad/s]
    steer: float  # actual ideal steering angle δ [rad]
    ax: float = 0.0  # body forward acceleration [m/s^2]
    ay: float = 0.0  # body lateral acceleration [m/s^2]
    wheel_angle_left: float = 0.0  # rear-left wheel rotation, accumulated [rad]
    wheel_angle_right: float = 0.0  # rear-right wheel rotation, accumulated [rad]
    roll: float = 0.0  # chassis roll from the ground [rad]
    pitch: float = 0.0  # chassis pitch from the ground [rad]

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw])


@dataclass(frozen=True)
class GPSFix:
    t: float
    lat: float  # [deg]
    lon: float  # [deg]
    quality: int  # FIX_* code
    sigma: float  # reported horizontal std [m]


@dataclass(frozen=True)
class IMUReading:
    t: float
    gyro_z: float  # yaw rate [rad/s]
    accel_x: float  # body forward [m/s^2]
    accel_y: float  # body left [m/s^2]
    heading: float  # compass yaw, CCW from east [rad]
    roll: float = float("nan")  # attitude from the AHRS: roll, left side up [rad] (NaN: no attitude output)
    pitch: float = float("nan")  # pitch, nose down positive as TrueState.pitch [rad]


@dataclass(frozen=True)
class EncoderReading:
    t: float
    ticks_left: int  # accumulated quadrature counts, rear-left
    ticks_right: int  # accumulated quadrature counts, rear-right


@dataclass(frozen=True)
class CameraFrame:
    t: float
    image: np.ndarray  # (H, W, 3) uint8 RGB
    mask: np.ndarray | None = None  # (H, W) bool ground-truth path mask
    pose: np.ndarray | None = None  # camera-carrier pose used to render (x, y, yaw), truth


@dataclass(frozen=True)
class Observation:
    """What a controller sees at a control tick. ``truth`` is for reference/oracle use only."""

    t: float
    truth: TrueState
    gps: GPSFix | None = None
    imu1: IMUReading | None = None
    imu2: IMUReading | None = None
    encoders: EncoderReading | None = None
    camera: CameraFrame | None = None


@dataclass(frozen=True)
class Action:
    """What a controller commands for one control tick, plus what to log.

    Either ``motor`` (the drive command itself) or ``speed`` (a target speed that the runner's
    PID speed loop, ``scenario.pid`` on the wheel-encoder speed, turns into the motor command:
    :class:`optnav.navigators.common.SpeedLoop`) — exactly one of the two. ``steer`` is always
    the steering servo's set-point; the simulated servo tracks it (lag and rate limit of
    ``scenario.vehicle``).
    """

    motor: float | None = None  # drive command in [-1, 1]; None: the runner tracks ``speed``
    steer: float = 0.0  # steering servo set-point δ_ref [rad]
    info: dict[str, float] = field(default_factory=dict)  # logged per tick (fixed keys per controller)
    events: tuple[str, ...] = ()  # e.g. "mode gps->dwa: path detected"
    done: bool = False  # controller asks to stop (route finished or safe stop)
    stop_reason: str = ""
    speed: float | None = None  # target forward speed [m/s] for the runner's PID, instead of ``motor``

    def __post_init__(self) -> None:
        if (self.motor is None) == (self.speed is None):
            raise ValueError(
                "Action: give exactly one of motor (drive command in [-1, 1]) or speed (target speed [m/s] "
                f"that the runner's PID tracks); got motor={self.motor!r}, speed={self.speed!r}"
            )


@dataclass
class EpisodeContext:
    """Handed to ``Controller.reset``: what is known before the run starts."""

    scenario: Any  # optnav.scenario.Scenario
    field: Any  # optnav.sim2d.field.Field
    route: Any  # optnav.sim2d.route.Route (the ground-truth desired path)
    geo: Any  # optnav.geo.GeoReference
    dt: float  # control period [s]
    seed: int
    waypoints: Any = None  # recorded waypoint table (lat, lon, ...) for GPS navigators
    # runners that call them give a list: ``hook(log)`` fills log columns a controller deferred to the
    # episode's end (one vectorised pass instead of a per-tick computation); None: compute per tick
    log_hooks: list[Callable[[Any], None]] | None = None


@runtime_checkable
class Controller(Protocol):
    """What the episode runner drives (:func:`optnav.experiments.episode.run_episode`).

    Per episode ``reset(ctx)`` once, then per control tick (every ``ctx.dt`` s)
    ``step(obs) -> Action``. The :class:`Observation` holds the tick's time, the sensors that
    have a new reading (``obs.gps`` / ``imu1`` / ``imu2`` / ``encoders``; ``None`` on ticks they
    have none), ``obs.camera`` only when ``needs_camera`` and a frame is due, and ``obs.truth``
    (for reference drivers, oracles and logging, not for control). The :class:`Action` is the
    steering set-point δ_ref [rad] and either the motor command in [-1, 1] or a target speed
    [m/s] that the runner's PID speed loop tracks; ``Action.info`` is logged as columns (the
    same keys every tick), ``Action.events`` are timestamped into the run's events,
    ``Action.done`` ends the episode (terminated, with ``Action.stop_reason``).

    Members with defaults (inherited by subclassing ``Controller``; a class that only matches
    structurally must define them): ``name`` (in the run's metrics; default the class name),
    ``needs_camera`` (default False), ``waypoints`` (the GPS fixes a recording controller
    kept, written to ``waypoints.csv``; default None: not a recorder). Optional attributes,
    not part of the protocol, read from the controller's class (or factory):
    ``follows_waypoints = True`` when ``reset`` follows ``ctx.waypoints`` (a recorded path;
    ``optnav run --waypoints`` is refused for one without it), and ``config_model``, a
    :class:`optnav.config.Section` subclass whose keys the scenario holds under
    ``[controller.params]`` (validated when it loads, read as ``scenario.controller.params``);
    ``needs_image = False`` on the instance when a camera controller reads only
    ``obs.camera.mask`` (the runner's camera then skips the colour render: ``image`` is None).

    Select one with ``controller.kind`` (:mod:`optnav.navigators`: a built-in name,
    ``"package.module:Class"``, ``"path/to/file.py:Class"`` or an ``optnav.controllers`` entry
    point); the factory is called ``Factory(scenario)``. Or hand an instance to
    ``run_episode(scenario, controller=...)``. Examples, run by the tests:
    ``examples/my_controller.py`` (a plug-in with its own gains on optnav's EKF and recorded
    path) and ``examples/straight_line_controller.py`` (the protocol alone, in ~20 lines).
    """

    needs_camera: bool = False
    waypoints: list[GPSFix] | None = None

    @property
    def name(self) -> str:
        return type(self).__name__

    def reset(self, ctx: EpisodeContext) -> None: ...

    def step(self, obs: Observation) -> Action: ...


@runtime_checkable
class Camera(Protocol):
    """A camera the runner renders from when the controller ``needs_camera``: frames every
    1 / ``rate_hz`` s of simulated time (``optnav.sim2d.camera.SyntheticCamera``, or a test's wrapper).
    An optional ``latency`` [s] (default 0) delays each frame's delivery to the controller."""

    rate_hz: float  # [Hz]

    def frame(self, truth: TrueState) -> CameraFrame: ...


def builder(cls: type) -> Callable[..., Any]:
    """A positional constructor of the frozen dataclass ``cls`` for the per-tick paths: every field
    given, in declaration order; the same instance (fields, equality, hash, frozen against later
    assignment) without the generated ``__init__``'s ``object.__setattr__`` per field (a
    ``TrueState`` a tick: 14 of them, a few µs). No validation: for the simulator's own messages."""
    names = tuple(f.name for f in fields(cls))
    # generated, as dataclasses generates __init__: one named parameter and one dict entry a field
    # (a third cheaper than filling the dict from zip(names, values))
    assert all(n.isidentifier() for n in names)
    fill = "".join(f"    d[{n!r}] = {n}\n" for n in names)
    ns: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    exec(f"def build_{cls.__name__}({', '.join(names)}):\n    o = _new(_cls)\n    d = o.__dict__\n{fill}    return o\n", ns)
    build: Callable[..., Any] = ns[f"build_{cls.__name__}"]
    return build
