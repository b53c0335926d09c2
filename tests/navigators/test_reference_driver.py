"""The reference driver (ground-truth follower) and its waypoint files."""

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.episode import run_episode
from optnav.messages import GPSFix
from optnav.io import read_waypoints_csv, write_waypoints_csv
from optnav.scenario import load_scenario

ONE_ROW = ["field.n_plots=1", "field.rows_per_plot=2", "field.row_length=12", "route.n_paths=1"]


@pytest.fixture(scope="module")
def flat_run():
    sc = load_scenario("default", ONE_ROW + ["terrain.roughness=0", "terrain.gullies_per_100m=0", "field.curvature_amplitude=0"])
    return run_episode(sc)


def test_straight_flat_row_has_no_lateral_error_and_no_contacts(flat_run):
    m = flat_run.metrics
    assert m["lateral_error_mean_cm"] < 1.0
    assert m["lateral_error_max_cm"] < 1.0
    assert m["crop_contacts"] == 0
    assert m["route_completed"] is True


def test_speed_held_at_route_speed(flat_run):
    log = flat_run.log
    cruise = log[(log["t"] > 5.0) & (log["t"] < log["t"].max() - 1.0)]
    assert cruise["v"].mean() == pytest.approx(flat_run.scenario.route.speed, abs=0.03)


def test_rough_default_stays_near_centreline_without_contacts():
    sc = load_scenario("default", ["field.row_length=10", "route.n_paths=3"])
    m = run_episode(sc).metrics
    assert m["lateral_error_rows_mean_cm"] < 3.0
    assert m["lateral_error_turns_mean_cm"] < 5.0
    assert m["crop_contacts"] == 0
    assert m["route_completed"] is True


def test_recorded_waypoints_trace_the_route(flat_run, tmp_path):
    wp = flat_run.waypoints
    assert len(wp) > 100
    path = write_waypoints_csv(tmp_path / "wp.csv", wp)
    df = read_waypoints_csv(path)
    assert list(df.columns) == ["time", "lat", "lon", "fix_quality"]
    np.testing.assert_allclose(df["lat"], [f.lat for f in wp], atol=1e-9)
    np.testing.assert_array_equal(df["fix_quality"], [f.quality for f in wp])
    xy = flat_run.field.geo.to_local_array(df[["lat", "lon"]].to_numpy())
    lateral = flat_run.route.project(xy).lateral
    rtk = df["fix_quality"].to_numpy() == 4
    # RTK fixes: the configured sigma per axis around the driven (≈ desired) line
    sigma = flat_run.scenario.sensors.gps.sigma_fix
    assert np.std(lateral[rtk]) == pytest.approx(sigma, rel=0.3)


def _write(tmp_path, text, name="wp.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, needle",
    [
        ("", "empty"),
        ("time,lat,lon\n0,31.4,-83.5\n", "lacks column(s) fix_quality"),
        ("time,lat,lon,fix_quality\n", "no waypoints"),
        ("time,lat,lon,fix_quality\n0,31.4,abc,4\n", "line 2: column 'lon'"),
        ("time,lat,lon,fix_quality\n0,31.4,-83.5,4\n0.1,nan,-83.5,4\n", "line 3: column 'lat'"),
        ("time,lat,lon,fix_quality\n0,95.0,-83.5,4\n", "outside ±90"),
        ("time,lat,lon,fix_quality\n0,31.4,-83.5,4.5\n", "fix_quality"),
    ],
)
def test_malformed_waypoint_files_are_refused_in_one_line(tmp_path, text, needle):
    with pytest.raises(ConfigError) as exc:
        read_waypoints_csv(_write(tmp_path, text))
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


def test_missing_waypoint_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        read_waypoints_csv(tmp_path / "nope.csv")


def test_waypoint_write_is_atomic_and_replaces(tmp_path):
    p = tmp_path / "wp.csv"
    write_waypoints_csv(p, [GPSFix(0.0, 31.47, -83.52, 4, 0.015)])
    write_waypoints_csv(p, [GPSFix(0.0, 31.47, -83.52, 4, 0.015), GPSFix(0.1, 31.471, -83.521, 5, 0.25)])
    assert len(read_waypoints_csv(p)) == 2
    assert [q.name for q in tmp_path.iterdir()] == ["wp.csv"]  # no temp files left
