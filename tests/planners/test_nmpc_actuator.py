"""The NMPC carries the steering actuator it drives: with the paper's linear actuator
(vehicle.steer_actuator = "linear") its δ̇ bound is the rod's stroke speed over the steering arm
(optnav.models.steering), not the RC servo's 90 °/s, and its plans keep to it."""

from __future__ import annotations

import math

import numpy as np

from optnav.bench.mpc import closed_loop
from optnav.models.steering import wheel_rate
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.nmpc import NMPC
from optnav.planners.mpc.receding_horizon import RecedingHorizonTracker
from optnav.scenario import load_scenario
from mpc_cases import CFG, recorded_plans, straight_reference


def test_the_nmpc_plans_within_the_linear_actuators_rate():
    veh = VehicleParams(steer_actuator="linear", steer_stroke_speed=0.0254, steer_arm=0.1)
    rate = wheel_rate(0.0254, 0.1)  # 0.254 rad/s = 14.6 deg/s
    assert veh.max_steer_rate == rate < math.radians(VehicleParams().max_steer_rate_deg) / 5
    nmpc = NMPC(CFG, veh, solver="fatrop")
    assert np.isclose(np.max(nmpc._ubx), 1e20) and np.any(np.isclose(nmpc._ubx, rate)) and np.any(np.isclose(nmpc._lbx, -rate))
    with recorded_plans(nmpc) as plans:
        tr = RecedingHorizonTracker(nmpc, CFG, veh)
        lg = closed_loop(tr, straight_reference(length=30.0), veh, CFG.dt, x0=np.array([0.0, 0.4, 0.0, 0.5, 0.0]), max_time=4.0)
    ok = [p for p in plans if p.success]
    assert len(ok) >= 0.9 * len(plans) > 0
    peak = max(float(np.max(np.abs(p.U[:, 1]))) for p in ok)
    # the 0.4 m step asks for more than the rod can give: the plans ride the bound, never past it
    assert rate * 0.95 <= peak <= rate + 1e-6
    assert abs(lg["lateral"][-1]) < abs(lg["lateral"][0])  # and it still closes on the path


def test_the_hybrids_nmpc_is_built_with_the_scenarios_actuator():
    sc = load_scenario("field-best", ["hybrid.local_planner=nmpc", "vehicle.steer_actuator=linear",
                                      "vehicle.steer_stroke_speed=0.03", "vehicle.steer_arm=0.12"])
    from optnav.navigators.hybrid import HybridNavigator

    nav = HybridNavigator(sc)
    solver = nav.mpc.solver
    assert np.any(np.isclose(solver._ubx, 0.03 / 0.12)) and solver.vehicle.max_steer_rate == 0.03 / 0.12
