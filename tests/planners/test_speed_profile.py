"""The speed planned through a turn from the steering rate (optnav.planners.speed_profile, issue 27):
slow where the planned path's curvature changes, so a slow actuator keeps up with the plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pyclothoids")

from optnav.models.vehicle import VehicleParams  # noqa: E402
from optnav.planners.headland import limits, plan_arc_turn  # noqa: E402
from optnav.planners.speed_profile import turn_speed_profile  # noqa: E402

RATE = math.radians(16.2)  # the calibrated medoid's linear actuator at the wheels [rad/s]
MARGIN, V_PLAN, V_MAX, ACCEL = 0.99, 0.15, 0.8, 0.3


def planned_row_turn_row(width: float = 1.94):
    """3 m of row, the arc turn planned for V_PLAN (clothoid ramps at the rate limit there), 3 m of row back."""
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, RATE, V_PLAN, MARGIN)
    turn = plan_arc_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, width, math.pi]), 1.0, km, sm, 0.01)
    ds = 0.01
    before = np.arange(-3.0, 0.0, ds)
    s = np.concatenate([before - before[0], 3.0 + turn.s[1:] - turn.s[0],
                        3.0 + turn.s[-1] + np.arange(ds, 3.0, ds)])
    kappa = np.concatenate([np.zeros(len(before)), turn.curvature[1:], np.zeros(len(np.arange(ds, 3.0, ds)))])
    return v, turn, s, kappa


def test_the_profile_keeps_the_steering_rate_within_the_actuators_at_every_point():
    """|δ̇| = L cos²δ · v · |dκ/ds| ≤ margin · δ̇_max along the planned turn at the profile's speed, with the
    bound reached (the profile is not just slow everywhere) and the rows at the cruise speed."""
    v, turn, s, kappa = planned_row_turn_row()
    speed = turn_speed_profile(s, kappa, v.wheelbase, RATE, MARGIN, V_MAX, V_PLAN, ACCEL)
    delta = np.arctan(v.wheelbase * kappa)
    rate = v.wheelbase * np.cos(delta) ** 2 * speed * np.abs(np.gradient(kappa, s))
    assert np.max(rate) <= MARGIN * RATE * (1 + 1e-6)
    assert np.max(rate) >= 0.95 * MARGIN * RATE  # tight where the ramps are
    # the ramps onto the arcs (|κ| near 1/R) are driven faster than the plan's speed by sec²δ, not at it
    top = (np.abs(kappa) > 0.9) & (np.abs(np.gradient(kappa, s)) > 1.0)
    assert top.any() and np.min(speed[top]) > 1.3 * V_PLAN
    assert speed[0] == pytest.approx(V_MAX) and speed[-1] == pytest.approx(V_MAX)
    assert np.min(speed) >= V_PLAN - 1e-9
    # it brakes and accelerates at most at ACCEL: |d(v²)/ds| ≤ 2a
    assert np.max(np.abs(np.diff(speed**2) / np.diff(s))) <= 2 * ACCEL * (1 + 1e-6)
    # without the profile (the cruise speed through the turn) the same turn needs far more than the actuator has
    assert np.max(v.wheelbase * np.cos(delta) ** 2 * V_MAX * np.abs(np.gradient(kappa, s))) > 4 * RATE


def test_a_rate_limited_steering_follows_the_planned_curvature_at_the_profile_speed_and_not_at_cruise():
    """A kinematic steering servo (δ̇ ≤ δ̇_max, 20 Hz) commanded the plan's δ(s) = atan(L κ(s)) a tick ahead
    stays within a degree of it at the profile's speed; driven through at the cruise speed it lags by many."""
    v, turn, s, kappa = planned_row_turn_row()
    speed = turn_speed_profile(s, kappa, v.wheelbase, RATE, MARGIN, V_MAX, V_PLAN, ACCEL)
    want = np.arctan(v.wheelbase * kappa)

    def worst_lag(vel: np.ndarray) -> float:
        dt, pos, d, worst = 0.05, 0.0, 0.0, 0.0
        while pos < s[-1]:
            vk = float(np.interp(pos, s, vel))
            target = float(np.interp(pos + vk * dt, s, want))
            d += min(max(target - d, -RATE * dt), RATE * dt)
            pos += vk * dt
            worst = max(worst, abs(d - float(np.interp(pos, s, want))))
        return math.degrees(worst)

    assert worst_lag(speed) < 1.0
    assert worst_lag(np.full(len(s), V_MAX)) > 5.0
