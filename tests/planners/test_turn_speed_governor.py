"""The steering-rate speed governor on planned turns (``headland.governor``) and the row map's reach past the
row ends (``hybrid.row_map_beyond``)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from optnav.estimation.row_map import RowMap
from optnav.models.vehicle import VehicleParams
from optnav.navigators.hybrid import HybridNavigator
from optnav.planners.feedforward import governed_speed
from optnav.planners.speed_profile import steering_rate_speed


def test_governor_is_below_the_plans_speed_on_a_ramp_planned_at_the_rate():
    # a clothoid ramp planned for v_p at margin m of the rate: over l the plan's wheel angle moves m rate l / v_p
    rate, tau, v_p, m, ell = math.radians(9.2), 0.19, 0.15, 0.99, 0.3
    v = governed_speed(m * rate * ell / v_p, 0.0, ell, rate, tau)
    assert v == pytest.approx(v_p / (m + tau * v_p / ell))
    assert v < v_p
    # the actuator further behind (a surge, the lock reached late): slower still
    assert governed_speed(m * rate * ell / v_p + 0.05, 0.0, ell, rate, tau) < 0.9 * v


def test_governor_keeps_the_wheels_in_time_on_the_bicycle_model():
    """A curvature ramp planned at the actuator's rate (0 -> 1/m over 0.6 m, driven with the plan's curvature read
    ahead by the lag): at twice the planned speed (a surge) the rate-limited, lagging wheels fall 14 deg behind the
    plan; capped by the governor they stay within a few degrees, and at the planned speed it does not slow the rover."""
    veh = VehicleParams(max_steer_rate_deg=10.0, steer_time_constant=0.19)
    L, rate, tau, dt, ell = veh.wheelbase, veh.max_steer_rate, veh.steer_time_constant, 0.01, 0.3
    s_ramp = 0.6

    def kappa(s: float) -> float:
        return min(max(s, 0.0) / s_ramp, 1.0)

    v_plan = float(steering_rate_speed(np.array([0.0]), np.array([1.0 / s_ramp]), L, rate, 1.0)[0])

    def worst_lag(k: float, governor: bool) -> float:
        s, d, worst, t = -0.5, 0.0, 0.0, 0.0
        while s < s_ramp + 0.3:
            cmd = math.atan(L * kappa(s + k * v_plan * tau))
            d += min(max((cmd - d) * (1.0 - math.exp(-dt / tau)), -rate * dt), rate * dt)
            v = k * v_plan
            if governor:
                v = min(v, governed_speed(math.atan(L * kappa(s + ell)), d, ell, rate, tau))
            s, t = s + v * dt, t + dt
            worst = max(worst, abs(math.atan(L * kappa(s)) - d))
        return worst

    assert worst_lag(2.0, False) > math.radians(10.0)
    assert worst_lag(2.0, True) < math.radians(4.0)
    assert worst_lag(1.0, True) == pytest.approx(worst_lag(1.0, False), abs=math.radians(0.1))


def test_hybrid_governor_caps_the_speed_while_the_modelled_steering_lags():
    veh = VehicleParams(max_steer_rate_deg=10.0, steer_time_constant=0.19)
    tracking = SimpleNamespace(planned_turn_ahead=lambda s, d: True, planned_curvature=lambda s: 1.0)
    nav = SimpleNamespace(gps=SimpleNamespace(tracking=tracking), headland=SimpleNamespace(governor_preview=0.3),
                          scenario=SimpleNamespace(vehicle=veh), dt=0.05, steer_model=0.0, max_dsteer=veh.max_steer_rate * 0.05)
    cap = HybridNavigator._governor(nav, 1.0, 0.0)  # wheels straight, the plan at full curvature ahead
    assert cap == pytest.approx(governed_speed(math.atan(veh.wheelbase), 0.0, 0.3, veh.max_steer_rate, 0.19))
    assert cap < 0.2
    for _ in range(200):  # the modelled wheels come round to the plan's angle: the cap lifts
        cap = HybridNavigator._governor(nav, 1.0, math.atan(veh.wheelbase))
    assert nav.steer_model == pytest.approx(math.atan(veh.wheelbase), abs=1e-3)
    assert cap > 1.0
    tracking.planned_turn_ahead = lambda s, d: False  # off the planned turns: no cap
    assert HybridNavigator._governor(nav, 1.0, 0.0) == math.inf


def test_row_map_reaches_past_the_row_ends_only_as_far_as_asked():
    rm = RowMap([np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])])
    assert rm.line_at(np.array([10.8, 0.05]), 0.3) is None  # in the headland, 0.8 m past the end
    hit = rm.line_at(np.array([10.8, 0.05]), 0.3, beyond=1.5)
    assert hit is not None and hit[1] == pytest.approx(0.0)
    assert rm.line_at(np.array([12.0, 0.05]), 0.3, beyond=1.5) is None
    assert rm.line_at(np.array([-1.0, 0.05]), 0.3, beyond=1.5) is not None  # the other end too
