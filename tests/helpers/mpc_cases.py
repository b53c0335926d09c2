"""What the MPC tests share: the horizon they solve, a straight reference, the plans a solver
returns during a closed loop, and the bounds every returned plan must keep."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.config import MPCConfig
from optnav.planners.mpc.receding_horizon import PathReference

CFG = MPCConfig(horizon=30, dt=0.1, enforce_time_budget=False)  # tests must not depend on the machine's load


def straight_reference(length: float = 40.0, speed: float = 0.6, half_width: float | None = None) -> PathReference:
    """The x axis every 3 cm at ``speed`` (m/s), with a corridor of ± ``half_width`` (m) when given."""
    s = np.arange(0.0, length, 0.03)
    n = len(s)
    cl = None if half_width is None else np.full(n, half_width)
    cr = None if half_width is None else np.full(n, -half_width)
    return PathReference.from_arrays(np.stack([s, np.zeros(n)], 1), np.zeros(n), s, np.zeros(n), np.full(n, speed), cl, cr)


@contextlib.contextmanager
def recorded_plans(solver) -> Iterator[list]:
    """Every plan ``solver.solve`` returns inside the block, in order."""
    plans: list = []
    orig = solver.solve

    def spy(*a, **k):
        sol = orig(*a, **k)
        plans.append(sol)
        return sol

    solver.solve = spy
    try:
        yield plans
    finally:
        del solver.solve


def assert_plans_keep_the_bounds(plans: list, cfg: MPCConfig, veh: VehicleParams, tol: float = 1e-6) -> None:
    """At least 95 % of the plans solved, and each solved one keeps the steering angle and rate, the
    acceleration and the speed within the vehicle's and the controller's bounds."""
    ok = [p for p in plans if p.success]
    assert len(ok) >= 0.95 * len(plans) > 0
    vmax = min(cfg.v_max, veh.max_speed)
    for p in ok:
        assert np.all(np.abs(p.X[1:, 4]) <= veh.max_steer + tol)
        assert np.all(np.abs(p.U[:, 1]) <= veh.max_steer_rate + tol)
        assert np.all(p.U[:, 0] <= veh.max_accel + tol) and np.all(p.U[:, 0] >= -veh.max_decel - tol)
        assert np.all(p.X[1:, 3] <= vmax + tol) and np.all(p.X[1:, 3] >= cfg.v_min - tol)
