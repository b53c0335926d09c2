"""The steering actuator (issue 25): an acme-screw linear actuator on a steering arm, and the
operator who drives a rover with it."""

import math

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.trials import record
from optnav.models.steering import INCH, wheel_rate
from optnav.scenario import load_scenario
from optnav.sim2d.world import World
from world_stubs import DT, drive, stub_field

LINEAR = ["vehicle.steer_actuator=linear", f"vehicle.steer_stroke_speed={1.0 * INCH}", "vehicle.steer_arm=0.1"]


def test_wheel_rate_is_stroke_speed_over_the_steering_arm():
    assert wheel_rate(0.0254, 0.1) == pytest.approx(0.254)  # 1 in/s on 0.1 m: 14.6 deg/s
    sc = load_scenario("default", LINEAR)
    assert sc.vehicle.max_steer_rate == pytest.approx(0.254)
    assert load_scenario("default").vehicle.max_steer_rate == pytest.approx(math.radians(90.0))  # the servo stays the default
    # the class's range: 0.5 in/s on 0.15 m to 2 in/s on 0.07 m is 4.9-41.6 deg/s at the wheels
    assert math.degrees(wheel_rate(0.5 * INCH, 0.15)) == pytest.approx(4.85, abs=0.01)
    assert math.degrees(wheel_rate(2.0 * INCH, 0.07)) == pytest.approx(41.6, abs=0.1)


def test_a_steering_step_reaches_the_wheels_at_the_configured_rate():
    sc = load_scenario("default", LINEAR + ["vehicle.steer_time_constant=0.05"])
    rate = sc.vehicle.max_steer_rate  # 0.254 rad/s
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    steer = np.array([w.steer] + [s.steer for s in drive(w, 0.0, sc.vehicle.max_steer, 40)])  # a full-lock step, 2 s
    slope = np.diff(steer) / DT
    assert slope[5:].max() <= rate * (1 + 1e-9)
    assert np.median(slope[5:]) == pytest.approx(rate, rel=1e-6)  # the rod at full speed
    assert steer[-1] == pytest.approx(40 * DT * rate, rel=0.02)  # 2 s at 14.6 deg/s: 29 deg, not yet the 40 deg asked
    # the rate comes from the stroke: twice the stroke speed, twice the rate
    fast = load_scenario("default", LINEAR[:1] + [f"vehicle.steer_stroke_speed={2.0 * INCH}", "vehicle.steer_arm=0.1", "vehicle.steer_time_constant=0.05"])
    w = World(fast.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    fast_steer = np.array([w.steer] + [s.steer for s in drive(w, 0.0, sc.vehicle.max_steer, 20)])
    assert fast_steer[-1] == pytest.approx(2 * steer[20], rel=0.02)


def test_actuator_keys_are_validated():
    with pytest.raises(ConfigError, match="vehicle.steer_actuator"):
        load_scenario("default", ["vehicle.steer_actuator=hydraulic"])
    with pytest.raises(ConfigError, match="vehicle.steer_stroke_speed"):
        load_scenario("default", ["vehicle.steer_stroke_speed=-0.01"])
    with pytest.raises(ConfigError, match="steer_arm"):  # 0.2 m would need 0.257 m of rod for +-40 deg: more than 8 in
        load_scenario("default", ["vehicle.steer_actuator=linear", "vehicle.steer_arm=0.2"])


SHORT = ["field.n_plots=1", "route.n_paths=3", "field.row_length=30", "sim.progress=false"]
TEN_DEG_S = ["vehicle.steer_actuator=linear", f"vehicle.steer_stroke_speed={math.radians(10.0) * 0.1}", "vehicle.steer_arm=0.1"]


@pytest.mark.slow
def test_the_operator_completes_a_recording_at_10_deg_s_by_slowing_down():
    sc = load_scenario("paper-gps", SHORT + TEN_DEG_S)
    assert math.degrees(sc.vehicle.max_steer_rate) == pytest.approx(10.0)
    follows = record(sc)
    blind = record(load_scenario("paper-gps", SHORT + TEN_DEG_S + ["operator.follow_actuator=false"]))
    fast = record(load_scenario("paper-gps", SHORT))  # the 90 deg/s servo

    def turn_speed(res):
        log = res.log
        turn = np.asarray(res.route.is_turn, bool)[res.route.project(log[["x", "y"]].to_numpy()).index]
        return float(log["v"][turn].mean())

    assert follows.stop_reason == "route end reached"
    # it stays on the route: within 0.5 m everywhere (blind: over 1 m off, 30 cm on the rows' mean)
    assert follows.metrics["lateral_error_max_cm"] < 50.0
    assert blind.metrics["lateral_error_max_cm"] > 100.0 and blind.metrics["lateral_error_rows_mean_cm"] > 20.0
    assert follows.metrics["lateral_error_rows_mean_cm"] < 6.0
    # ... by slowing down in the turns: well below the blind operator's and the fast servo's turn speed
    assert turn_speed(follows) < 0.6 * turn_speed(blind) and turn_speed(follows) < 0.6 * turn_speed(fast)
