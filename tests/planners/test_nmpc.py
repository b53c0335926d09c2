"""CasADi NMPC (ipopt / fatrop / rti): convergence, hard bounds, corridor, forced failures."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from optnav.bench.mpc import closed_loop, synthetic_route
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.config import NMPC_SOLVERS
from optnav.planners.mpc.nmpc import NMPC
from optnav.planners.mpc.receding_horizon import RecedingHorizonTracker, shift_plan
from mpc_cases import CFG, assert_plans_keep_the_bounds, recorded_plans, straight_reference

VEH = VehicleParams()


@pytest.fixture(scope="module", params=NMPC_SOLVERS)
def nmpc(request) -> NMPC:
    return NMPC(CFG, VEH, solver=request.param)


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="unknown NMPC solver 'snopt'"):
        NMPC(CFG, VEH, solver="snopt")


def test_converges_from_lateral_offset(nmpc):
    tr = RecedingHorizonTracker(nmpc, CFG, VEH)
    lg = closed_loop(tr, straight_reference(), VEH, CFG.dt, x0=np.array([0.0, 0.3, 0.0, 0.0, 0.0]), max_time=12.0)
    assert abs(lg["lateral"][0]) > 0.29
    assert np.max(np.abs(lg["lateral"][lg["t"] > 8.0])) < 0.02
    # ipopt's cold start from rest, 0.3 m off, needs more than mpc.max_iter = 30 iterations since
    # the lag cost (w_lag, 2026-12-23): the first 3 ticks go to pure pursuit (the designed fallback)
    first = 0.3 if nmpc.name == "ipopt" else 0.0
    assert np.all(lg["source"][lg["t"] > first + 1e-9] == 0)
    assert abs(lg["v"][-1] - 0.6) < 0.02  # and holds the reference speed


def test_bounds_hold_in_every_returned_plan(nmpc):
    with recorded_plans(nmpc) as plans:
        tr = RecedingHorizonTracker(nmpc, CFG, VEH)
        closed_loop(tr, straight_reference(), VEH, CFG.dt, x0=np.array([0.0, -1.0, 0.8, 0.8, 0.69]), max_time=6.0)
    assert_plans_keep_the_bounds(plans, CFG, VEH)


def test_tracks_turns_of_the_synthetic_route():
    """Closed loop over rows and U-turns at the vehicle's near-minimum radius (kinematic plant)."""
    ref = synthetic_route(n_rows=2, row_length=6.0, min_turn_radius=VEH.min_turn_radius)
    tr = RecedingHorizonTracker(NMPC(CFG, VEH, solver="fatrop"), CFG, VEH)
    lg = closed_loop(tr, ref, VEH, CFG.dt)
    assert lg["s"][-1] >= ref.s[-1] - 0.1  # reached the end
    assert np.max(np.abs(lg["lateral"])) < 0.03
    assert tr.stats.failed == 0


def test_turn_tighter_than_the_rover_can_drive_is_driven_through_not_stopped_in(nmpc):
    """A recorded turn can be tighter than the rover's minimum radius (the calibrated field's
    operator recordings reach |κ| 1.5–2.1 1/m in the turns against κ_max = tan δ_max / L = 1.12 1/m).
    The tracker must drive through it with some error, not stop in it: before 2026-12-23 (reference
    preview shrinking with the plan's speed, PROGRESS_FLOOR 0.5, and no lag cost, w_lag = 0)
    standing still was the optimum in such a turn and every solver stopped at s ≈ 5.5 m with
    v = 0 for the rest of the run (either half of the fix alone passes this test; on the calibrated
    field the lag cost is the half that matters: tests/navigators/test_mpc_tracker.py)."""
    radius = 0.7
    assert radius < VEH.min_turn_radius  # 0.894 m: the turn is infeasible for the kinematic plant
    ref = synthetic_route(n_rows=2, row_length=4.0, turn_radius=radius, turn_speed=0.3)
    tr = RecedingHorizonTracker(nmpc, CFG, VEH)
    lg = closed_loop(tr, ref, VEH, CFG.dt, max_time=40.0)
    assert lg["s"][-1] >= ref.s[-1] - 0.1  # reached the end ...
    assert lg["t"][-1] < 25.0  # ... in about the time the reference speed takes (≈ 19 s), not after a stall
    moving = lg["t"] > 2.0
    # it cannot follow the turn (R_min − R = 0.19 m), but stays near it: 10.3 cm at most (2026-12-23)
    assert np.max(np.abs(lg["lateral"])) < 0.15
    assert np.mean(lg["v"][moving] < 0.05) < 0.05  # never stands still for long


def test_forced_exception_falls_back_then_pure_pursuit(monkeypatch, caplog):
    solver = NMPC(CFG, VEH, solver="fatrop")
    cfg = CFG.model_copy(update={"fallback_steps": 2})
    tr = RecedingHorizonTracker(solver, cfg, VEH)
    tr.reset(straight_reference())
    state = np.array([0.0, 0.1, 0.0, 0.5, 0.0])
    assert tr.command(state, 0.1).source == "mpc"
    planned = tr._plan[1].copy()

    def boom(**kw):
        raise RuntimeError("forced failure")

    monkeypatch.setattr(solver, "_S", boom)
    with caplog.at_level(logging.WARNING, logger="optnav.mpc"):
        cmds = [tr.command(state, 0.1) for _ in range(4)]
    assert [c.source for c in cmds] == ["shifted", "shifted", "pure_pursuit", "pure_pursuit"]
    # the replayed inputs are the previous plan's, one step further on each tick
    assert cmds[0].accel == pytest.approx(planned[1, 0]) and cmds[1].accel == pytest.approx(planned[2, 0])
    assert any("forced failure" in r.getMessage() for r in caplog.records)
    assert all(np.isfinite(c.steer) and abs(c.steer) <= VEH.max_steer for c in cmds)


def test_zero_iterations_is_a_failure_not_a_plan():
    cfg = CFG.model_copy(update={"max_iter": 0, "fallback_steps": 0})
    solver = NMPC(cfg, VEH, solver="ipopt")
    tr = RecedingHorizonTracker(solver, cfg, VEH)
    tr.reset(straight_reference())
    cmd = tr.command(np.array([0.0, 0.3, 0.0, 0.5, 0.0]), 0.1)
    assert cmd.source == "pure_pursuit"
    assert tr.stats.failed == 1 and "pure pursuit" in tr.events[0]


def test_infeasible_corridor_falls_back():
    cfg = CFG.model_copy(update={"corridor": True, "fallback_steps": 0})
    solver = NMPC(cfg, VEH, solver="ipopt")
    tr = RecedingHorizonTracker(solver, cfg, VEH)
    tr.reset(straight_reference(half_width=0.2))  # narrower than the chassis
    cmd = tr.command(np.array([0.0, 0.0, 0.0, 0.5, 0.0]), 0.1)
    assert cmd.source == "pure_pursuit"
    assert tr.stats.failed == 1


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_corridor_keeps_bumpers_inside(solver):
    cfg = CFG.model_copy(update={"corridor": True})
    half = 0.485
    tr = RecedingHorizonTracker(NMPC(cfg, VEH, solver=solver), cfg, VEH)
    tr.reset(straight_reference(half_width=half))
    cmd = tr.command(np.array([0.0, 0.0, 0.15, 0.6, 0.0]), 0.1)  # heading for the left boundary
    assert cmd.source == "mpc"
    X = tr._plan[0]
    limit = half - 0.5 * VEH.width - cfg.corridor_margin
    for lever in (VEH.length - VEH.rear_overhang, -VEH.rear_overhang):
        lat = X[1:, 1] + lever * X[1:, 2]  # the constraint's linearization about the reference
        assert np.all(lat <= limit + 1e-4) and np.all(lat >= -limit - 1e-4)


def test_shift_plan_by_one_step_drops_the_first_stage():
    X = np.arange(6 * 5, dtype=float).reshape(6, 5)
    U = np.arange(5 * 2, dtype=float).reshape(5, 2)
    Xs, Us = shift_plan(X, U, 1.0)
    np.testing.assert_array_equal(Xs[:-1], X[1:])
    np.testing.assert_array_equal(Xs[-1], X[-1])
    np.testing.assert_array_equal(Us[:-1], U[1:])
    Xh, _ = shift_plan(X, U, 0.5)
    np.testing.assert_allclose(Xh[0], 0.5 * (X[0] + X[1]))
