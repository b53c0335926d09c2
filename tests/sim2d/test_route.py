"""Coverage route: visiting order, continuity, drivability, headland containment, labels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from optnav.config import ConfigError
from optnav.models.vehicle import VehicleParams
from optnav.sim2d.field import generate_field
from optnav.sim2d.config import FieldConfig, RouteConfig
from optnav.sim2d.route import check_layout, coverage_order, coverage_route, turn_depth

VEH = VehicleParams()  # min turning radius 0.894 m
NARROW = VehicleParams(track_width=0.3, width=0.35, wheel_width=0.05)  # same turns, fits 0.5 m rows (0.47 m with plants)


def field9(**kw):
    base = dict(n_plots=3, rows_per_plot=3, row_length=10.0)  # 9 rows → 8 paths
    base.update(kw)
    return generate_field(FieldConfig(**base), 0)


def check_drivable(route, radius, res):
    """Continuity of position and yaw, curvature bound, and consistency of yaw/curvature with xy."""
    ds = np.linalg.norm(np.diff(route.xy, axis=0), axis=1)
    assert abs(route.resolution - res) <= 0.02 * res
    # chord of an arc of length h is h (1 - h²/24R²): within 1e-4 of the sample spacing
    np.testing.assert_allclose(ds, route.resolution, atol=1e-4)
    np.testing.assert_allclose(np.diff(route.s), route.resolution, rtol=1e-9)
    dyaw = np.diff(route.yaw)
    assert np.abs(dyaw).max() <= route.resolution / radius + 1e-9
    assert np.abs(route.curvature).max() <= 1.0 / radius + 1e-9
    # across a joint of two primitives (arc/straight/row) the two-sample checks below do not hold
    k = np.searchsorted(route.s, route.knots)
    smooth = np.ones(len(route) - 1, bool)
    smooth[np.clip(k - 1, 0, len(smooth) - 1)] = False
    assert smooth.mean() > 0.9
    assert (np.abs(np.diff(route.curvature))[smooth] < 1e-3).all()
    # the chord direction is the mean of the two sample headings (to second order) …
    chord = np.arctan2(np.diff(route.xy[:, 1]), np.diff(route.xy[:, 0]))
    mid = 0.5 * (route.yaw[1:] + route.yaw[:-1])
    err = np.abs(np.angle(np.exp(1j * (chord - mid))))
    assert err[smooth].max() < 1e-4 and err.max() < route.resolution / radius
    # … and the yaw rate along s agrees with the labelled curvature
    k_fd = dyaw / route.resolution
    k_mid = 0.5 * (route.curvature[1:] + route.curvature[:-1])
    assert np.abs(k_fd - k_mid)[smooth].max() < 1e-3


def test_order_skip1_eight_paths_matches_paper_pattern():
    assert coverage_order(0, 8, 1) == [0, 2, 4, 6, 1, 3, 5, 7]
    assert coverage_order(0, 9, 2) == [0, 3, 6, 1, 4, 7, 2, 5, 8]
    assert coverage_order(3, 4, 0) == [3, 4, 5, 6]
    assert coverage_order(0, 1, 1) == [0]


@given(st.integers(0, 20), st.integers(1, 60), st.integers(0, 6))
def test_order_covers_each_path_once(start, n, skip):
    o = coverage_order(start, n, skip)
    assert sorted(o) == list(range(start, start + n))
    steps = np.diff(o)
    # within a pass the step is skip+1; a new pass starts at the first path the previous one skipped
    new_pass = np.flatnonzero(steps != skip + 1) + 1
    assert len(new_pass) == min(skip + 1, n) - 1
    assert [o[j] for j in new_pass] == [start + p for p in range(1, len(new_pass) + 1)]


def test_route_order_segments_and_labels():
    f = field9()
    rc = RouteConfig(skip=1, turn_radius=1.0)
    r = coverage_route(f, rc, VEH)
    assert r.order == (0, 2, 4, 6, 1, 3, 5, 7)
    rows = [s for s in r.segments if s.kind == "row"]
    turns = [s for s in r.segments if s.kind == "turn"]
    assert [s.path for s in rows] == list(r.order)
    assert len(turns) == 7 and [s.kind for s in r.segments[::2]] == ["row"] * 8
    # segments tile the samples without gaps
    assert r.segments[0].start == 0 and r.segments[-1].stop == len(r)
    assert all(a.stop == b.start for a, b in zip(r.segments, r.segments[1:]))
    for seg in r.segments:
        sl = slice(seg.start, seg.stop)
        assert (r.is_turn[sl] == (seg.kind == "turn")).all()
        assert (r.path_index[sl] == seg.path).all()
        assert (r.segment[sl] == r.segments.index(seg)).all()
        assert (r.speed[sl] == (rc.turn_speed if seg.kind == "turn" else rc.speed)).all()
    # alternate driving direction; the 6 → 1 return happens at the row-start headland
    assert [s.direction for s in rows] == [1, -1] * 4
    assert turns[3].from_path == 6 and turns[3].to_path == 1 and turns[3].turn_type == "u"
    assert all(t.turn_type == "bulb" for t in turns[:3])  # 2 × 0.97 m < 2 R
    # every path is covered exactly once: its row samples lie on its centreline
    for seg in rows:
        p = r.xy[seg.start : seg.stop]
        inside = f.beyond_row_ends(p) < -1e-6
        i, off = f.nearest_path(p[inside])
        assert (i == seg.path).all() and np.abs(off).max() < 1e-9
        covered = f.row_coords(p[inside])[:, 0]
        assert covered.min() < 0.05 and covered.max() > f.row_length - 0.05
    check_drivable(r, rc.turn_radius, rc.resolution)


def test_start_pose_and_length():
    f = field9()
    rc = RouteConfig(start_path=2, n_paths=3, skip=0, row_entry=0.7)
    r = coverage_route(f, rc, VEH)
    assert r.order == (2, 3, 4)
    start = f.path_centerline(2)[0] - 0.7 * f.row_direction
    np.testing.assert_allclose(r.xy[0], start, atol=1e-9)
    assert r.yaw[0] == pytest.approx(0.0, abs=1e-12)
    # skip 0 with 0.97 m paths and R = 1: three rows of 10 + 2·0.7 m and two bulb turns
    d, R = f.path_width(2), rc.turn_radius
    a = math.sqrt(4 * R * R - (R + d / 2) ** 2)
    b1 = math.atan2(d / 2 + R, a)
    bulb = R * (3 * math.pi - 4 * b1)
    assert r.length == pytest.approx(3 * (10.0 + 1.4) + 2 * bulb, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    spacing=st.floats(0.5, 2.5),
    radius=st.floats(0.9, 3.0),
    skip=st.integers(0, 3),
    heading=st.floats(-180.0, 180.0),
    entry=st.floats(0.0, 1.0),
)
def test_route_drivable_and_inside_headland(spacing, radius, skip, heading, entry):
    hw = entry + (1.0 + math.sqrt(3.0)) * radius + 0.01  # deepest possible bulb
    f = generate_field(FieldConfig(n_plots=1, rows_per_plot=7, row_spacing=spacing, row_length=4.0,
                                   row_heading_deg=heading, headland_width=hw, weed_density=0.0), 0)
    rc = RouteConfig(skip=skip, turn_radius=radius, row_entry=entry)
    r = coverage_route(f, rc, NARROW)
    assert sorted(r.order) == list(range(6))
    check_drivable(r, radius, rc.resolution)
    turn = r.xy[r.is_turn]
    depth = f.beyond_row_ends(turn)
    # turns stay in the headland, beyond every row end (so they never cross a row line)
    assert depth.min() >= entry - 1e-9
    assert depth.max() <= hw + 1e-9
    assert depth.max() == pytest.approx(entry + max(
        turn_depth(abs(f.path_offsets[b] - f.path_offsets[a]), radius) for a, b in zip(r.order, r.order[1:])), abs=0.02)
    # … and outside the rows, the route is on a path centreline
    inside = f.beyond_row_ends(r.xy) < -1e-6
    assert not (inside & r.is_turn).any()
    _, off = f.nearest_path(r.xy[inside])
    assert np.abs(off).max() < 1e-9


def test_curved_rows_route_follows_centrelines():
    f = field9(curvature_amplitude=0.2, curvature_wavelength=12.0, row_heading_deg=25.0)
    rc = RouteConfig(skip=1, turn_radius=1.2, row_entry=0.4)
    r = coverage_route(f, rc, VEH)
    check_drivable(r, rc.turn_radius, rc.resolution)
    inside = f.beyond_row_ends(r.xy) < -1e-6
    i, off = f.nearest_path(r.xy[inside])
    assert (i == r.path_index[inside]).all()
    assert np.abs(off).max() < 1e-6
    assert np.abs(r.curvature[~r.is_turn]).max() > 0.01  # rows really bend
    assert f.beyond_row_ends(r.xy[r.is_turn]).min() >= rc.row_entry - 1e-9


def test_headland_too_narrow_is_refused_with_required_width():
    f = field9(headland_width=1.5)
    rc = RouteConfig(skip=1, turn_radius=1.0, row_entry=0.5)
    need = 0.5 + turn_depth(2 * 0.97, 1.0)  # bulb between paths 2 apart
    with pytest.raises(ConfigError, match=rf"field.headland_width.*route.turn_radius.*≥ {need:.3f}"):
        coverage_route(f, rc, VEH)
    # wide paths (U turns only) fit in a shallower headland
    g = field9(headland_width=1.6, row_spacing=1.5)
    coverage_route(g, rc.model_copy(update={"n_paths": 6, "skip": 1}), VEH)


def test_refuses_turn_radius_below_vehicle_and_missing_paths():
    f = field9()
    with pytest.raises(ConfigError, match="route.turn_radius"):
        coverage_route(f, RouteConfig(turn_radius=0.5), VEH)
    with pytest.raises(ConfigError, match="route.n_paths"):
        coverage_route(f, RouteConfig(start_path=5, n_paths=4), VEH)


def test_to_latlon_and_nearest_offset():
    f = field9(row_heading_deg=40.0)
    r = coverage_route(f, RouteConfig(), VEH)
    ll = r.to_latlon()
    assert ll.shape == (len(r), 2)
    x, y = f.geo.to_local(ll[:, 0], ll[:, 1])
    np.testing.assert_allclose(np.column_stack([x, y]), r.xy, atol=1e-6)
    # a known lateral offset on a row segment is measured as that offset
    k = np.flatnonzero(~r.is_turn)[500:5000:97]
    left = np.column_stack([-np.sin(r.yaw[k]), np.cos(r.yaw[k])])
    pr = r.project(r.xy[k] + 0.12 * left)
    idx, off = pr.index, pr.lateral
    np.testing.assert_allclose(off, 0.12, atol=1e-9)
    assert np.abs(idx - k).max() <= 1
    pr1 = r.project(r.xy[k[0]] - 0.05 * left[0])
    i1, o1 = pr1.index, pr1.lateral
    assert i1 == k[0] and o1 == pytest.approx(-0.05)


def test_route_deterministic_and_paper_field_route():
    f = generate_field(FieldConfig(), 0)
    r = coverage_route(f, RouteConfig(), VEH)
    assert sorted(r.order) == list(range(191))
    assert r.order[:3] == (0, 2, 4) and r.order[95] == 190 and r.order[96] == 1
    assert abs(r.resolution - 0.03) < 1e-4
    r2 = coverage_route(f, RouteConfig(), VEH)
    np.testing.assert_array_equal(r.xy, r2.xy)


def test_check_layout_refuses_from_config_alone():
    fc = FieldConfig(n_plots=3, rows_per_plot=3, row_length=10.0, headland_width=1.5)
    with pytest.raises(ConfigError, match="field.headland_width"):
        check_layout(fc, RouteConfig(), VEH)
    with pytest.raises(ConfigError, match="route.start_path"):
        check_layout(fc.model_copy(update={"headland_width": 5.0}), RouteConfig(start_path=8), VEH)
    # rows bending tighter than the turn radius
    fc2 = FieldConfig(n_plots=1, rows_per_plot=3, row_length=10.0, curvature_amplitude=0.05, curvature_wavelength=5.0)
    with pytest.raises(ConfigError, match="field.curvature_amplitude.*tighter than route.turn_radius = 15"):
        check_layout(fc2, RouteConfig(turn_radius=15.0), VEH)
    assert check_layout(fc.model_copy(update={"headland_width": 5.0}), RouteConfig(), VEH) == [0, 2, 4, 6, 1, 3, 5, 7]


def test_route_keeps_clear_of_the_plants():
    f = generate_field(FieldConfig(n_plots=2, row_length=15.0, plant_position_sigma=0.01), 2)
    r = coverage_route(f, RouteConfig(row_entry=0.0), VEH)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(f.plants).query(r.xy)
    assert d[~r.is_turn].min() > 0.97 / 2 - 5 * 0.01
    assert d[r.is_turn].min() > 0.04  # turns start right at the row ends, beyond the last seed


def test_a_rover_wider_than_the_row_gap_is_refused_naming_the_keys():
    # 0.55 m track + 0.08 m tyres + 2 × 0.06 m canopy = 0.75 m: rows 0.75 m apart leave no room
    fc = FieldConfig(n_plots=1, rows_per_plot=3, row_length=10.0, row_spacing=0.75)
    msg = (r"key 'field.row_spacing' = 0.75: the rover does not fit between the rows: vehicle.track_width \+ "
           r"vehicle.wheel_width \+ 2 × field.plant_radius = 0.55 \+ 0.08 \+ 2 × 0.06 = 0.750 m")
    with pytest.raises(ConfigError, match=msg):
        check_layout(fc, RouteConfig(), VEH)
    with pytest.raises(ConfigError, match="field.row_spacing"):  # the route builder refuses it too
        coverage_route(generate_field(fc, 0), RouteConfig(), VEH)
    check_layout(fc.model_copy(update={"row_spacing": 0.76}), RouteConfig(), VEH)  # 5 mm either side: drivable
    with pytest.raises(ConfigError, match=r"2 × field.plant_radius = 0.55 \+ 0.08 \+ 2 × 0.18 = 0.990 m"):  # bigger plants
        check_layout(fc.model_copy(update={"row_spacing": 0.97, "plant_radius": 0.18}), RouteConfig(), VEH)
    check_layout(fc.model_copy(update={"row_spacing": 0.5}), RouteConfig(), NARROW)  # a narrower rover fits


def test_rows_shorter_than_the_vehicle_are_refused():
    long_rover = VehicleParams(length=2.5)
    fc = FieldConfig(n_plots=1, rows_per_plot=3, row_length=2.0)
    with pytest.raises(ConfigError, match=r"key 'field.row_length' = 2.0: the rows are shorter than the vehicle \(vehicle.length = 2.5 m\)"):
        check_layout(fc, RouteConfig(), long_rover)
    check_layout(fc.model_copy(update={"row_length": 2.5}), RouteConfig(), long_rover)


@pytest.mark.parametrize(
    "sets, needle",
    [
        (["field.row_spacing=0.7"], "key 'field.row_spacing' = 0.7: the rover does not fit between the rows"),
        (["vehicle.track_width=0.8", "vehicle.width=0.9"], "vehicle.track_width + vehicle.wheel_width + 2 × field.plant_radius = 0.8 + 0.08"),
        (["field.row_length=2.0", "vehicle.length=3.0"], "key 'field.row_length' = 2.0: the rows are shorter than the vehicle"),
        (["vehicle.max_steer_deg=20"], "key 'route.turn_radius' = 1.0: tighter than the vehicle's minimum turning radius"),
    ],
)
def test_the_scenario_refuses_a_layout_the_rover_cannot_drive_at_load(sets, needle):
    from optnav.scenario import load_scenario

    with pytest.raises(ConfigError) as exc:
        load_scenario("paper-gps", sets)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
