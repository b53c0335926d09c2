"""Pure pursuit (paper's modified version) on a plain kinematic bicycle model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.models import VehicleParams, kinematic_rhs, rk4_step
from optnav.planners import GlobalPath, GlobalPathConfig, PurePursuit, PurePursuitConfig, pure_pursuit_steer, speed_law

VEH = VehicleParams()
DT = 0.05


def simulate(path, pose0, cfg=None, steps=600, speed=None):
    pp = PurePursuit(cfg or PurePursuitConfig(), VEH)
    x = np.asarray(pose0, dtype=float)
    hint = None
    lat, steers = [], []
    for _ in range(steps):
        out, proj = pp.track(x, path, speed=speed or 0.5, hint=hint, dt=DT)
        hint = proj.index
        lat.append(proj.lateral)
        steers.append(out.steer)
        v = out.speed if speed is None else speed
        x = rk4_step(kinematic_rhs, x, np.array([v, out.steer]), DT, VEH.wheelbase)
    return np.array(lat), np.array(steers)


def straight(length=80.0):
    return GlobalPath.from_xy(np.column_stack([np.arange(0, length, 0.1), np.zeros(int(length / 0.1))]), GlobalPathConfig(smoothing=0.0))


def test_offset_on_a_straight_line_decays():
    lat, steers = simulate(straight(), (0.0, 0.6, 0.0), steps=500)
    assert abs(lat[0]) == pytest.approx(0.6, abs=1e-6)
    # envelope decays: every later 2 s window has a smaller peak than the one before
    peaks = [np.abs(lat[i : i + 40]).max() for i in range(0, 400, 40)]
    assert all(b <= a + 1e-4 for a, b in zip(peaks, peaks[1:]))
    assert np.abs(lat[-50:]).max() < 0.005
    assert np.abs(lat).max() <= 0.6 + 1e-6  # no overshoot beyond the initial offset


@pytest.mark.parametrize("radius", [1.0, 2.0, 5.0])
def test_steady_state_steering_on_a_circle_is_atan_L_over_R(radius):
    assert radius >= VEH.min_turn_radius
    a = np.arange(0.0, 6.0 * math.pi, 0.02 / radius)
    path = GlobalPath.from_xy(np.column_stack([radius * np.cos(a), radius * np.sin(a)]), GlobalPathConfig(smoothing=0.0))
    cfg = PurePursuitConfig(lookahead=0.8)
    lat, steers = simulate(path, (radius, 0.0, math.pi / 2), cfg=cfg, steps=400, speed=0.5)
    expected = math.atan(VEH.wheelbase / radius)
    assert np.mean(steers[-100:]) == pytest.approx(expected, abs=2e-3)
    assert np.abs(lat[-100:]).max() < 0.01


def test_steering_angle_and_rate_limits_are_respected():
    lat, steers = simulate(straight(), (0.0, 1.0, 0.0), cfg=PurePursuitConfig(lookahead=0.4), steps=300)
    assert np.abs(steers).max() <= VEH.max_steer + 1e-12
    assert np.abs(np.diff(steers)).max() <= VEH.max_steer_rate * DT + 1e-12
    assert np.isclose(np.abs(steers).max(), VEH.max_steer)  # 1 m offset at 0.4 m look-ahead saturates
    assert np.abs(steers[-20:]).max() < 0.01


def test_speed_law_and_lookahead():
    cfg = PurePursuitConfig(lookahead=0.5, lookahead_gain=1.0, lookahead_max=1.2, speed_gain=0.12, v_min=0.3, v_max=0.8)
    pp = PurePursuit(cfg, VEH)
    assert pp.lookahead_distance(0.0) == pytest.approx(0.5)
    assert pp.lookahead_distance(0.5) == pytest.approx(1.0)
    assert pp.lookahead_distance(3.0) == pytest.approx(1.2)
    assert speed_law(0.0, 0.12, 0.3, 0.8) == 0.8
    assert speed_law(0.3, 0.12, 0.3, 0.8) == pytest.approx(0.4)
    assert speed_law(0.6, 0.12, 0.3, 0.8) == pytest.approx(0.3)
    assert pure_pursuit_steer(math.pi / 2, 1.0, 0.75) == pytest.approx(math.atan(1.5))


def test_goal_past_the_end_continues_straight():
    p = straight(10.0)
    pp = PurePursuit(PurePursuitConfig(lookahead=1.0), VEH)
    g = pp.goal_on_path(p, p.length - 0.2, 0.0)
    assert g[0] == pytest.approx(p.length + 0.8, abs=1e-6) and g[1] == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=50, deadline=None)
@given(
    alpha=st.floats(-math.pi, math.pi),
    ld=st.floats(0.1, 5.0),
    gain=st.floats(0.0, 1.0),
)
def test_command_is_bounded_and_speed_in_range(alpha, ld, gain):
    cfg = PurePursuitConfig(speed_gain=gain, v_min=0.3, v_max=0.8)
    out = PurePursuit(cfg, VEH).command((0.0, 0.0, 0.0), (ld * math.cos(alpha), ld * math.sin(alpha)))
    assert abs(out.steer) <= VEH.max_steer + 1e-12
    assert 0.3 - 1e-12 <= out.speed <= 0.8 + 1e-12
    assert math.copysign(1.0, out.steer) == math.copysign(1.0, math.sin(alpha)) or abs(math.sin(alpha)) < 1e-12
    unclipped = math.atan2(2 * VEH.wheelbase * math.sin(alpha), ld)
    assert out.steer == pytest.approx(max(-VEH.max_steer, min(VEH.max_steer, unclipped)), abs=1e-9)
