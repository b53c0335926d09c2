"""The episode runner: world, sensors, a controller and the log, stepped at the control rate.

One control tick (period dt = 1 / ``sim.control_hz``, 50 ms in the paper):

1. the sensors read the true state (each sensor only when due: ``None`` otherwise);
2. if the controller has ``needs_camera``, a camera frame is rendered when due;
3. ``controller.step(Observation) -> Action`` (motor command in [-1, 1], steering set-point [rad]);
4. the tick is logged; the controller may ask to stop (``Action.done``);
5. ``World.step(motor, steer, dt)`` advances the physics (substeps inside the world).

The run stops when the controller says done, when the robot crosses the end of the route,
when the state stops being finite, or at ``max_time`` (default: route length over its
slowest reference speed × 3 + 20 s).

Controller protocol (duck-typed): ``reset(ctx: EpisodeContext) -> None``,
``step(obs: Observation) -> Action``, optional ``needs_camera: bool``, optional
``waypoints`` (a list of :class:`GPSFix` the controller recorded, e.g. the reference driver).

Camera hook: an object with ``rate_hz: float`` and ``frame(truth: TrueState) -> CameraFrame``
(or ``render(truth)``). When a controller needs a camera and none is given, the runner builds
``optnav.sim2d.camera.SyntheticCamera`` from ``scenario.camera`` (rate ``camera.rate_hz``), or
calls ``optnav.sim2d.camera.make_camera(scenario, field, seed)`` where that exists.

Seeds: the field is generated with the episode seed itself (so ``generate_field(cfg, seed)``
reproduces an episode's field); world, sensors, camera and controller get independent
streams derived from it with :func:`derive_seed`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field as dc_field
from typing import Any

import numpy as np
import pandas as pd

from optnav.config import ConfigError
from optnav.geometry import Polyline
from optnav.messages import Action, EpisodeContext, GPSFix, Observation, TrueState
from optnav.metrics import trajectory_metrics

SEED_TAGS = {"world": 1, "sensors": 2, "camera": 3, "controller": 4}
MAX_TIME_FACTOR = 3.0  # default max_time = factor × route length / slowest reference speed + slack
MAX_TIME_SLACK = 20.0  # [s]
END_LATERAL = 1.0  # [m] the end-of-route gate is this wide either side of the route's end
END_WINDOW = 3.0  # [m] the gate only opens within this arc length of the end

LOG_COLUMNS = ("t", "x", "y", "yaw", "v", "vy", "yaw_rate", "steer", "steer_cmd", "motor", "crop_contacts")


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
    extras: dict[str, Any] = dc_field(default_factory=dict)

    @property
    def driven_xy(self) -> np.ndarray:
        """(N, 2) driven path of the rear-axle midpoint [m], including the final state."""
        xy = self.log[["x", "y"]].to_numpy()
        if self.final_state is not None:
            xy = np.vstack([xy, [[self.final_state.x, self.final_state.y]]])
        return xy


def default_max_time(route) -> float:
    """Route length / slowest positive reference speed × MAX_TIME_FACTOR + MAX_TIME_SLACK [s]."""
    speeds = np.asarray(route.speed, dtype=float)
    positive = speeds[speeds > 0]
    v_min = float(positive.min()) if len(positive) else 0.3
    length = float(route.s[-1] - route.s[0])
    return MAX_TIME_FACTOR * length / v_min + MAX_TIME_SLACK


def _default_camera(scenario, fld, seed: int):
    """The synthetic camera for ``scenario`` (``optnav.sim2d.camera``), at ``scenario.camera.rate_hz``."""
    try:
        from optnav.sim2d import camera as camera_mod
    except ImportError as exc:
        raise ConfigError(f"controller '{scenario.controller.kind}' needs a camera, but optnav.sim2d.camera is unavailable ({exc})") from None
    if hasattr(camera_mod, "make_camera"):
        return camera_mod.make_camera(scenario, fld, seed)
    cfg = getattr(scenario, "camera", None)
    veh = scenario.vehicle
    cam = camera_mod.SyntheticCamera(
        fld, cfg, seed, robot_length=veh.length, robot_width=veh.width, robot_rear=veh.rear_overhang
    )
    if not hasattr(cam, "rate_hz"):
        cam.rate_hz = float(cfg.rate_hz) if cfg is not None else 10.0
    return cam


def _frame_fn(camera):
    """``camera.frame(truth)`` (SyntheticCamera) or ``camera.render(truth)`` → CameraFrame."""
    fn = getattr(camera, "frame", None)
    return fn if callable(fn) else camera.render


class _EndGate:
    """Detects the robot crossing the end of the route, cheaply (a few float ops per tick).

    Progress along the route is its nearest sample within ``window`` metres ahead of the last
    one (never backwards), refreshed every ``stride`` ticks, so a route that passes near its
    own end earlier (coverage routes come back past the start) cannot trigger the gate early.
    """

    def __init__(self, route, stride: int = 5, window: float = 2.5) -> None:
        xy = np.asarray(route.xy, dtype=float)
        self.line = Polyline(xy, route.s)
        self.s = self.line.s
        self.window = (0.0, window)
        self.idx = 0
        self.stride = stride
        self.count = 0
        self.ex, self.ey = float(xy[-1, 0]), float(xy[-1, 1])
        yaw_end = float(route.yaw[-1])
        self.tx, self.ty = math.cos(yaw_end), math.sin(yaw_end)
        self.open = self.s[-1] - self.s[0] <= END_WINDOW

    def _advance(self, x: float, y: float) -> None:
        i = self.line.project((x, y), hint=self.idx, window=self.window).index
        self.idx = i
        self.open = self.s[-1] - self.s[i] <= END_WINDOW

    def reached(self, x: float, y: float) -> bool:
        self.count += 1
        if self.count >= self.stride:
            self.count = 0
            self._advance(x, y)
        if not self.open:
            return False
        dx, dy = x - self.ex, y - self.ey
        along = dx * self.tx + dy * self.ty
        lateral = -dx * self.ty + dy * self.tx
        return along >= 0.0 and abs(lateral) <= END_LATERAL


def run_episode(
    scenario,
    controller=None,
    seed: int | None = None,
    progress: bool = False,
    camera=None,
    waypoints=None,
    max_time: float | None = None,
) -> EpisodeResult:
    """Run one episode of ``scenario`` and return its log, events and metrics.

    ``controller``: None (use ``scenario.controller.kind``), a name from
    :data:`optnav.navigators.CONTROLLERS`, or an object following the controller protocol.
    ``seed``: defaults to ``scenario.seed``. ``waypoints``: handed to the controller in the
    :class:`EpisodeContext` (a recorded table for GPS navigators). ``max_time`` [s] overrides
    ``scenario.sim.max_time`` and the route-based default.
    """
    from optnav.navigators import make_controller
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.route import coverage_route
    from optnav.sim2d.sensors import SensorSuite
    from optnav.sim2d.world import World

    wall0 = time.perf_counter()
    seed = scenario.seed if seed is None else int(seed)
    if controller is None or isinstance(controller, str):
        controller_name = controller or scenario.controller.kind
        controller = make_controller(controller_name, scenario)
    else:
        controller_name = str(getattr(controller, "name", type(controller).__name__))

    fld = generate_field(scenario.field, seed)
    route = coverage_route(fld, scenario.route, scenario.vehicle)
    world = World(scenario, fld, derive_seed(seed, "world"))
    sensors = SensorSuite(scenario.sensors, scenario.vehicle, fld.geo, derive_seed(seed, "sensors"))

    dt = 1.0 / scenario.sim.control_hz
    if max_time is None:
        max_time = scenario.sim.max_time if scenario.sim.max_time is not None else default_max_time(route)
    max_ticks = int(math.ceil(max_time / dt))

    needs_camera = bool(getattr(controller, "needs_camera", False))
    if needs_camera and camera is None:
        camera = _default_camera(scenario, fld, derive_seed(seed, "camera"))
    cam_period = 1.0 / float(camera.rate_hz) if needs_camera else math.inf
    render = _frame_fn(camera) if needs_camera else None
    next_cam_t = 0.0

    ctx = EpisodeContext(
        scenario=scenario, field=fld, route=route, geo=fld.geo, dt=dt,
        seed=derive_seed(seed, "controller"), waypoints=waypoints,
    )
    controller.reset(ctx)
    x0, y0 = float(route.xy[0, 0]), float(route.xy[0, 1])
    truth = world.reset(pose=(x0, y0, float(route.yaw[0])), speed=0.0)
    gate = _EndGate(route)

    cols: dict[str, list] = {c: [] for c in LOG_COLUMNS}
    c_t, c_x, c_y, c_yaw, c_v, c_vy, c_r, c_st, c_sc, c_m, c_cc = (cols[c] for c in LOG_COLUMNS)
    infos: list[dict] = []
    events: list[tuple[float, str]] = []
    fixes: list[GPSFix] = []

    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=int(math.ceil(route.s[-1])), unit="m", desc=f"{scenario.name} (route)", leave=False, dynamic_ncols=True)
    bar_every = max(1, int(round(1.0 / dt)))  # refresh once per simulated second
    bar_done = 0

    stop_reason = "max_time"
    t = 0.0
    k = 0
    loop0 = time.perf_counter()
    cpu0 = time.process_time()
    try:
        for k in range(max_ticks):
            t = k * dt
            r = sensors.read(truth)
            gps = r.get("gps")
            if gps is not None:
                fixes.append(gps)
            frame = None
            if needs_camera and t + 1e-9 >= next_cam_t:
                frame = render(truth)
                next_cam_t += cam_period
            obs = Observation(t, truth, gps, r.get("imu1"), r.get("imu2"), r.get("encoders"), frame)
            action: Action = controller.step(obs)

            c_t.append(t)
            c_x.append(truth.x)
            c_y.append(truth.y)
            c_yaw.append(truth.yaw)
            c_v.append(truth.vx)
            c_vy.append(truth.vy)
            c_r.append(truth.yaw_rate)
            c_st.append(truth.steer)
            c_sc.append(action.steer)
            c_m.append(action.motor)
            c_cc.append(world.crop_contacts)
            infos.append(action.info)
            if action.events:
                events.extend((t, e) for e in action.events)
            if action.done:
                stop_reason = action.stop_reason or "controller done"
                break

            truth = world.step(action.motor, action.steer, dt)
            if truth.x != truth.x or truth.y != truth.y:  # NaN: physics blew up
                stop_reason = "state not finite"
                break
            if gate.reached(truth.x, truth.y):
                stop_reason = "route end reached"
                t = (k + 1) * dt
                break
            if bar is not None and k % bar_every == 0:
                done_m = int(gate.s[gate.idx] - gate.s[0])
                bar.update(done_m - bar_done)
                bar_done = done_m
        else:
            t = max_ticks * dt
    finally:
        if bar is not None:
            bar.close()
    loop_wall = time.perf_counter() - loop0
    loop_cpu = time.process_time() - cpu0
    events.append((t, f"stop: {stop_reason}"))

    log = pd.DataFrame({c: np.asarray(v, dtype=float) for c, v in cols.items()})
    if infos and any(infos):
        info_df = pd.DataFrame.from_records(infos)
        info_df.columns = [c if c not in log.columns else f"info_{c}" for c in info_df.columns]
        log = pd.concat([log, info_df], axis=1)
    gps_df = pd.DataFrame(
        {
            "time": [f.t for f in fixes],
            "lat": [f.lat for f in fixes],
            "lon": [f.lon for f in fixes],
            "fix_quality": np.asarray([f.quality for f in fixes], dtype=int),
            "sigma": [f.sigma for f in fixes],
        }
    )

    driven = log[["x", "y"]].to_numpy()
    if math.isfinite(truth.x) and math.isfinite(truth.y):
        driven = np.vstack([driven, [[truth.x, truth.y]]])
    metrics = trajectory_metrics(
        route.xy, driven, route.is_turn, route.path_index, crop_contacts=int(world.crop_contacts)
    )
    metrics.update(
        {
            "sim_time_s": float(t),
            "ticks": int(len(log)),
            "stop_reason": stop_reason,
            "controller": controller_name,
            "scenario": scenario.name,
            "seed": int(seed),
            "gps_fixes": int(len(fixes)),
        }
    )
    counters = sensors.counters() if hasattr(sensors, "counters") else {}
    metrics.update({f"sensors_{k}": int(v) for k, v in counters.items()})
    metrics["wall_time_s"] = float(time.perf_counter() - wall0)
    return EpisodeResult(
        scenario=scenario,
        field=fld,
        route=route,
        log=log,
        events=events,
        metrics=metrics,
        gps_fixes=gps_df,
        waypoints=getattr(controller, "waypoints", None),
        final_state=truth,
        stop_reason=stop_reason,
        extras={
            "loop_wall_s": loop_wall,
            "loop_cpu_s": loop_cpu,
            "setup_wall_s": loop0 - wall0,
            "contacted_plants": np.asarray(sorted(getattr(world, "contacted_plants", ()) or ()), dtype=int),
        },
    )
