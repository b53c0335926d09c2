"""``optnav export RUN --mcap`` on a paper-hybrid run: the MCAP's topics, counts, times and values
read back (by the MCAP project's ROS 2 decoder and by rosbags) against the run's own files."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("mcap_ros2", reason="the ros extra (make test installs it)")

from mcap_ros2.reader import read_ros2_messages  # noqa: E402

from optnav.cli import main  # noqa: E402
from optnav.files import read_log_metadata  # noqa: E402

SHORT = ["field.row_length=6", "route.n_paths=2", "experiment.trials=1", "experiment.plots=false"]
PER_TICK = ("/ground_truth/odom", "/tf", "/cmd_drive", "/cmd_motor")
ONCE = ("/route", "/recording/path", "/field/rows", "/field/plants_touched")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("hybrid")
    args = ["run", "paper-hybrid", "--out", str(d / "run"), "--no-progress"]
    for s in SHORT:
        args += ["--set", s]
    assert main(args) == 0
    trial = d / "run" / "trial_1"
    assert main(["export", str(trial), "--mcap", "--out", str(d / "run.mcap")]) == 0
    return trial, d / "run.mcap"


def _messages(path, topic):
    return list(read_ros2_messages(str(path), topics=[topic]))


def _yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y**2 + q.z**2))


def test_topics_and_counts_match_the_log(exported):
    from optnav.io.mcap import read_topics

    trial, mcap = exported
    log = pd.read_parquet(trial / "log.parquet")
    gps = pd.read_parquet(trial / "gps.parquet")
    metrics = json.loads((trial / "metrics.json").read_text())
    events = json.loads((trial / "events.json").read_text())["events"]
    topics = read_topics(mcap)
    assert set(topics) == {*PER_TICK, *ONCE, "/odometry/filtered", "/gps/fix", "/controller/mode", "/events"}
    for t in PER_TICK:
        assert topics[t]["count"] == len(log) == metrics["ticks"], t
    ready = log[["est_x", "est_y", "est_yaw"]].notna().all(axis=1)
    assert 0 < topics["/odometry/filtered"]["count"] == int(ready.sum()) < len(log)  # the EKF waits for its datum
    assert topics["/gps/fix"]["count"] == len(gps) == metrics["gps_fixes"]
    mode = log["mode"].dropna()  # the last tick (the stop) names no mode
    assert topics["/controller/mode"]["count"] == int((mode != mode.shift()).sum()) >= 3
    assert topics["/events"]["count"] == len(events) == len(read_log_metadata(trial / "log.parquet")["events"])
    assert all(topics[t]["count"] == 1 for t in ONCE)
    assert topics["/ground_truth/odom"]["schema"] == "nav_msgs/msg/Odometry"
    assert topics["/gps/fix"]["schema"] == "sensor_msgs/msg/NavSatFix"


def test_times_and_values_are_the_logs(exported):
    trial, mcap = exported
    log = pd.read_parquet(trial / "log.parquet")
    truth = _messages(mcap, "/ground_truth/odom")
    ns = np.array([m.log_time_ns for m in truth])
    np.testing.assert_array_equal(ns, np.round(log["t"].to_numpy() * 1e9).astype(np.int64))
    stamps = np.array([m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec for m in truth])
    np.testing.assert_array_equal(stamps, ns)
    pose = np.array([[m.ros_msg.pose.pose.position.x, m.ros_msg.pose.pose.position.y, _yaw(m.ros_msg.pose.pose.orientation)]
                     for m in truth])
    np.testing.assert_allclose(pose[:, :2], log[["x", "y"]].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (pose[:, 2] - log["yaw"].to_numpy()))), 0.0, atol=1e-9)
    est = _messages(mcap, "/odometry/filtered")
    rows = log[log[["est_x", "est_y", "est_yaw"]].notna().all(axis=1)]
    np.testing.assert_allclose([m.ros_msg.pose.pose.position.x for m in est], rows["est_x"], atol=1e-9)
    np.testing.assert_array_equal([m.log_time_ns for m in est], np.round(rows["t"].to_numpy() * 1e9).astype(np.int64))
    cmd = _messages(mcap, "/cmd_drive")
    np.testing.assert_allclose([m.ros_msg.drive.steering_angle for m in cmd], log["steer_cmd"], atol=1e-6)  # float32
    gps = pd.read_parquet(trial / "gps.parquet")
    fixes = _messages(mcap, "/gps/fix")
    np.testing.assert_array_equal([m.ros_msg.latitude for m in fixes], gps["lat"])
    np.testing.assert_array_equal([m.log_time_ns for m in fixes], np.round(gps["time"].to_numpy() * 1e9).astype(np.int64))


def test_the_scene_and_the_mode(exported):
    trial, mcap = exported
    metrics = json.loads((trial / "metrics.json").read_text())
    touched = _messages(mcap, "/field/plants_touched")[0].ros_msg.markers[0]
    assert len(touched.points) == metrics["plants_touched"] == len(json.loads((trial / "plants_touched.json").read_text())["plants_touched"])
    rows = _messages(mcap, "/field/rows")[0].ros_msg.markers
    scenario = json.loads((trial / "scenario.json").read_text())
    assert len(rows) == scenario["field"]["n_plots"] * scenario["field"]["rows_per_plot"]
    route = _messages(mcap, "/route")[0].ros_msg.poses
    assert len(route) > 100 and route[0].header.frame_id == "map"
    modes = [m.ros_msg.data for m in _messages(mcap, "/controller/mode")]
    assert modes[0] == "wait" and {"gps", "dwa"} <= set(modes)


def test_ros_tools_read_it_and_its_fixes_import_back(exported, tmp_path):
    """rosbags (what ROS 2 tooling sees) reads every message; the GPS topic is a recording again."""
    from rosbags.highlevel import AnyReader

    trial, mcap = exported
    n = 0
    with AnyReader([mcap]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    log = pd.read_parquet(trial / "log.parquet")
    assert n > 4 * len(log)
    out = tmp_path / "again.csv"
    assert main(["import-recording", str(mcap), "--topic", "/gps/fix", "--out", str(out)]) == 0
    again = pd.read_csv(out)
    gps = pd.read_parquet(trial / "gps.parquet").dropna(subset=["lat", "lon"])
    np.testing.assert_allclose(again["lat"], gps["lat"], atol=1e-10)
    np.testing.assert_allclose(again["time"], gps["time"] - gps["time"].iloc[0], atol=1e-3)


def test_a_folder_of_trials_names_its_episodes(exported, capsys):
    trial, _ = exported
    with pytest.raises(SystemExit) as exc:
        main(["export", str(trial.parent), "--mcap"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "is not an episode folder; export one of its episodes: recording, trial_1" in err
    with pytest.raises(SystemExit):
        main(["export", str(trial), "--mcap", "--out", str(trial / "metrics.json")])
    assert "exists; pass --force" in capsys.readouterr().err
