"""``optnav import-recording``: a NavSatFix track from a ROS 1 bag, a ROS 2 bag (sqlite3 and MCAP)
and a plain MCAP file gives one waypoint file, which ``optnav run paper-gps --waypoints`` follows."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("rosbags", reason="the ros extra (make test installs it)")

from optnav.cli import main  # noqa: E402
from optnav.config import ConfigError  # noqa: E402
from optnav.io import read_waypoints_csv, write_waypoints_csv  # noqa: E402
from optnav.io.rosbag import fix_quality, read_navsatfix  # noqa: E402

from ros_bags import fix_fields, write_plain_mcap, write_ros1, write_ros2  # noqa: E402

from kind_hardware import KIND_HARDWARE

# the reduced paper-gps of these tests: one plot, one row and back (a recording of ~25 s)
SHORT = ["field.row_length=6", "route.n_paths=2", "experiment.trials=1", "experiment.plots=false", *KIND_HARDWARE]


@pytest.fixture(scope="module")
def recorded():
    """The recording run of the reduced paper-gps (its operator, RTK fixed): the fixes a rover logged."""
    from optnav.experiments.trials import record
    from optnav.scenario import load_scenario

    res = record(load_scenario("paper-gps", SHORT))
    return [fix_fields(f.t, f.lat, f.lon, f.quality) for f in res.waypoints], res.waypoints


@pytest.fixture(scope="module")
def bags(recorded, tmp_path_factory):
    fixes, _ = recorded
    d = tmp_path_factory.mktemp("bags")
    return {
        "ros1": write_ros1(d / "drive.bag", fixes),
        "ros2-sqlite3": write_ros2(d / "drive_sqlite", fixes, "sqlite3"),
        "ros2-mcap": write_ros2(d / "drive_mcap", fixes, "mcap"),
        "mcap": write_plain_mcap(d / "drive.mcap", fixes),
    }


def _import(capsys, *args):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["import-recording", *map(str, args)]))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def test_every_format_gives_the_same_waypoint_file(bags, recorded, tmp_path, capsys):
    _, gps = recorded
    files = {}
    for name, bag in bags.items():
        out = tmp_path / f"{name}.csv"
        code, stdout, err = _import(capsys, bag, "--topic", "/gps/fix", "--out", out)
        assert code == 0, err
        assert "recording check: clean" in stdout and f"{len(gps)} fixes" in stdout
        files[name] = out.read_bytes()
    assert len(set(files.values())) == 1, "the four recordings must give byte-identical waypoint files"
    # ... and the file is the recording as optnav writes it itself (times from the first fix)
    write_waypoints_csv(tmp_path / "direct.csv", gps)
    assert files["ros1"] == (tmp_path / "direct.csv").read_bytes()
    t = read_waypoints_csv(tmp_path / "ros1.csv")
    assert t["time"].iloc[0] == 0.0 and len(t) == len(gps) and set(t["fix_quality"]) == {4}


def test_the_imported_recording_drives_paper_gps(bags, tmp_path, capsys):
    wp = tmp_path / "wp.csv"
    assert _import(capsys, bags["ros2-mcap"], "--out", wp, "--scenario", "paper-gps", *sum((["--set", s] for s in SHORT), []))[0] == 0
    args = ["run", "paper-gps", "--out", str(tmp_path / "run"), "--waypoints", str(wp), "--no-progress"]
    for s in SHORT:
        args += ["--set", s]
    assert main(args) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    # the recorded path, to its end (the truth may reach the route's end before the late-fix estimate does)
    assert m["n_trials"] == 1 and m["trials"][0]["stop_reason"] in ("path end reached", "route end reached")
    assert not (tmp_path / "run" / "recording").exists()  # the given recording, not a new one
    assert (tmp_path / "run" / "waypoints.csv").read_bytes() == wp.read_bytes()
    assert m["paper_measure_mean_cm"] < 20.0


def test_status_and_covariance_give_the_nmea_quality(tmp_path):
    q_in = np.array([4, 4, 5, 1, 2, 0, 4])
    fixes = [fix_fields(0.1 * i, 31.4720 + 1e-6 * i, -83.5280, q) for i, q in enumerate(q_in)]
    rec = read_navsatfix(write_ros2(tmp_path / "q", fixes, "sqlite3"), "/gps/fix")
    np.testing.assert_array_equal(rec.table["fix_quality"], q_in)  # float told from fixed by its σ
    np.testing.assert_allclose(rec.table["sigma"].iloc[:3], [0.02, 0.02, 4.0])
    assert np.isnan(rec.table["sigma"].iloc[5])  # no fix: covariance unknown
    assert rec.kind == "ROS 2 bag (sqlite3)" and rec.start_stamp == pytest.approx(1.7e9)
    np.testing.assert_array_equal(fix_quality([2, 2], [0.05, 0.5], float_sigma=0.6), [4, 4])


def test_fixes_are_put_in_stamp_order_and_positionless_ones_dropped(tmp_path):
    fixes = [fix_fields(t, 31.472 + 1e-6 * t, -83.528, 4) for t in (0.0, 0.2, 0.1, 0.3)]
    fixes[3]["lat"] = float("nan")
    rec = read_navsatfix(write_ros1(tmp_path / "o.bag", fixes, extra_topic=None))
    assert list(rec.table["time"].round(3)) == [0.0, 0.1, 0.2] and rec.n_dropped == 1 and rec.n_messages == 4


@pytest.mark.parametrize("case, match", [
    ("missing-topic", "has no topic '/fix' \\(its sensor_msgs/msg/NavSatFix topics: /gps/fix\\)"),
    ("wrong-type", "topic '/imu/data' of recording .* carries sensor_msgs/msg/Imu, not sensor_msgs/msg/NavSatFix"),
    ("empty", "is empty: it holds no messages"),
    ("no-file", "does not exist"),
    ("not-a-bag", "expected a ROS 1 .bag"),
    ("garbage", "cannot be read as a ROS 1 bag"),
])
def test_bad_recordings_are_one_line_errors_and_nothing_is_written(case, match, tmp_path, capsys):
    fixes = [fix_fields(0.1 * i, 31.472, -83.528, 4) for i in range(3)]
    topic = "/gps/fix"
    if case == "missing-topic":
        bag, topic = write_ros1(tmp_path / "a.bag", fixes), "/fix"
    elif case == "wrong-type":
        bag, topic = write_ros2(tmp_path / "a", fixes, "mcap"), "/imu/data"
    elif case == "empty":
        from rosbags.rosbag2 import Writer

        bag = tmp_path / "empty"
        with Writer(bag, version=9):
            pass
    elif case == "no-file":
        bag = tmp_path / "none.bag"
    elif case == "not-a-bag":
        bag = tmp_path / "a.txt"
        bag.write_text("x")
    else:
        bag = tmp_path / "a.bag"
        bag.write_bytes(b"not a bag at all")
    out = tmp_path / "wp.csv"
    code, _, err = _import(capsys, bag, "--topic", topic, "--out", out)
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and err.startswith("optnav: error: ")
    import re

    assert re.search(match, err), err


def test_a_recording_that_cannot_be_trusted_is_refused(tmp_path, capsys):
    """The recording checks of every path: a 2 m hole through a turn cannot be bridged."""
    th = np.linspace(0, np.pi, 80)
    lat0, lon0, r = 31.472, -83.528, 1.0 / 111_000  # a 1 m-radius half circle
    ll = np.column_stack([lat0 + r * np.sin(th), lon0 + r * np.cos(th) / np.cos(np.radians(lat0))])
    keep = (th < 0.8) | (th > 2.4)
    fixes = [fix_fields(0.1 * i, la, lo, 4) for i, (la, lo) in enumerate(ll) if keep[i]]
    out = tmp_path / "wp.csv"
    code, _, err = _import(capsys, write_ros1(tmp_path / "turn.bag", fixes), "--out", out)
    assert code == 2 and "cannot be trusted: gap of" in err and not out.exists()


def test_an_existing_file_is_kept_without_force(bags, tmp_path, capsys):
    out = tmp_path / "wp.csv"
    out.write_text("keep me")
    code, _, err = _import(capsys, bags["mcap"], "--out", out)
    assert code == 2 and "exists; pass --force" in err and out.read_text() == "keep me"
    assert _import(capsys, bags["mcap"], "--out", out, "--force")[0] == 0
    assert isinstance(read_waypoints_csv(out), pd.DataFrame)


def test_a_missing_extra_is_named(monkeypatch, tmp_path):
    import sys

    bag = tmp_path / "x.bag"
    bag.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "rosbags", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"needs the Python package 'rosbags', which is not installed: pip install 'optnav\[ros\]'"):
        read_navsatfix(bag)
