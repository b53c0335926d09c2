"""A run folder as one MCAP file of ROS 2 messages that Foxglove (and every ROS 2 tool) opens:
``optnav export RUN --mcap``. Why ROS 2 messages: :mod:`optnav.io.mcap`.

The folder is one episode's (``log.parquet``, ``scenario.json``: a ``single`` run or a
``trial_<i>/`` of the trial experiments). Frames (REP 103/105): ``map`` is the world frame
(local ENU at the field origin, x east, y north) [m]; ``base_link`` the robot's rear-axle
midpoint (x forward, y left). Times are the run's simulated time from 0 s (log and header
stamps alike), so a message's time is the ``t`` of its ``log.parquet`` row.

=========================  ==============================  ===============================
topic                      type                            what, how many
=========================  ==============================  ===============================
``/ground_truth/odom``     ``nav_msgs/Odometry``           true pose and velocity, one a tick
``/tf``                    ``tf2_msgs/TFMessage``          ``map`` → ``base_link`` (true), one a tick
``/odometry/filtered``     ``nav_msgs/Odometry``           the EKF estimate (robot_localization's
                                                           topic), each tick it is ready
``/gps/fix``               ``sensor_msgs/NavSatFix``       every GPS fix the controller got
                                                           (``gps.parquet``; the status and
                                                           covariance of :mod:`optnav.io.rosbag`)
``/cmd_drive``             ``ackermann_msgs/AckermannDriveStamped``  the controller's target speed
                                                           and steering set-point, one a tick
``/cmd_motor``             ``std_msgs/Float64``            the motor command [-1, 1], one a tick
``/controller/mode``       ``std_msgs/String``             the navigator's mode, at each change
``/events``                ``std_msgs/String``             the run's events (mode switches, end)
``/route``                 ``nav_msgs/Path``               the coverage route, once at 0 s
``/recording/path``        ``nav_msgs/Path``               the recorded GPS path followed, once
``/field/rows``            ``visualization_msgs/MarkerArray``  crop-row centrelines, once
``/field/plants_touched``  ``visualization_msgs/MarkerArray``  the plants the robot touched, once
``/camera/image/compressed``  ``sensor_msgs/CompressedImage``  (``camera=True``) the synthetic camera
                                                           re-rendered from the logged pose at
                                                           ``camera.rate_hz`` (roll and pitch are
                                                           not logged: level), JPEG
=========================  ==============================  ===============================

The run's ``scenario.json`` and ``metrics.json`` travel as attachments.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from optnav.config import ConfigError
from optnav.files import atomic_path, read_log_metadata

if TYPE_CHECKING:  # for the annotations only
    from optnav.scenario import Scenario

MAP, BASE = "map", "base_link"
ROW_RGBA = (0.18, 0.55, 0.24, 1.0)
TOUCHED_RGBA = (0.84, 0.2, 0.16, 1.0)
ROUTE_RGBA = (0.0, 0.45, 0.7, 1.0)


def episode_folders(run: Path) -> list[Path]:
    """The one-episode folders in or under ``run`` (``recording``, ``trial_<i>``, …)."""
    return sorted(p.parent for p in run.glob("**/log.parquet"))


def _recorded_path(run: Path) -> Path | None:
    """The recording the run followed: its own ``waypoints.csv`` (a recording run's) or its
    experiment's (one folder up, beside the ``trial_<i>`` folders)."""
    for p in (run / "waypoints.csv", run.parent / "waypoints.csv"):
        if p.is_file():
            return p
    return None


def mode_names(scenario: Scenario) -> dict[float, str]:
    """Mode code → name for the scenario's navigator (the hybrid's :data:`MODES`), else empty."""
    if scenario.controller.kind == "hybrid":
        from optnav.navigators.hybrid import MODES

        return {v: k for k, v in MODES.items()}
    return {}


def export_mcap(run: str | Path, out: str | Path, camera: bool = False) -> dict[str, int]:
    """Write the episode folder ``run`` as MCAP at ``out`` (atomically); returns the message
    count per topic. A folder that is not one episode's is refused naming the ones inside it."""
    from optnav.experiments.episode import field_seed
    from optnav.io.mcap import Ros2McapWriter
    from optnav.io.waypoints import read_waypoints_csv
    from optnav.provenance import code_version
    from optnav.scenario import scenario_from_dict
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.route import coverage_route

    run = Path(run)
    if not run.is_dir():
        raise ConfigError(f"run folder '{run}' does not exist")
    if not (run / "log.parquet").is_file():
        inside = [str(p.relative_to(run)) for p in episode_folders(run)]
        hint = f"; export one of its episodes: {', '.join(inside)}" if inside else " (no log.parquet in it or below)"
        raise ConfigError(f"'{run}' is not an episode folder{hint}")
    if not (run / "scenario.json").is_file():
        raise ConfigError(f"episode folder '{run}' has no scenario.json")
    log = pd.read_parquet(run / "log.parquet")
    meta = read_log_metadata(run / "log.parquet")
    scenario = scenario_from_dict(json.loads((run / "scenario.json").read_text()))
    fld = generate_field(scenario.field, field_seed(scenario))
    route = coverage_route(fld, scenario.route, scenario.vehicle)
    t = log["t"].to_numpy(float)
    t0 = float(t[0]) if len(t) else 0.0

    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        w = Ros2McapWriter(fh, {"scenario": scenario.name, "seed": meta.get("seed", scenario.seed),
                                "code_version": code_version(), "run": str(run)})
        m = w.msgs
        for name in ("scenario.json", "metrics.json"):
            if (run / name).is_file():
                w.attach(name, (run / name).read_bytes(), "application/json")

        # the scene, once at the start: route, recorded path, rows, plants touched
        w.channel("/route", "nav_msgs/msg/Path")
        w.write("/route", t0, m.path(t0, route.xy, route.yaw, MAP))
        rec = _recorded_path(run)
        if rec is not None:
            wp = read_waypoints_csv(rec)
            x, y = fld.geo.to_local(wp["lat"].to_numpy(), wp["lon"].to_numpy())
            xy = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
            yaw = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])) if len(xy) > 1 else np.zeros(len(xy))
            w.channel("/recording/path", "nav_msgs/msg/Path")
            w.write("/recording/path", t0, m.path(t0, xy, yaw, MAP))
        w.channel("/field/rows", "visualization_msgs/msg/MarkerArray")
        rows = [m.marker(t0, MAP, "rows", i, "line_strip", line, ROW_RGBA, 0.05) for i, line in enumerate(fld.row_lines)]
        w.write("/field/rows", t0, m.marker_array(rows))
        touched = _plants_touched(run)
        if touched is not None:
            pts = fld.plants[touched] if len(touched) else np.zeros((0, 2))
            w.channel("/field/plants_touched", "visualization_msgs/msg/MarkerArray")
            w.write("/field/plants_touched", t0, m.marker_array([m.marker(t0, MAP, "plants_touched", 0, "sphere_list",
                                                                         pts, TOUCHED_RGBA, 2.0 * fld.plant_radius)]))

        # per tick: truth, its transform, the estimate, the commands, the mode
        _ticks(w, log, scenario)
        gps = run / "gps.parquet"
        if gps.is_file():
            fixes = pd.read_parquet(gps)
            w.channel("/gps/fix", "sensor_msgs/msg/NavSatFix")
            for tf, lat, lon, q, s in zip(fixes["time"], fixes["lat"], fixes["lon"], fixes["fix_quality"], fixes["sigma"]):
                w.write("/gps/fix", float(tf), m.navsatfix(float(tf), lat, lon, int(q), float(s)))
        w.channel("/events", "std_msgs/msg/String")
        for te, text in meta.get("events", []):
            w.write("/events", float(te), m.string(text))
        if camera:
            _camera(w, log, scenario, fld, int(meta.get("seed", scenario.seed)))
        w.close()
    return dict(w.counts)


def _plants_touched(run: Path) -> np.ndarray | None:
    p = run / "plants_touched.json"
    if not p.is_file():
        return None
    return np.asarray(json.loads(p.read_text()).get("plants_touched", []), dtype=int)


def _col(log: pd.DataFrame, name: str) -> np.ndarray:
    return log[name].to_numpy(float) if name in log.columns else np.full(len(log), math.nan)


def _ticks(w, log: pd.DataFrame, scenario: Scenario) -> None:
    m = w.msgs
    t, x, y, yaw = (_col(log, c) for c in ("t", "x", "y", "yaw"))
    v, vy, r = _col(log, "v"), _col(log, "vy"), _col(log, "yaw_rate")
    for topic, kind in (("/ground_truth/odom", "nav_msgs/msg/Odometry"), ("/tf", "tf2_msgs/msg/TFMessage"),
                        ("/cmd_drive", "ackermann_msgs/msg/AckermannDriveStamped"), ("/cmd_motor", "std_msgs/msg/Float64")):
        w.channel(topic, kind)
    speed_cmd, steer_cmd, motor = _col(log, "v_target"), _col(log, "steer_cmd"), _col(log, "motor")
    for i in range(len(log)):
        ti = float(t[i])
        w.write("/ground_truth/odom", ti, m.odometry(ti, x[i], y[i], yaw[i], v[i], vy[i], r[i], MAP, BASE + "_truth"))
        w.write("/tf", ti, m.transform(ti, x[i], y[i], yaw[i], MAP, BASE))
        w.write("/cmd_drive", ti, m.ackermann(ti, speed_cmd[i], steer_cmd[i]))
        w.write("/cmd_motor", ti, m.float64(motor[i]))
    ex, ey, eyaw, ev, es = (_col(log, c) for c in ("est_x", "est_y", "est_yaw", "v_est", "est_sigma_m"))
    ready = np.isfinite(ex) & np.isfinite(ey) & np.isfinite(eyaw)
    if ready.any():
        w.channel("/odometry/filtered", "nav_msgs/msg/Odometry")
        for i in np.flatnonzero(ready):
            ti = float(t[i])
            w.write("/odometry/filtered", ti, m.odometry(ti, ex[i], ey[i], eyaw[i], ev[i], math.nan, math.nan, MAP, BASE, es[i]))
    if "mode" in log.columns:
        labels = mode_labels(log["mode"], mode_names(scenario))
        w.channel("/controller/mode", "std_msgs/msg/String")
        for i in mode_changes(labels):
            w.write("/controller/mode", float(t[i]), m.string(labels[i]))


def mode_labels(col: pd.Series, names: dict[float, str]) -> np.ndarray:
    """The mode column as names (object array, None where the tick has no mode): a categorical /
    text column as it is, a numeric one (logs of older versions) through ``names``."""
    if pd.api.types.is_numeric_dtype(col.dtype):
        v = col.to_numpy(float)
        return np.array([names.get(float(x), f"{x:g}") if np.isfinite(x) else None for x in v], dtype=object)
    return np.array([None if pd.isna(x) else str(x) for x in col.astype(object)], dtype=object)


def mode_changes(mode: np.ndarray) -> np.ndarray:
    """Ticks where the mode labels take a new value (the first tick included; None = no mode)."""
    mode = np.asarray(mode, dtype=object)
    idx = np.flatnonzero(np.array([x is not None for x in mode], dtype=bool))
    if not len(idx):
        return idx
    vals = mode[idx]
    return idx[np.concatenate([[True], vals[1:] != vals[:-1]])]


def _camera(w, log: pd.DataFrame, scenario: Scenario, fld, seed: int) -> None:
    import cv2

    from optnav.experiments.episode import derive_seed, episode_camera

    cam = episode_camera(scenario, fld, derive_seed(seed, "camera"))
    period = 1.0 / scenario.camera.rate_hz
    t = log["t"].to_numpy(float)
    w.channel("/camera/image/compressed", "sensor_msgs/msg/CompressedImage")
    next_t = float(t[0]) if len(t) else 0.0
    for i, ti in enumerate(t):
        if ti + 1e-9 < next_t:
            continue
        next_t += period
        x, y, yaw = (float(log[c].iloc[i]) for c in ("x", "y", "yaw"))
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            continue
        img, _ = cam.render(x, y, yaw, 0.0, 0.0)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
        if ok:
            w.write("/camera/image/compressed", float(ti), w.msgs.compressed_image(float(ti), jpeg.tobytes()))
