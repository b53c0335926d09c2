"""The hybrid's selectable local planner (issue 27 item 4) and its row measurement's covariance."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.models.vehicle import VehicleParams
from optnav.navigators.common import PathMemory, SeenPath
from optnav.navigators.hybrid import HybridNavigator, row_measurement_sigma
from optnav.perception.config import PerceptionConfig
from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig
from optnav.scenario import load_scenario


def seen(offset: float, heading: float = 0.0, width: float = 0.97) -> PathMemory:
    """A memory holding one frame whose centreline is the line y = offset + x tan(heading) (robot frame)."""
    x = np.linspace(0.3, 3.0, 12)
    cl = np.column_stack([x, offset + x * math.tan(heading)])
    res = SimpleNamespace(ok=True, reason="", centerline=cl, goal_xy=cl[6], width=width, lateral_offset=offset,
                          heading_error=heading, obstacles=np.zeros((0, 2)), n_obstacles=0)
    m = PathMemory(1.0)
    m.add(SeenPath(0.0, np.zeros(3), res))
    return m


@pytest.mark.parametrize("offset", [0.12, -0.08])
def test_pure_pursuit_local_planner_steers_onto_the_perceived_centreline(offset):
    nav = SimpleNamespace(memory=seen(offset), cfg=SimpleNamespace(row_lookahead=1.0, row_goal="seen"),
                          pp=PurePursuit(PurePursuitConfig(), VehicleParams()))
    v, steer = HybridNavigator._row_pursuit(nav, np.zeros(3), 0.5)
    assert np.sign(steer) == np.sign(offset) and abs(steer) > math.radians(2.0)
    assert v > 0.0
    # δ = atan(2 L sin α / l_d) toward the centreline point 1 m ahead
    alpha = math.atan2(offset, 1.0)
    assert steer == pytest.approx(math.atan(2 * VehicleParams().wheelbase * math.sin(alpha) / math.hypot(1.0, offset)), rel=0.05)


def test_nmpc_horizon_is_moved_onto_the_perceived_row_with_its_corridor():
    """The GPS reference runs along y = 0; the camera sees the row's centre 0.1 m to the left."""
    nav = SimpleNamespace(memory=seen(0.1, width=0.9), _in_row=True, _pose=np.zeros(3), _pose_local=np.zeros(3), path_width=0.97)
    k = 10
    r = np.zeros((k, 6))
    r[:, 0] = np.linspace(0.0, 2.0, k)
    r2, corr = HybridNavigator._vision_reference(nav, r, r[:, 0], None)
    assert np.allclose(r2[:, 1], 0.1, atol=1e-9) and np.allclose(r2[:, 0], r[:, 0])
    assert np.allclose(corr, [[0.45, -0.45]] * k)
    nav._in_row = False  # in the turns the GPS reference is left alone
    r3, c3 = HybridNavigator._vision_reference(nav, r, r[:, 0], None)
    assert r3 is r and c3 is None


def test_row_measurement_sigma_comes_from_the_error_model_and_its_persistence():
    p = PerceptionConfig(mode="error-model", error_model_scale=1.0)
    so, sh = row_measurement_sigma(p, 5.0)
    so2, sh2 = row_measurement_sigma(p.model_copy(update={"error_model_scale": 0.5}), 5.0)
    assert so2 == pytest.approx(0.5 * so, rel=1e-6) or so2 == 0.01
    # more persistent errors (τ up) are worth less per frame
    so3, _ = row_measurement_sigma(p.model_copy(update={"error_model_tau": 6.4}), 5.0)
    assert so3 > so
    assert row_measurement_sigma(p.model_copy(update={"mode": "oracle"}), 5.0) == (0.01, math.radians(0.5))


def test_local_planner_is_validated():
    with pytest.raises(ConfigError, match="local_planner"):
        load_scenario("paper-hybrid", ["hybrid.local_planner=stanley"])
    assert load_scenario("paper-hybrid").hybrid.local_planner == "dwa"  # the paper's system stays the default
    s = load_scenario("field-best")
    assert s.hybrid.row_measurement and s.headland.enabled and s.ekf.heading_bias.enabled


def test_centerline_gap_measures_a_goal_against_the_seen_row():
    nav = SimpleNamespace(memory=seen(0.1))
    assert HybridNavigator._centerline_gap(nav, np.array([1.0, 0.3]), np.zeros(3)) == pytest.approx(0.2)
    assert HybridNavigator._centerline_gap(nav, np.array([2.0, 0.1]), np.zeros(3)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("left", [0.06, -0.04])
def test_map_row_goal_steers_the_estimate_onto_the_planting_maps_row_whatever_the_camera_sees(left):
    """row_goal 'map': the rover estimated ``left`` of the map's row (along +x, driven either way) steers back
    onto it, toward the row's point row_lookahead ahead; the camera's centreline (here 0.2 m off) is not the goal."""
    from optnav.estimation.row_map import RowMap

    row = np.column_stack([np.linspace(-5.0, 5.0, 101), np.zeros(101)])
    for yaw in (0.0, math.pi):
        y = left if yaw == 0.0 else -left  # the rover's own left, driving east or west
        nav = SimpleNamespace(memory=seen(0.2), cfg=SimpleNamespace(row_lookahead=1.0, row_goal="map", row_map_beyond=0.0), row_map=RowMap([row]),
                              path_width=0.97, pp=PurePursuit(PurePursuitConfig(), VehicleParams()))
        pose = np.array([0.3, y, yaw])
        v, steer = HybridNavigator._row_pursuit(nav, np.zeros(3), 0.5, pose, 0.0)
        want = PurePursuit(PurePursuitConfig(), VehicleParams()).command(pose, np.array([0.3 + math.cos(yaw), 0.0])).steer
        assert steer == pytest.approx(want, abs=1e-9)
        assert np.sign(steer) == -np.sign(left) and abs(steer) > math.radians(1.0)
    # off every map row (beyond its ends): the camera's centreline again
    nav.row_map = RowMap([row + np.array([20.0, 0.0])])
    _, steer = HybridNavigator._row_pursuit(nav, np.zeros(3), 0.5, np.array([0.3, 0.0, 0.0]), 0.0)
    assert steer > math.radians(2.0)  # toward the camera's row, 0.2 m to the left


def test_feedforward_turn_tracker_is_what_steers_a_planned_turn():
    """headland.tracker 'feedforward': on a planned turn the hybrid's GPS-mode steering is the plan's curvature
    (read ahead) plus feedback, not pure pursuit: on the path with no error it is atan(L kappa_ahead)."""
    L = VehicleParams().wheelbase
    kappa = 0.8
    path = SimpleNamespace(point_at=lambda s: np.array([0.0, 0.0]), heading_at=lambda s: 0.0, length=10.0)
    tracking = SimpleNamespace(planned_turn_ahead=lambda s, d: True, planned_curvature=lambda s: kappa if s > 0.0 else 0.0)
    hl = SimpleNamespace(enabled=True, tracker="feedforward", lookahead=0.5, ff_preview=0.0, ff_distance=0.6, ff_damping=0.9)
    nav = SimpleNamespace(gps=SimpleNamespace(path=path, tracking=tracking), headland=hl, dt=0.05,
                          scenario=SimpleNamespace(vehicle=VehicleParams()), pp=PurePursuit(PurePursuitConfig(), VehicleParams()),
                          cfg=SimpleNamespace(pp_turn_lookahead=0.0))
    nav._turn_feedforward = lambda pose, s, v: HybridNavigator._turn_feedforward(nav, pose, s, v)
    _, steer = HybridNavigator._pursuit(nav, np.zeros(3), 0.0, 0.2)
    assert steer == pytest.approx(math.atan(L * kappa))
    _, left = HybridNavigator._pursuit(nav, np.array([0.0, 0.05, 0.0]), 0.0, 0.2)  # 5 cm left of the path: less left steer
    assert left < steer - math.radians(2.0)
    hl.tracker = "pure_pursuit"  # the paper's law: the goal 0.5 m ahead on the path (here its origin: straight ahead)
    _, pp = HybridNavigator._pursuit(nav, np.array([-0.5, 0.0, 0.0]), 0.0, 0.2)
    assert pp == pytest.approx(0.0, abs=1e-9)
