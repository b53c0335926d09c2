"""The episode runner: world, sensors, a controller and the log, stepped at the control rate.

One control tick (period dt = 1 / ``sim.control_hz``, 50 ms in the paper), in three parts:

- **stepping** (:class:`_Simulation`): the sensors read the true state (each sensor only when
  due: ``None`` otherwise), a camera frame is rendered when due if the controller
  ``needs_camera``; ``controller.step(Observation) -> Action``; an action that gives a target
  ``speed`` instead of a ``motor`` command has it turned into one by the runner's PID speed
  loop on the wheel encoders (:class:`optnav.navigators.common.SpeedLoop`); unless the action
  ends the run, ``World.step(motor, steer, dt)`` advances the physics (substeps inside the world);
- **logging** (:class:`_EpisodeLog`): the tick's state, command, the controller's
  ``Action.info`` and ``Action.events``, and every GPS fix;
- **termination**, as Gymnasium defines it (:mod:`optnav.experiments.termination`):
  ``is_terminated`` — the task ended (the controller says done: its route is finished or it
  stopped safely; the robot crossed the end of the route) — and ``is_truncated`` — cut short
  from outside the task (the state stopped being finite; no progress along the route, Nav2's
  progress checker; ``max_time``, default route length over its slowest reference speed × 3 +
  20 s). Each gives its reason (``metrics['stop_reason']``); a terminated tick wins over a
  truncated one.

  A stall (``stop_reason = "stuck: …"``) is a truncation: like the time limit it is a limit
  put on the episode from outside — a window of time that passed without progress — not a
  terminal state of the task. The stuck state is not absorbing (more time or more effort,
  another controller, could go on from it), so in Gymnasium's terms the episode was cut
  short rather than ended; a learner must bootstrap from it, not treat it as final.

:class:`Episode` holds the three for one episode and applies one tick at a time:
:func:`run_episode` loops over it with a controller, :class:`optnav.envs.RowFieldEnv` steps
it with an agent's actions.

The controller follows :class:`optnav.messages.Controller`; the camera
:class:`optnav.messages.Camera`. When a controller needs a camera and none is given, the runner
builds one with :func:`episode_camera` (``optnav.sim2d.camera.make_camera``) (``scenario.camera``,
rate ``camera.rate_hz``, frames reach the controller ``camera.latency`` after they were taken).

Seeds: one field, many trials. The ground — plants, gaps, weeds (``generate_field``) and the
terrain with its gullies (the world's stream) — comes from the *field seed*
(:func:`field_seed`: ``field.seed``, else ``scenario.seed``), so a recording and every trial of
a scenario drive the same field; the episode seed changes only what differs between runs:
sensor noise, the camera and the controller (the recording operator), independent streams
derived from it with :func:`derive_seed`.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field as dc_field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from optnav.config import ConfigError
from optnav.messages import Action, Camera, CameraFrame, Controller, EpisodeContext, GPSFix, Observation, TrueState, builder
from optnav.experiments.completion import route_completed
from optnav.metrics import crop_damage, reference_offset, reference_point_metrics, reference_track, wait_metrics
from optnav.experiments.boundary import ControllerBoundary, build_controller
from optnav.experiments.termination import (
    MAX_TIME, EndGate, ProgressChecker, default_max_time, is_terminated, is_truncated, nan_state,
)

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario
    from optnav.sim2d.camera import SyntheticCamera

SEED_TAGS = {"world": 1, "sensors": 2, "camera": 3, "controller": 4}

LOG_COLUMNS = ("t", "x", "y", "yaw", "v", "vy", "yaw_rate", "steer", "steer_cmd", "motor", "crop_contacts")
LOG_UNITS = {  # unit of each LOG_COLUMNS column, written into log.parquet's schema metadata
    "t": "s", "x": "m", "y": "m", "yaw": "rad", "v": "m/s", "vy": "m/s", "yaw_rate": "rad/s",
    "steer": "rad", "steer_cmd": "rad", "motor": "-", "crop_contacts": "count",
}


def log_units(result: "EpisodeResult") -> dict[str, str]:
    """Unit of each column of ``result.log``: :data:`LOG_UNITS`, the controller's ``info_units``
    (``{key: unit}``, optional), then the name's suffix (:func:`optnav.files.column_unit`)."""
    from optnav.files import column_unit

    known = {**result.extras.get("info_units", {}), **LOG_UNITS}
    return {str(c): column_unit(str(c), known) for c in result.log.columns}


def field_seed(scenario: Scenario) -> int:
    """The seed of the scenario's ground: ``field.seed`` if set, else ``scenario.seed`` (never the trial's)."""
    return int(scenario.field.seed if scenario.field.seed is not None else scenario.seed)


GROUND_CACHE_SIZE = 4  # fields a process keeps (a sweep worker runs many cells of few fields)
_GROUND_CACHE: dict[tuple, tuple] = {}


def field_route_terrain(scenario: Scenario, ground: int) -> tuple[Any, Any, Any]:
    """The field, its coverage route and its terrain for field seed ``ground``, built once per
    process and reused while the keys they depend on are the same (``field``, ``route``,
    ``vehicle``, ``terrain`` and the seed): the recording and every trial of an experiment, and
    a sweep worker's successive runs on one field, then skip the field build. All three are
    read-only after they are built."""
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.route import coverage_route
    from optnav.sim2d.terrain import Terrain

    key = (int(ground), *(getattr(scenario, k).model_dump_json() for k in ("field", "route", "vehicle", "terrain")))
    hit = _GROUND_CACHE.pop(key, None)
    if hit is None:
        fld = generate_field(scenario.field, ground)
        route = coverage_route(fld, scenario.route, scenario.vehicle)
        terrain = Terrain(scenario.terrain, fld.bounds, derive_seed(ground, "world"), getattr(fld, "row_direction", (1.0, 0.0)))
        hit = (fld, route, terrain)
    _GROUND_CACHE[key] = hit  # most recent last
    while len(_GROUND_CACHE) > GROUND_CACHE_SIZE:
        _GROUND_CACHE.pop(next(iter(_GROUND_CACHE)))
    return hit


def derive_seed(seed: int, stream: str) -> int:
    """Independent 32-bit seed for ``stream`` ('world', 'sensors', 'camera', 'controller')."""
    tag = SEED_TAGS[stream]
    return int(np.random.SeedSequence([int(seed), tag]).generate_state(1)[0])


@dataclass
class EpisodeResult:
    """Everything one run produced. Frames and units as in :mod:`optnav.messages`."""

    scenario: Any
    field: Any
    route: Any
    log: pd.DataFrame  # one row per control tick: LOG_COLUMNS + the controller's Action.info keys
    events: list[tuple[float, str]]  # (t [s], text): mode switches, stop reason, ...
    metrics: dict[str, Any]  # JSON-ready (see optnav.metrics.trajectory_metrics + run keys)
    gps_fixes: pd.DataFrame  # every fix the sensors produced: time, lat, lon, fix_quality, sigma
    waypoints: list[GPSFix] | None  # what the controller recorded (reference driver), else None
    final_state: TrueState | None = None
    stop_reason: str = ""
    terminated: bool = False  # the task ended (stop_reason says how) ...
    truncated: bool = False  # ... or it was cut short (time limit, non-finite state)
    extras: dict[str, Any] = dc_field(default_factory=dict)

    @property
    def driven_xy(self) -> np.ndarray:
        """(N, 2) driven path of the rear-axle midpoint [m], including the final state."""
        xy = self.log[["x", "y"]].to_numpy()
        if self.final_state is not None:
            xy = np.vstack([xy, [[self.final_state.x, self.final_state.y]]])
        return xy

    @property
    def antenna_xy(self) -> np.ndarray:
        """(F, 2) the logged GPS antenna track [m, world frame]: every fix the controller
        received, noise and faults included (NaN fixes dropped, as a logger would) — what the
        paper logged and compared with its recorded path."""
        f = self.gps_fixes
        if not len(f):
            return np.zeros((0, 2))
        lat, lon = f["lat"].to_numpy(dtype=float), f["lon"].to_numpy(dtype=float)
        ok = np.isfinite(lat) & np.isfinite(lon)
        x, y = self.field.geo.to_local(lat[ok], lon[ok])
        return np.column_stack([np.asarray(x, float), np.asarray(y, float)])

    @property
    def driven_yaw(self) -> np.ndarray:
        """(N,) heading [rad] along :attr:`driven_xy`."""
        yaw = self.log["yaw"].to_numpy()
        return np.append(yaw, self.final_state.yaw) if self.final_state is not None else yaw

    def driven_at(self, point: str) -> np.ndarray:
        """(N, 2) driven path [m] of the robot point ``point`` (``metrics.reference_point``:
        rear_axle, front_axle, antenna, chassis_centre), including the final state."""
        return reference_track(self.driven_xy, self.driven_yaw, reference_offset(point, self.scenario.vehicle))

    def metrics_at(self, point: str) -> dict[str, Any]:
        """The trajectory metrics (:func:`~optnav.metrics.reference_point_metrics`) of the robot
        point ``point``, whatever the scenario's ``metrics.reference_point``."""
        xy, yaw = self.driven_xy, self.driven_yaw
        ok = np.isfinite(xy).all(axis=1) & np.isfinite(yaw)
        r = self.route
        return reference_point_metrics(r.xy, xy[ok], yaw[ok], reference_offset(point, self.scenario.vehicle), r.is_turn, r.path_index)

    @property
    def reference_xy(self) -> np.ndarray:
        """The driven path of the point the metrics measure (``scenario.metrics.reference_point``)."""
        return self.driven_at(self.scenario.metrics.reference_point)


def episode_camera(scenario: Scenario, fld, seed: int) -> SyntheticCamera:
    """The synthetic camera for ``scenario`` (``optnav.sim2d.camera``), at ``scenario.camera.rate_hz``: its
    ``camera`` section, the robot's footprint (``vehicle``) and the crop's stage (``field.growth_days``)."""
    from optnav.sim2d.camera import make_camera

    return make_camera(scenario.camera, scenario.vehicle, fld, seed, scenario.field.growth_days)


_LOG_SET = frozenset(LOG_COLUMNS)
_OBSERVATION = builder(Observation)  # Observation(t, truth, gps, imu1, imu2, encoders, camera), every field


def _typed(col: pd.Series) -> pd.Series:
    """An info column in its own dtype: text → categorical; bools / ints with gaps → pandas'
    nullable boolean / Int64; numbers as they are."""
    if isinstance(col.dtype, pd.CategoricalDtype):
        return col
    if col.dtype != object:  # pandas' own text dtype (pandas ≥ 3) is text too
        return col.astype("category") if pd.api.types.is_string_dtype(col.dtype) else col
    present = col.dropna()
    if len(present) and all(isinstance(v, str) for v in present):
        return col.astype("category")
    if len(present) and all(isinstance(v, (bool, np.bool_)) for v in present):
        return col.astype("boolean")
    if len(present) and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in present):
        return col.astype("Int64")
    return col


class _EpisodeLog:
    """One episode's record: per tick ``LOG_COLUMNS`` + the controller's ``Action.info`` keys,
    the ``(t, text)`` events and every GPS fix the sensors produced."""

    def __init__(self) -> None:
        self.cols: dict[str, list] = {c: [] for c in LOG_COLUMNS}
        self._row = tuple(self.cols[c].append for c in LOG_COLUMNS)
        self.infos: list[dict] = []
        self.events: list[tuple[float, str]] = []
        self.fixes: list[GPSFix] = []

    def tick(self, obs: Observation, action: Action, motor: float, crop_contacts: int) -> None:
        s = obs.truth
        t, x, y, yaw, v, vy, r, st, sc, m, cc = self._row  # list appends, in LOG_COLUMNS order
        t(obs.t)
        x(s.x)
        y(s.y)
        yaw(s.yaw)
        v(s.vx)
        vy(s.vy)
        r(s.yaw_rate)
        st(s.steer)
        sc(action.steer)
        m(motor)
        cc(crop_contacts)
        if obs.gps is not None:
            self.fixes.append(obs.gps)
        info = action.info
        if info and not _LOG_SET.isdisjoint(info):
            clash = sorted(_LOG_SET.intersection(info))
            raise ConfigError(
                f"the controller's Action.info key(s) {', '.join(repr(c) for c in clash)} clash with the log's own "
                f"column(s) ({', '.join(LOG_COLUMNS)}): rename them"
            )
        self.infos.append(info)
        if action.events:
            self.events.extend((obs.t, e) for e in action.events)

    def table(self) -> pd.DataFrame:
        """The per-tick log in its own dtypes: floats, ``crop_contacts`` int64, and the info keys as
        the controller gave them (int64 and bool columns stay so, with pandas' nullable types where a
        tick left them out; text, e.g. the hybrid's ``mode``, becomes a categorical)."""
        log = pd.DataFrame({c: np.asarray(v, dtype=float) for c, v in self.cols.items()})
        log["crop_contacts"] = log["crop_contacts"].astype(np.int64)
        if self.infos and any(self.infos):
            info_df = pd.DataFrame.from_records(self.infos)
            for c in info_df.columns:
                info_df[c] = _typed(info_df[c])
            log = pd.concat([log, info_df], axis=1)
        return log

    def gps_table(self) -> pd.DataFrame:
        f = self.fixes
        return pd.DataFrame(
            {
                "time": [x.t for x in f],
                "lat": [x.lat for x in f],
                "lon": [x.lon for x in f],
                "fix_quality": np.asarray([x.quality for x in f], dtype=int),
                "sigma": [x.sigma for x in f],
            }
        )


class _Simulation:
    """The stepping part: what the controller observes at time t, and what its action does.

    The camera takes a frame every 1 / ``rate_hz`` s; the controller gets it ``latency`` s later
    (the camera's optional attribute, default 0: camera + processing, ``camera.latency``), at the
    first tick at or after that, with ``frame.t`` still the time it was taken. With several
    frames ready at once (a latency that is not a multiple of the tick) the newest is handed
    over and the older ones dropped, as a pipeline that processes the latest image does.
    """

    def __init__(self, world, sensors, camera: Camera | None, truth: TrueState) -> None:
        self.world, self.sensors, self.camera, self.truth = world, sensors, camera, truth
        self.cam_period = 1.0 / float(camera.rate_hz) if camera is not None else math.inf
        self.cam_latency = float(getattr(camera, "latency", 0.0)) if camera is not None else 0.0
        self.next_cam_t = 0.0
        self.in_flight: deque[tuple[float, CameraFrame]] = deque()  # (time taken [s], frame)

    def observe(self, t: float) -> Observation:
        gps, imu1, imu2, encoders = self.sensors.readings(self.truth)
        if self.camera is not None and t + 1e-9 >= self.next_cam_t:
            self.in_flight.append((t, self.camera.frame(self.truth)))
            self.next_cam_t += self.cam_period
        frame = None
        while self.in_flight and self.in_flight[0][0] + self.cam_latency <= t + 1e-9:
            frame = self.in_flight.popleft()[1]
        return _OBSERVATION(t, self.truth, gps, imu1, imu2, encoders, frame)

    def advance(self, motor: float, steer: float, dt: float) -> None:
        self.truth = self.world.step(motor, steer, dt)


class Episode:
    """One episode's live parts, stepped one control tick at a time from outside.

    The loop of :func:`run_episode` and of :class:`optnav.envs.RowFieldEnv` (which feeds it an
    agent's actions instead of a controller's): build with the scenario and seed, hand
    :meth:`context` to the controller's ``reset``, :meth:`start`, then per tick
    ``obs = ep.observe()`` → an :class:`Action` → ``ep.apply(obs, action)``, until that returns
    a reason. Fields, route, world, sensors and camera are built as :func:`run_episode`
    documents (seed streams from :func:`derive_seed`).
    """

    def __init__(
        self, scenario: Scenario, seed: int, needs_camera: bool, camera: Camera | None = None, max_time: float | None = None,
        needs_image: bool = True,
    ) -> None:
        from optnav.sim2d.sensors import SensorSuite
        from optnav.sim2d.world import World

        self.scenario, self.seed = scenario, int(seed)
        ground = field_seed(scenario)
        self.field, self.route, terrain = fld, route, _ = field_route_terrain(scenario, ground)
        self.world = World(scenario.world, fld, derive_seed(ground, "world"), terrain=terrain)  # the world's stream is the terrain's
        self.sensors = SensorSuite(scenario.sensors, scenario.vehicle, fld.geo, derive_seed(seed, "sensors"))

        self.dt = dt = 1.0 / scenario.sim.control_hz
        if max_time is None:
            max_time = scenario.sim.max_time if scenario.sim.max_time is not None else default_max_time(route)
        self.max_time = float(max_time)
        self.max_ticks = int(math.ceil(max_time / dt))

        if not needs_camera:
            camera = None
        elif camera is None:
            camera = episode_camera(scenario, fld, derive_seed(seed, "camera"))
            if not needs_image and hasattr(camera, "images"):  # a mask-only perception: no colour render
                camera.images = False
        self.camera = camera
        self.k = 0  # ticks applied so far
        self.stop_reason, self.terminated = MAX_TIME, False  # is_truncated says so on the last tick at the latest
        self.t_end = 0.0  # time of the last finite state [s]

    def context(self, waypoints=None) -> EpisodeContext:
        """What the controller's ``reset`` gets."""
        fld = self.field
        return EpisodeContext(
            scenario=self.scenario, field=fld, route=self.route, geo=fld.geo, dt=self.dt,
            seed=derive_seed(self.seed, "controller"), waypoints=waypoints,
        )

    def start(self) -> None:
        """Put the robot at rest on the route's start; reset the end gate, progress checker and log."""
        from optnav.navigators.common import SpeedLoop

        route = self.route
        x0, y0 = float(route.xy[0, 0]), float(route.xy[0, 1])
        self.sim = _Simulation(self.world, self.sensors, self.camera, self.world.reset(pose=(x0, y0, float(route.yaw[0])), speed=0.0))
        self.gate = EndGate(route)
        self.progress = ProgressChecker(self.scenario.sim.stuck_time, self.scenario.sim.stuck_distance)
        self.record = _EpisodeLog()
        self.speed_loop = SpeedLoop(self.scenario, self.dt)  # used only by actions that give a target speed

    @property
    def truth(self) -> TrueState:
        return self.sim.truth

    def observe(self) -> Observation:
        """The sensors' readings (and camera frame) at the current tick's time k·dt."""
        return self.sim.observe(self.k * self.dt)

    def apply(self, obs: Observation, action: Action, controller=None) -> tuple[str, str]:
        """Log the tick, step the physics (unless ``action.done``), check the end:
        ``(terminated reason, truncated reason)``, each "" when it does not apply (a terminated
        tick wins: the truncation is not checked then). ``controller`` names its mode in a stuck message."""
        k, dt, sim = self.k, self.dt, self.sim
        motor = action.motor if action.motor is not None else self.speed_loop.step(action.speed, obs.encoders)
        self.record.tick(obs, action, motor, self.world.crop_contacts)
        if not action.done:
            sim.advance(motor, action.steer, dt)
        done = is_terminated(action, sim.truth, self.gate)
        cut = "" if done else is_truncated(sim.truth, k, self.max_ticks, dt, self.progress, self.gate, action, motor, controller)
        self.k = k + 1
        if done or cut:
            self.stop_reason, self.terminated = done or cut, bool(done)
            self.t_end = k * dt if action.done or nan_state(sim.truth) else (k + 1) * dt
        return done, cut


def run_episode(
    scenario: Scenario,
    controller: str | Controller | None = None,
    seed: int | None = None,
    progress: bool = False,
    camera: Camera | None = None,
    waypoints=None,
    max_time: float | None = None,
) -> EpisodeResult:
    """Run one episode of ``scenario`` and return its log, events and metrics.

    ``controller``: None (use ``scenario.controller.kind``), a name from
    :data:`optnav.navigators.CONTROLLERS`, or a :class:`~optnav.messages.Controller`.
    ``seed``: defaults to ``scenario.seed``. ``waypoints``: handed to the controller in the
    :class:`EpisodeContext` (a recorded table for GPS navigators). ``max_time`` [s] overrides
    ``scenario.sim.max_time`` and the route-based default.
    """
    wall0 = time.perf_counter()
    seed = scenario.seed if seed is None else int(seed)
    controller, controller_name, guard = _resolve_controller(scenario, controller)
    ep = Episode(scenario, seed, bool(controller.needs_camera), camera, max_time,
                 needs_image=bool(getattr(controller, "needs_image", True)))
    ctx = ep.context(waypoints)
    ctx.log_hooks = []  # columns the controller fills once, at the end (GPSPathTracking's logged estimate)
    guard.reset(ctx)
    ep.start()
    loop0 = time.perf_counter()
    loop_wall, loop_cpu = _drive(ep, guard, controller, progress, scenario.name)
    ep.record.events.append((ep.t_end, f"stop: {ep.stop_reason}"))
    log = ep.record.table()
    for hook in ctx.log_hooks:
        hook(log)
    metrics = _episode_metrics(ep, log, controller_name, seed)
    metrics["wall_time_s"] = float(time.perf_counter() - wall0)
    return EpisodeResult(
        scenario=scenario,
        field=ep.field,
        route=ep.route,
        log=log,
        events=ep.record.events,
        metrics=metrics,
        gps_fixes=ep.record.gps_table(),
        waypoints=controller.waypoints,
        final_state=ep.truth,
        stop_reason=ep.stop_reason,
        terminated=ep.terminated,
        truncated=not ep.terminated,
        extras={
            "loop_wall_s": loop_wall,
            "loop_cpu_s": loop_cpu,
            "setup_wall_s": loop0 - wall0,
            "contacted_plants": np.asarray(sorted(ep.world.contacted_plants), dtype=int),
            "info_units": dict(getattr(controller, "info_units", None) or {}),
        },
    )


def _resolve_controller(scenario: Scenario, controller: str | Controller | None) -> tuple[Controller, str, ControllerBoundary]:
    """The controller to drive (built from its name when given one), the name the metrics give it
    (a built-in's registry key, else its own ``name``) and the boundary that checks its actions."""
    from optnav.navigators import CONTROLLERS

    controller_name = ""
    kind_given = controller is None or isinstance(controller, str)
    kind = ""
    if kind_given:  # the metrics name a built-in by its registry key
        kind = (controller if isinstance(controller, str) else "") or scenario.controller.kind
        controller = build_controller(kind, scenario)
        controller_name = kind if kind in CONTROLLERS else ""  # a plug-in: its own name
    if not isinstance(controller, Controller):
        raise TypeError(
            f"{type(controller).__name__} does not follow optnav.messages.Controller (name, needs_camera, "
            "waypoints, reset, step): subclass Controller for the defaults"
        )
    controller_name = controller_name or str(controller.name)
    # checked actions, a plug-in's exception as its own (optnav.experiments.boundary)
    return controller, controller_name, ControllerBoundary(controller, kind if kind_given else controller_name)


def _drive(ep: Episode, guard: ControllerBoundary, controller: Controller, progress: bool, name: str) -> tuple[float, float]:
    """The control loop, tick by tick until the episode ends (a progress bar on a terminal); its wall and CPU time [s]."""
    route, gate, dt = ep.route, ep.gate, ep.dt
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=int(math.ceil(route.s[-1])), unit="m", desc=f"{name} (route)", leave=False, dynamic_ncols=True)
    bar_every = max(1, int(round(1.0 / dt)))  # refresh once per simulated second
    bar_done = 0

    loop0 = time.perf_counter()
    cpu0 = time.process_time()
    try:
        for k in range(ep.max_ticks):
            obs = ep.observe()
            action: Action = guard.step(obs, k)
            done, cut = ep.apply(obs, action, controller)
            if done or cut:
                break
            if bar is not None and k % bar_every == 0:
                done_m = int(gate.s[gate.idx] - gate.s[0])
                bar.update(done_m - bar_done)
                bar_done = done_m
    finally:
        if bar is not None:
            bar.close()
    return time.perf_counter() - loop0, time.process_time() - cpu0


def _episode_metrics(ep: Episode, log: pd.DataFrame, controller_name: str, seed: int) -> dict:
    """The run's ``metrics.json`` keys (but its wall time): tracking errors of the metrics'
    reference point against the route, crop damage, waits, the sensors' counters."""
    scenario, route, world, truth, dt = ep.scenario, ep.route, ep.world, ep.truth, ep.dt
    driven = log[["x", "y"]].to_numpy()
    yaw = log["yaw"].to_numpy()
    if math.isfinite(truth.x) and math.isfinite(truth.y):
        driven = np.vstack([driven, [[truth.x, truth.y]]])
        yaw = np.append(yaw, truth.yaw)
    point = scenario.metrics.reference_point
    metrics = reference_point_metrics(
        route.xy, driven, yaw, reference_offset(point, scenario.vehicle), route.is_turn, route.path_index,
        crop_contacts=int(world.crop_contacts),
    )
    # completed: driven to the route's end however accurately (optnav.experiments.completion)
    metrics["route_completed"] = route_completed(ep.stop_reason, metrics["route_end_reached"], ep.gate.open)
    metrics.update(
        {
            "sim_time_s": float(ep.t_end),
            "ticks": int(len(log)),
            "stop_reason": ep.stop_reason,
            "controller": controller_name,
            "reference_point": point,
            "scenario": scenario.name,
            "seed": int(seed),
            "gps_fixes": int(len(ep.record.fixes)),
        }
    )
    metrics.update(crop_damage(world.plants_by_kind["wheel"], world.plants_by_kind["chassis"]))
    if "waiting" in log.columns:  # a controller that holds for a lost source (the GPS and hybrid navigators)
        metrics.update(wait_metrics(log["waiting"].to_numpy(), dt))
    metrics.update({f"sensors_{k}": int(v) for k, v in ep.sensors.counters().items()})
    return metrics
