"""Planned headland turns (issue 27 item 3): clothoid turns within the curvature and curvature-rate
limits of the vehicle's steering angle and rate, spliced into a recording between its rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pyclothoids")

from optnav.models.vehicle import VehicleParams  # noqa: E402
from optnav.planners.global_path import GlobalPath  # noqa: E402
from optnav.planners.headland import HeadlandConfig, limits, plan_arc_turn, plan_turn, replan_turns  # noqa: E402


def numeric_curvature(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, κ) of sampled points by finite differences, independent of the planner's own numbers."""
    d = np.gradient(xy, axis=0)
    dd = np.gradient(d, axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    k = (d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / ds**3
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    return s, k


@pytest.mark.parametrize(("rate_deg", "speed", "width", "side"), [(90.0, 0.4, 1.94, 1.0), (20.0, 0.4, 1.94, -1.0),
                                                                  (20.0, 0.3, 2.91, 1.0), (40.0, 0.6, 1.94, -1.0)])
def test_a_planned_turn_never_exceeds_the_curvature_or_curvature_rate_limit(rate_deg, speed, width, side):
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(rate_deg), speed, 0.85)
    yaw0 = 0.3
    t, n = np.array([math.cos(yaw0), math.sin(yaw0)]), np.array([-math.sin(yaw0), math.cos(yaw0)])
    end = np.array([*(side * width * n), yaw0 + math.pi])
    turn = plan_turn(np.array([0.0, 0.0, yaw0]), end, km, sm, max_depth=4.0, resolution=0.01)
    assert turn.max_curvature <= km * (1 + 1e-6) and turn.max_curvature_rate <= sm * (1 + 1e-6)
    s, k = numeric_curvature(turn.xy)
    inner = slice(3, -3)
    assert np.max(np.abs(k[inner])) <= km * 1.01
    # the rate from the sampled headings (κ = dθ/ds at the midpoints, then dκ/ds), robust to uneven spacing
    sm_ = 0.5 * (turn.s[1:] + turn.s[:-1])
    kh = np.diff(turn.yaw) / np.diff(turn.s)
    assert np.max(np.abs(kh)) <= km * 1.01
    assert np.max(np.abs(np.diff(kh) / np.diff(sm_))) <= sm * 1.05
    # it joins the rows: starts and ends on the poses, straight (κ = 0), and stays within the headland
    assert np.allclose(turn.xy[0], [0.0, 0.0], atol=1e-6) and np.allclose(turn.xy[-1], end[:2], atol=1e-4)
    assert abs(turn.curvature[0]) < 1e-9 and abs(turn.curvature[-1]) < 1e-6
    assert float(np.max(turn.xy @ t)) <= 4.0 + 1e-6
    assert np.sign(np.mean(turn.curvature)) == side  # turns toward the next row


def test_an_impossible_turn_is_refused_naming_the_limits():
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(5.0), 0.8, 0.85)
    with pytest.raises(ValueError, match="kappa"):
        plan_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.97, math.pi]), km, sm, max_depth=1.0)


def recorded_route(wobble: float = 0.01) -> np.ndarray:
    """Row (20 m east) → by-eye U-turn of radius 0.97 m (too tight: κ 1.03) → row back west, 1.94 m north."""
    rng = np.random.default_rng(1)
    row1 = np.column_stack([np.arange(0.0, 20.0, 0.1), np.zeros(200)])
    a = np.linspace(-math.pi / 2, math.pi / 2, 40)
    turn = np.column_stack([20.0 + 0.97 * np.cos(a), 0.97 + 0.97 * np.sin(a)])
    row2 = np.column_stack([np.arange(19.9, 0.0, -0.1), np.full(199, 1.94)])
    xy = np.vstack([row1, turn, row2])
    return xy + wobble * rng.standard_normal(xy.shape)


def test_replanned_route_keeps_the_rows_and_replaces_the_turn():
    path = GlobalPath.from_xy(recorded_route())
    v = VehicleParams()
    cfg = HeadlandConfig(enabled=True, speed=0.4)
    km, sm = limits(v.wheelbase, v.max_steer, v.max_steer_rate, cfg.speed, cfg.margin)
    assert np.max(np.abs(path.curvature)) > km  # the by-eye turn is tighter than the plan may be
    xy, turns = replan_turns(path.xy, path.s, path.curvature, cfg, km, sm)
    assert len(turns) == 1
    new = GlobalPath.from_xy(xy)
    rows = np.abs(new.xy[:, 0] - 10.0) < 8.0
    # the rows are the recording's (same points), the turn is the plan's
    assert np.all((np.abs(new.xy[rows, 1]) < 0.05) | (np.abs(new.xy[rows, 1] - 1.94) < 0.05))
    turn_zone = new.xy[:, 0] > 19.0
    assert np.max(np.abs(new.curvature[turn_zone])) <= km * 1.05
    assert np.max(new.xy[:, 0]) > 20.97  # a bulb turn: the rover cannot turn inside the 1.94 m


def test_a_wobble_inside_a_row_is_not_a_headland_turn():
    """A by-eye correction (an S of curvature > the threshold) inside a row is kept as recorded."""
    x = np.arange(0.0, 20.0, 0.05)
    y = 0.15 * np.exp(-((x - 10.0) / 0.6) ** 2)
    path = GlobalPath.from_xy(np.column_stack([x, y]))
    cfg = HeadlandConfig(enabled=True, turn_curvature=0.25)
    assert np.max(np.abs(path.curvature)) > cfg.turn_curvature
    xy, turns = replan_turns(path.xy, path.s, path.curvature, cfg, 0.9, 4.0)
    assert turns == [] and np.array_equal(xy, path.xy)


def test_the_turns_are_planned_before_the_run_and_only_placed_at_the_datum(monkeypatch):
    """GPSPathTracking plans the turns at construction (episode set-up), not in a control step: placing
    the path in the EKF frame at the navsat datum re-expresses the planned turn and plans nothing."""
    import optnav.navigators.path_tracking as pt
    from optnav.estimation.navsat import NavSatTransform
    from optnav.geo import GeoReference
    from optnav.scenario import load_scenario

    sc = load_scenario("field-best", ["headland.margin=0.85", "headland.shape=\"shortest\""])  # κ_max 0.90 1/m, below the recorded turn's 1.03
    geo = GeoReference(31.47, -83.53)
    xy = recorded_route(0.002)
    lat, lon = geo.to_latlon(xy[:, 0], xy[:, 1])
    tracking = pt.GPSPathTracking(sc, np.column_stack([lat, lon]), geo)
    assert len(tracking.turns) == 1  # planned already, before any observation

    def no_planning(*_a, **_k):
        raise AssertionError("a turn was planned after construction")

    navsat = NavSatTransform()
    navsat.set_datum(lat[0], lon[0], 0.4, np.array([2.0, -1.0, 1.1]))  # the EKF frame: rotated and shifted
    in_step, _ = pt.planned_turns(tracking.path_field.in_frame(navsat), sc.headland, sc.vehicle)  # planned in that frame
    monkeypatch.setattr(pt, "replan_turns", no_planning)
    monkeypatch.setattr(pt, "planned_points", no_planning)
    path = tracking.place_path(navsat)
    v = sc.vehicle
    km, _ = limits(v.wheelbase, v.max_steer, v.max_steer_rate, sc.headland.speed, sc.headland.margin)
    # the placed path is the planned one: its turn within the plan's curvature (the recording's is 1.03 1/m) ...
    assert np.max(np.abs(path.curvature)) <= km * 1.05 < 1.0
    # ... and the planned turn's points, carried into the EKF frame, lie on it (within 1 cm)
    tl, tn = geo.to_latlon(tracking.turns[0].xy[:, 0], tracking.turns[0].xy[:, 1])
    tw = np.column_stack(navsat.to_world(tl, tn))
    d = np.min(np.hypot(tw[:, None, 0] - path.xy[None, :, 0], tw[:, None, 1] - path.xy[None, :, 1]), axis=1)
    assert np.max(d) < 0.02  # the path's smoothing spline joins the turn to the rows' fixes
    # the same path as one planned in the EKF frame itself (the frames are a rigid motion apart)
    assert abs(path.length - in_step.length) < 0.01
    q = in_step.xy[::10]
    assert np.max(np.min(np.hypot(q[:, None, 0] - path.xy[None, :, 0], q[:, None, 1] - path.xy[None, :, 1]), axis=1)) < 0.005


@pytest.mark.parametrize(("margin", "along", "width"), [(m, a, w) for m in (0.85, 0.9, 0.95, 0.97, 0.99) for a, w in ((0.04, 1.87), (0.0, 1.94))]
                         + [(m, -0.4, 0.85) for m in (0.9, 0.95, 0.99)])
def test_a_turn_at_the_edge_of_the_steering_is_found_not_refused(margin, along, width):
    """Row gaps of the route (skip-one 1.87-1.94 m; adjacent 0.85 m, an omega turn) with the plan allowed up
    to 99 % of the steering: the planner finds a turn within the limits (Nelder-Mead on the penalty alone
    stalled just over them: 1.079 > 1.072 1/m at margin 0.97, 0.948 > 0.899 at 0.85). (An omega turn at
    margin 0.85 is still refused: 0.948 > 0.899 1/m.)"""
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, v.max_steer_rate, 0.4, margin)
    turn = plan_turn(np.array([0.0, 0.0, 0.0]), np.array([along, width, math.pi]), km, sm, max_depth=4.0)
    assert turn.max_curvature <= km * (1 + 1e-6) and turn.max_curvature_rate <= sm * (1 + 1e-6)
    assert np.allclose(turn.xy[-1], [along, width], atol=1e-4)


def test_an_apex_hint_pulls_the_turn_to_the_recorded_apex():
    """shape 'recorded_apex': the turn through (near) the recorded turn's deepest point, not the shortest one."""
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, v.max_steer_rate, 0.4, 0.99)
    start, end = np.array([0.0, 0.0, 0.0]), np.array([0.0, 2.0, math.pi])
    short = plan_turn(start, end, km, sm)
    deep = plan_turn(start, end, km, sm, apex_hint=np.array([1.6, 1.0]))
    assert float(np.max(short.xy[:, 0])) < 1.3  # the shortest: a near-semicircle, 1.2 m deep
    assert abs(float(np.max(deep.xy[:, 0])) - 1.6) < 0.05 and deep.length > short.length
    assert deep.max_curvature <= km * (1 + 1e-6) and deep.max_curvature_rate <= sm * (1 + 1e-6)
    # replan_turns passes the recording's deepest point when asked
    path = GlobalPath.from_xy(recorded_route())
    cfg = HeadlandConfig(enabled=True, margin=0.99, shape="recorded_apex")
    km2, sm2 = limits(v.wheelbase, v.max_steer, v.max_steer_rate, cfg.speed, cfg.margin)
    _, (turn,) = replan_turns(path.xy, path.s, path.curvature, cfg, km2, sm2)
    _, (shortest,) = replan_turns(path.xy, path.s, path.curvature, cfg.model_copy(update={"shape": "shortest"}), km2, sm2)
    reach = float(np.max(path.xy[:, 0]))  # the recorded turn reaches 20.97 m
    assert abs(float(np.max(turn.xy[:, 0])) - reach) < 0.1
    assert abs(float(np.max(turn.xy[:, 0])) - reach) < abs(float(np.max(shortest.xy[:, 0])) - reach)


def coverage_turn(d: float, radius: float, n: int = 400) -> np.ndarray:
    """The coverage route's own turn from (0, 0) heading +x to (0, d) heading −x, written out here (independent
    of the planner): quarter arc, straight, quarter arc for d ≥ 2R; three tangent arcs (away, round, back) else."""
    if d >= 2 * radius:
        a = np.linspace(-math.pi / 2, 0.0, n)
        first = np.column_stack([radius * np.cos(a), radius + radius * np.sin(a)])
        line = np.column_stack([np.full(n, radius), np.linspace(radius, d - radius, n)])
        second = np.column_stack([radius * np.cos(-a[::-1]), d - radius + radius * np.sin(-a[::-1])])
        return np.vstack([first, line, second])
    c1, c3 = np.array([0.0, -radius]), np.array([0.0, d + radius])  # the away arcs' centres
    c2 = np.array([math.sqrt(4 * radius**2 - (radius + d / 2) ** 2), d / 2])  # the round arc's, 2R from both
    p12, p23 = 0.5 * (c1 + c2), 0.5 * (c2 + c3)
    arc = lambda c, p, q, ccw: (lambda a0, a1: np.column_stack([c[0] + radius * np.cos(t := np.linspace(a0, a0 + (np.mod(a1 - a0, 2 * math.pi) if ccw else -np.mod(a0 - a1, 2 * math.pi)), n)), c[1] + radius * np.sin(t)]))(math.atan2(*(p - c)[::-1]), math.atan2(*(q - c)[::-1]))  # noqa: E731
    return np.vstack([arc(c1, np.zeros(2), p12, False), arc(c2, p12, p23, True), arc(c3, p23, np.array([0.0, d]), False)])


@pytest.mark.parametrize(("rate_deg", "width", "fit_cm"), [(16.2, 1.94, 1.2), (10.0, 1.94, 2.2), (26.0, 0.97, 1.2), (16.2, 4.85, 0.7)])
def test_an_arc_turn_stays_within_the_limits_and_on_the_routes_arcs(rate_deg, width, fit_cm):
    """shape 'route_arcs' at the field set's slow actuators (10-26 deg/s) planned for 0.15 m/s: the turn's
    sampled curvature and curvature rate stay within the limits, it leaves and rejoins the row lines with κ = 0,
    and it lies within ~1 cm (mean) of the coverage route's arcs (a bulb for the skip-one and adjacent rows,
    a U for the long return); planned for 0.4 m/s (the ramps 2.7x longer) it does not."""
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(rate_deg), 0.15, 0.99)
    turn = plan_arc_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, width, math.pi]), 1.0, km, sm, 0.01)
    assert turn.max_curvature <= km * (1 + 1e-6) and turn.max_curvature_rate <= sm * (1 + 1e-6)
    sm_ = 0.5 * (turn.s[1:] + turn.s[:-1])
    kh = np.diff(turn.yaw) / np.diff(turn.s)
    assert np.max(np.abs(kh)) <= km * 1.01 and np.max(np.abs(np.diff(kh) / np.diff(sm_))) <= sm * 1.05
    assert abs(turn.curvature[0]) < 1e-9 and abs(turn.curvature[-1]) < 1e-6
    # on the row lines: it starts behind the row end on the first, ends beyond the next's start on the second
    assert abs(turn.xy[0, 1]) < 1e-6 and turn.xy[0, 0] <= 0.0 and abs(turn.xy[-1, 1] - width) < 1e-3 and turn.xy[-1, 0] <= 1e-3
    assert abs(turn.yaw[-1] - turn.yaw[0] - math.pi) < 1e-6  # a left turn of half a revolution
    route = coverage_turn(width, 1.0)
    from optnav.geometry import Polyline

    assert 100 * float(np.mean(Polyline(turn.xy).distance(route))) < fit_cm
    km4, sm4 = limits(v.wheelbase, v.max_steer, math.radians(rate_deg), 0.4, 0.99)
    fast = plan_arc_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, width, math.pi]), 1.0, km4, sm4, 0.01)
    assert float(np.mean(Polyline(fast.xy).distance(route))) > 1.5 * float(np.mean(Polyline(turn.xy).distance(route)))


def test_an_arc_turn_tighter_than_the_steering_is_refused():
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(16.2), 0.15, 0.85)
    with pytest.raises(ValueError, match="radius"):
        plan_arc_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.94, math.pi]), 0.8, km, sm)


def test_map_row_ends_put_the_turn_on_the_planting_maps_rows_not_the_recordings():
    """row_end 'map': the turn leaves the map's row centreline 'entry' beyond its end, wherever the recording's
    rows (here 6 cm off) and its by-eye turn were."""
    from optnav.planners.headland import map_row_end

    rows = [np.column_stack([np.arange(0.0, 20.01, 0.1), np.zeros(201)]), np.column_stack([np.arange(0.0, 20.01, 0.1), np.full(201, 1.94)])]
    q, yaw = map_row_end(rows, np.array([20.3, 0.06]), 1.0, leaving=True)
    assert np.allclose(q, [21.0, 0.0]) and abs(yaw) < 1e-9
    q, yaw = map_row_end(rows, np.array([20.2, 1.9]), 1.0, leaving=False)
    assert np.allclose(q, [21.0, 1.94]) and abs(abs(yaw) - math.pi) < 1e-9
    path = GlobalPath.from_xy(recorded_route() + np.array([0.0, 0.06]))
    v = VehicleParams()
    cfg = HeadlandConfig(enabled=True, speed=0.15, margin=0.99, shape="route_arcs", radius=0.97, row_end="map", entry=1.0)
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(16.2), cfg.speed, cfg.margin)
    xy, (turn,) = replan_turns(path.xy, path.s, path.curvature, cfg, km, sm, rows)
    assert float(np.max(turn.xy[:, 0])) == pytest.approx(21.0 + 0.97, abs=0.03)  # the map's row end + entry + R (a U: 1.94 = 2R)
    assert abs(turn.xy[0, 1]) < 1e-6 and abs(turn.xy[-1, 1] - 1.94) < 1e-3  # on the map's lines, not the recording's
    # the recording's rows are bent onto the map's lines before the turn (no jump), and kept further back
    new = GlobalPath.from_xy(xy)
    assert np.all(np.abs(np.diff(new.xy, axis=0)).max(axis=1) < 0.05)
    far = new.xy[:, 0] < 15.0
    assert np.all(np.abs(new.xy[far, 1] - 0.06) < 0.05) or np.all((np.abs(new.xy[far, 1] - 0.06) < 0.05) | (np.abs(new.xy[far, 1] - 2.0) < 0.05))


def test_a_u_turn_with_a_straight_across_the_headland_is_planned_as_one_turn():
    """The coverage route's return turn: two quarter turns with 2.85 m of straight between them. Neither is a
    headland turn alone (90 deg < min_turn_deg); with merge_gap above the straight they are one U, and a wobble
    in the next row is not chained onto it."""
    rng = np.random.default_rng(2)
    r = 1.0
    row1 = np.column_stack([np.arange(0.0, 20.0, 0.05), np.zeros(400)])
    a = np.linspace(-math.pi / 2, 0.0, 40)
    q1 = np.column_stack([20.0 + r * np.cos(a), r + r * np.sin(a)])
    across = np.column_stack([np.full(57, 21.0), np.linspace(r + 0.05, 3.85 - 0.05, 57)])
    q2 = np.column_stack([20.0 + r * np.cos(-a[::-1]), 3.85 + r * np.sin(-a[::-1])])
    x2 = np.arange(19.95, 0.0, -0.05)
    row2 = np.column_stack([x2, 4.85 + 0.03 * np.exp(-((x2 - 16.0) / 0.3) ** 2)])  # a by-eye wobble 4 m into the row
    xy = np.vstack([row1, q1, across, q2, row2]) + 0.002 * rng.standard_normal((400 + 40 + 57 + 40 + len(x2), 2))
    path = GlobalPath.from_xy(xy)
    v = VehicleParams()
    cfg = HeadlandConfig(enabled=True, speed=0.15, margin=0.99, shape="route_arcs", radius=1.0, row_end="turn_mean")
    km, sm = limits(v.wheelbase, v.max_steer, math.radians(16.2), cfg.speed, cfg.margin)
    assert replan_turns(path.xy, path.s, path.curvature, cfg, km, sm)[1] == []  # two quarter turns: kept as recorded
    _, turns = replan_turns(path.xy, path.s, path.curvature, cfg.model_copy(update={"merge_gap": 5.0}), km, sm)
    assert len(turns) == 1
    (turn,) = turns
    assert abs(turn.yaw[-1] - turn.yaw[0] - math.pi) < 0.02 and abs(turn.xy[-1, 1] - 4.85) < 0.03
    assert float(np.max(turn.xy[:, 0])) == pytest.approx(21.0, abs=0.2)  # a U about as deep as its arcs (a bulb: 1.3 m deeper)
