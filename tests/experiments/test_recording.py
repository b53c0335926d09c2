"""Recordings are checked before anyone drives them (issue 15): jumps rejected, gaps judged,
float stretches and stops reported, untrustworthy and incomplete recordings refused."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.geo import GeoReference
from optnav.messages import FIX_FLOAT, FIX_RTK, GPSFix
from optnav.planners import GlobalPath, GlobalPathConfig

from kind_hardware import KIND_HARDWARE
from cli_runs import optnav_subprocess
from field_geo import GEO, latlon_of

DT = 0.1  # 10 Hz receiver


def u_track(v_row=0.8, v_turn=0.5, row=12.0, radius=1.0, noise=0.015, seed=0):
    """A recorded run: east along y = 0, a U-turn of radius 1 m, west along y = 2 m; 10 Hz fixes."""
    pts = [np.column_stack([np.arange(0.0, row, v_row * DT), np.zeros(int(math.ceil(row / (v_row * DT))))])]
    a = np.arange(-math.pi / 2, math.pi / 2, v_turn * DT / radius)
    pts.append(np.column_stack([row + radius * np.cos(a), radius + radius * np.sin(a)]))
    back = np.arange(row, 0.0, -v_row * DT)
    pts.append(np.column_stack([back, np.full(len(back), 2.0 * radius)]))
    xy = np.vstack(pts)
    xy = xy + np.random.default_rng(seed).normal(0.0, noise, xy.shape)
    return xy, np.arange(len(xy)) * DT


def build(xy, t, q=None, cfg=None):
    return GlobalPath.from_latlon(latlon_of(xy), GEO, cfg, quality=np.full(len(xy), FIX_RTK) if q is None else q, time=t)


def test_a_clean_recording_is_unchanged_by_the_checks():
    xy, t = u_track()
    timed = build(xy, t)
    untimed = GlobalPath.from_latlon(latlon_of(xy), GEO, quality=np.full(len(xy), FIX_RTK))
    np.testing.assert_array_equal(timed.xy, untimed.xy)  # nothing rejected, nothing added
    assert timed.report.stretches == () and timed.report.timed and not untimed.report.timed
    assert timed.report.summary().startswith("clean;")
    assert timed.report.n_fixes == len(xy)


def test_a_multipath_jump_is_rejected_and_the_path_stays_clean():
    xy, t = u_track()
    clean = build(xy, t)
    hit = xy.copy()
    hit[60:70] += [0.0, 2.0]  # 2 m north for 1 s, in the first row, not flagged by the receiver
    p = build(hit, t)
    (jump,) = p.report.of_kind("jump")
    assert (jump.first, jump.last, jump.action) == (60, 69, "rejected")
    assert jump.size == pytest.approx(2.0, abs=0.1) and jump.t0 == pytest.approx(6.0) and jump.t1 == pytest.approx(6.9)
    assert jump.s == pytest.approx(60 * 0.08, abs=0.3)  # arc length along the recording, not counting the jump
    row = p.xy[:, 0] < 11.0
    assert np.abs(p.xy[row & (p.xy[:, 1] < 1.0), 1]).max() < 0.02  # the row stays straight
    assert p.length == pytest.approx(clean.length, abs=0.05)
    # without timestamps a jump cannot be told from a gap: its 2 m sideways steps are refused as holes
    with pytest.raises(ConfigError, match="gap of 2.00 m between fix 59 and fix 60, 4.9 m along the recording, refused"):
        GlobalPath.from_latlon(latlon_of(hit), GEO, quality=np.full(len(hit), FIX_RTK))


def test_jumps_at_the_start_and_in_the_turn_are_rejected():
    xy, t = u_track()
    hit = xy.copy()
    hit[:8] += [-1.5, 1.5]  # the first fixes are off (a jump at the start)
    k = int(np.argmax(xy[:, 0]))  # the turn's apex
    hit[k - 5 : k + 5] += [2.0, 0.0]
    p = build(hit, t)
    jumps = p.report.of_kind("jump")
    assert [(j.first, j.last) for j in jumps] == [(0, 7), (k - 5, k + 4)]
    assert p.xy[:, 0].max() < xy[:, 0].max() + 0.1  # the turn's apex where it was
    assert not p.report.of_kind("gap") or all(g.action == "bridged" for g in p.report.of_kind("gap"))


def test_a_gap_in_a_turn_is_refused_naming_it():
    xy, t = u_track()
    k = int(np.argmax(xy[:, 0]))
    keep = np.ones(len(xy), bool)
    keep[k - 15 : k + 15] = False  # a 3 s outage through the turn's apex: 1.5 m of a 1 m-radius turn
    with pytest.raises(ConfigError) as exc:
        build(xy[keep], t[keep])
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("waypoints: cannot be trusted: gap of ")
    assert f"between fix {k - 16} (t = {t[k - 16]:.1f} s) and fix {k - 15} (t = {t[k + 15]:.1f} s)" in msg  # numbers as given
    assert "3.1 s without a usable fix" in msg and "navigation.path.max_bridge_error = 0.1 m" in msg
    # the same hole is bridged when the user allows a large bridge error
    p = build(xy[keep], t[keep], cfg=GlobalPathConfig(max_bridge_error=5.0))
    assert [g.action for g in p.report.of_kind("gap")] == ["bridged"]


def test_a_gap_in_a_straight_row_is_bridged_and_reported():
    xy, t = u_track()
    keep = np.ones(len(xy), bool)
    keep[40:90] = False  # 5 s without a fix in the first row: 4 m
    p = build(xy[keep], t[keep])
    (gap,) = p.report.of_kind("gap")
    assert gap.action == "bridged" and gap.size == pytest.approx(4.08, abs=0.05) and gap.t1 - gap.t0 == pytest.approx(5.1)
    row = (p.xy[:, 0] > 2.0) & (p.xy[:, 0] < 8.0) & (p.xy[:, 1] < 1.0)
    assert np.abs(p.xy[row, 1]).max() < 0.05  # (the noisy slopes at its ends carry into the bridge)


def test_float_stretches_are_reported_with_what_was_done():
    xy, t = u_track()
    q = np.full(len(xy), FIX_RTK)
    q[30:60] = FIX_FLOAT  # in the row: dropped
    k = int(np.argmax(xy[:, 0]))
    q[k - 15 : k + 15] = FIX_FLOAT  # through the turn: kept, down-weighted
    p = build(xy, t, q)
    a, b = p.report.of_kind("float")
    assert (a.first, a.last, a.action) == (30, 59, "dropped") and a.size == pytest.approx(29 * 0.08, abs=0.2)
    assert (b.first, b.last, b.action) == (k - 15, k + 14, "kept") and "down-weighted" in b.detail


def test_a_stop_in_the_recording_is_reported():
    xy, t = u_track()
    stop = np.repeat(xy[50:51], 150, axis=0) + np.random.default_rng(1).normal(0, 0.005, (150, 2))
    rec = np.vstack([xy[:50], stop, xy[51:]])
    p = build(rec, np.arange(len(rec)) * DT)
    (s,) = p.report.of_kind("stop")
    assert s.action == "reported" and s.size == pytest.approx(14.9, abs=0.2) and (s.first, s.last) == (50, 199)


def test_time_running_backwards_is_refused():
    xy, t = u_track()
    t = t.copy()
    t[100] = t[98]
    with pytest.raises(ConfigError, match=r"time runs backwards from fix 99 \(t = 9.900 s\) to fix 100"):
        build(xy, t)


def test_the_csv_reader_and_the_fix_list_carry_the_times(tmp_path):
    from optnav.io import write_waypoints_csv

    xy, t = u_track()
    hit = xy.copy()
    hit[60:70] += [0.0, 2.0]
    ll = latlon_of(hit)
    fixes = [GPSFix(t=float(ti), lat=float(a), lon=float(b), quality=FIX_RTK, sigma=0.015) for ti, (a, b) in zip(t, ll)]
    for p in (GlobalPath.from_waypoints(fixes, GEO), GlobalPath.from_waypoints_csv(write_waypoints_csv(tmp_path / "w.csv", fixes), GEO)):
        assert [(j.first, j.last) for j in p.report.of_kind("jump")] == [(60, 69)]


# ---------------------------------------------------------------- against the scenario


@pytest.fixture(scope="module")
def small():
    from optnav.scenario import load_scenario

    return load_scenario("paper-gps", ["field.row_length=10", "route.n_paths=2", "experiment.plots=false", "sim.progress=false"])


def _route(sc):
    from optnav.sim2d.field import field_geometry
    from optnav.sim2d.route import coverage_route

    fld = field_geometry(sc.field)
    return fld, coverage_route(fld, sc.route, sc.vehicle)


def test_a_recording_far_from_the_field_is_refused(small):
    from optnav.experiments.trials import check_recording

    fld, route = _route(small)
    far = GeoReference(small.field.origin_lat + 18.0, small.field.origin_lon)  # ~2,000 km north
    lat, lon = far.to_latlon(route.xy[::10, 0], route.xy[::10, 1])
    # thousands of km off: the path builder itself refuses it in the field's frame (issue 30) ...
    with pytest.raises(ConfigError, match=r"lies 1,99\d\.\d km from the field's origin \(31.471987, -83.527951\)"):
        GlobalPath.from_latlon(np.column_stack([lat, lon]), fld.geo, small.navigation.path)
    # ... and a recording a few hundred metres off is the recording check's
    near = GeoReference(small.field.origin_lat + 0.005, small.field.origin_lon)  # ~550 m north
    lat, lon = near.to_latlon(route.xy[::10, 0], route.xy[::10, 1])
    p = GlobalPath.from_latlon(np.column_stack([lat, lon]), fld.geo, small.navigation.path)
    with pytest.raises(ConfigError, match=r"fixes lie outside the field \(the farthest .* m beyond its bounds.*field.origin_lat = 31.471987"):
        check_recording(p, small)


def test_an_incomplete_or_stuck_recording_is_refused(small):
    from optnav.experiments.trials import check_recording

    fld, route = _route(small)
    part = route.xy[: int(0.6 * len(route.xy)) : 10]
    p = GlobalPath.from_latlon(latlon_of(part, fld.geo), fld.geo, small.navigation.path)
    with pytest.raises(ConfigError, match=r"recording: incomplete: it ends \d+\.\d m from the route's end"):
        check_recording(p, small)
    whole = GlobalPath.from_latlon(latlon_of(route.xy[::10], fld.geo), fld.geo, small.navigation.path)
    assert check_recording(whole, small)["end_offset_m"] < 0.1
    from optnav.experiments.trials import check_recording_run

    stuck = SimpleNamespace(stop_reason="stuck: less than 0.25 m of progress …", metrics={"sim_time_s": 52.0, "distance_m": 17.5})
    with pytest.raises(ConfigError, match=r"did not reach the route's end: it stopped after 52.0 s and 17.5 m with 'stuck: less"):
        check_recording_run(stuck)
    check_recording_run(SimpleNamespace(stop_reason="route end reached", metrics={}))


def test_given_waypoints_far_from_the_field_are_refused_before_anything_is_written(small, tmp_path):
    from optnav.experiments.trials import Arm, record_then_trials

    _, route = _route(small)
    far = GeoReference(small.field.origin_lat, small.field.origin_lon + 0.5)  # ~47 km east
    lat, lon = far.to_latlon(route.xy[::10, 0], route.xy[::10, 1])
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match="lies 47.5 km from the field's origin"):  # the path builder's check (issue 30)
        record_then_trials(small, out, {"gps": Arm("gps")}, waypoints={"lat": lat, "lon": lon})
    assert not out.exists()


def test_optnav_run_with_an_outage_through_a_turn_of_the_recording_is_refused(tmp_path):
    out = tmp_path / "gps"
    r = optnav_subprocess("run", "paper-gps", "--out", str(out), "--set", "field.row_length=10", "--set", "route.n_paths=2",
                          "--set", "experiment.trials=1", "--set", "experiment.plots=false",
                          "--set", "sensors.gps.outages=[{start=16.0, duration=3.0}]",
                          "--set", "sim.ideal=true", "--set", "navigation.recorder=truth",
                          *[a for kv in KIND_HARDWARE for a in ("--set", kv)])  # the exact gap pinned below
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("optnav: error: recording (")
    assert "cannot be trusted: gap of 1.60 m between fix 159 (t = 15.9 s) and fix 160 (t = 19.0 s), 12.6 m along the recording, refused" in lines[0]
    assert not out.exists()  # a refused run is all or nothing: no trial follows the recording, nothing is left


def test_a_stalled_recording_run_is_refused_before_any_trial(tmp_path):
    # a motor too weak for rolling resistance: the reference driver never gets going
    out = tmp_path / "gps"
    r = optnav_subprocess("run", "paper-gps", "--out", str(out), "--set", "field.row_length=10", "--set", "route.n_paths=2",
                          "--set", "experiment.plots=false", "--set", "physics.motor_force=30", "--set", "sim.stuck_time=5")
    assert r.returncode == 2, r.stdout + r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert "the recording run did not reach the route's end: it stopped after 5.0 s" in line
    assert "with 'stuck: less than 0.25 m of progress along the route in 5.0 s (sim.stuck_time) at x = " in line
    assert not (out / "waypoints.csv").exists() and not (out / "trial_1").exists()


def test_every_hole_the_check_bridges_the_spline_gets_right():
    """Holes of 0.3–2 m cut every 0.5 m along a noisy U-turn recording: each is either refused
    or bridged by a path within 5 cm of the true track (the tyres have 11 cm either side)."""
    from optnav.geometry import Polyline

    xy, t = u_track()
    truth, _ = u_track(noise=0.0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(truth, axis=0).T))])
    bridged = refused = 0
    worst = 0.0
    for c in (0.3, 0.8, 1.3, 2.0):
        for s0 in np.arange(8.0, s[-1] - 8.0 - c, 0.5):  # from the row into the turn and out
            hole = (s > s0) & (s < s0 + c)
            try:
                p = build(xy[~hole], t[~hole])
            except ConfigError:
                refused += 1
                continue
            bridged += 1
            worst = max(worst, float(Polyline(p.xy).distance(truth[hole]).max()))
    assert worst < 0.05
    assert bridged > 20 and refused > 10  # both outcomes happen: the test can fail either way
