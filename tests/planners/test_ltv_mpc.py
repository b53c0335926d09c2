"""LTV-MPC on OSQP: linearization vs finite differences, convergence, bounds, fallback."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.bench.mpc import closed_loop
from optnav.models.bicycle import extended_rhs, rk4_step
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.ltv import LTVMPC, _pattern
from optnav.planners.mpc.receding_horizon import RecedingHorizonTracker
from mpc_cases import CFG, assert_plans_keep_the_bounds, recorded_plans, straight_reference

VEH = VehicleParams()


@pytest.fixture(scope="module")
def ltv() -> LTVMPC:
    return LTVMPC(CFG, VEH)


def fd_jacobians(x: np.ndarray, u: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    f = lambda xx, uu: rk4_step(extended_rhs, xx, uu, CFG.dt, VEH.wheelbase)  # noqa: E731
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(5)])
    B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(2)])
    return A, B


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-20, 20), st.floats(-20, 20), st.floats(-np.pi, np.pi), st.floats(0.0, 1.2), st.floats(-0.6, 0.6),
    st.floats(-2.0, 1.0), st.floats(-1.5, 1.5),
)
def test_linearization_matches_finite_differences(ltv, x, y, th, v, d, a, dd):
    n = ltv.horizon
    xbar = np.tile([x, y, th, v, d], (n, 1))
    ubar = np.tile([a, dd], (n, 1))
    F, A, B = ltv.linearize(xbar, ubar)
    A_fd, B_fd = fd_jacobians(xbar[0], ubar[0])
    np.testing.assert_allclose(F[0], rk4_step(extended_rhs, xbar[0], ubar[0], CFG.dt, VEH.wheelbase), atol=1e-12)
    np.testing.assert_allclose(A[0], A_fd, atol=1e-6)
    np.testing.assert_allclose(B[0], B_fd, atol=1e-6)
    np.testing.assert_allclose(A[-1], A[0], atol=1e-12)  # every stage of the mapped call


def test_stages_are_linearized_independently(ltv):
    rng = np.random.default_rng(3)
    xbar = np.column_stack([rng.normal(size=(30, 3)), rng.uniform(0, 1, 30), rng.uniform(-0.5, 0.5, 30)])
    ubar = rng.normal(size=(30, 2))
    _, A, B = ltv.linearize(xbar, ubar)
    for k in (0, 7, 29):
        A_fd, B_fd = fd_jacobians(xbar[k], ubar[k])
        np.testing.assert_allclose(A[k], A_fd, atol=1e-6)
        np.testing.assert_allclose(B[k], B_fd, atol=1e-6)


def test_sparsity_pattern_permutation_maps_values():
    rng = np.random.default_rng(0)
    rows = np.array([0, 2, 1, 3, 0])
    cols = np.array([0, 0, 1, 2, 3])
    M, perm = _pattern(rows, cols, (4, 4))
    vals = rng.normal(size=5)
    M.data = vals[perm]
    dense = np.zeros((4, 4))
    dense[rows, cols] = vals
    np.testing.assert_array_equal(M.toarray(), dense)
    with pytest.raises(AssertionError):
        _pattern(np.array([0, 0]), np.array([1, 1]), (2, 2))


def test_converges_from_lateral_offset(ltv):
    ref = straight_reference()
    tr = RecedingHorizonTracker(ltv, CFG, VEH)
    lg = closed_loop(tr, ref, VEH, CFG.dt, x0=np.array([0.0, 0.3, 0.0, 0.0, 0.0]), max_time=15.0)
    late = lg["t"] > 10.0
    assert np.max(np.abs(lg["lateral"][late])) < 0.02
    assert abs(lg["lateral"][0]) > 0.29
    assert np.all(lg["source"] == 0)  # every tick solved


def test_bounds_hold_in_every_returned_plan(ltv):
    ref = straight_reference()
    with recorded_plans(ltv) as plans:
        tr = RecedingHorizonTracker(ltv, CFG, VEH)
        closed_loop(tr, ref, VEH, CFG.dt, x0=np.array([0.0, -1.0, 0.8, 0.8, 0.69]), max_time=8.0)
    assert_plans_keep_the_bounds(plans, CFG, VEH)


def test_forced_solver_failure_falls_back_and_logs(ltv, monkeypatch, caplog):
    ref = straight_reference()
    cfg = CFG.model_copy(update={"fallback_steps": 3})
    tr = RecedingHorizonTracker(ltv, cfg, VEH)
    tr.reset(ref)
    state = np.array([0.0, 0.1, 0.0, 0.5, 0.0])
    first = tr.command(state, 0.1)
    assert first.source == "mpc"

    def boom(*a, **k):
        raise RuntimeError("forced failure")

    monkeypatch.setattr(ltv._prob, "solve", boom)
    with caplog.at_level(logging.WARNING, logger="optnav.mpc"):
        sources = [tr.command(state, 0.1).source for _ in range(6)]
    assert sources[:3] == ["shifted"] * 3
    assert sources[3:] == ["pure_pursuit"] * 3
    assert tr.stats.failed == 6 and tr.stats.shifted == 3 and tr.stats.pure_pursuit == 3
    assert any("forced failure" in r.getMessage() and "shifted" in r.getMessage() for r in caplog.records)
    assert any("pure pursuit" in r.getMessage() for r in caplog.records)
    assert any("pure pursuit" in e for e in tr.events)


def test_infeasible_corridor_triggers_fallback():
    cfg = CFG.model_copy(update={"corridor": True, "fallback_steps": 0})
    solver = LTVMPC(cfg, VEH)
    ref = straight_reference(half_width=0.2)  # narrower than the 0.6 m chassis: infeasible
    tr = RecedingHorizonTracker(solver, cfg, VEH)
    tr.reset(ref)
    cmd = tr.command(np.array([0.0, 0.0, 0.0, 0.5, 0.0]), 0.1)
    assert cmd.source == "pure_pursuit"
    assert "infeasible" in tr.events[0]
    assert np.isfinite(cmd.steer) and np.isfinite(cmd.speed)


def test_corridor_keeps_footprint_inside():
    cfg = CFG.model_copy(update={"corridor": True})
    solver = LTVMPC(cfg, VEH)
    half = 0.485
    ref = straight_reference(half_width=half)
    tr = RecedingHorizonTracker(solver, cfg, VEH)
    tr.reset(ref)
    # start off-centre, pointing toward the left boundary
    cmd = tr.command(np.array([0.0, 0.0, 0.15, 0.6, 0.0]), 0.1)
    assert cmd.source == "mpc"
    X = tr._plan[0]
    limit = half - 0.5 * VEH.width - cfg.corridor_margin
    front = X[:, 1] + (VEH.length - VEH.rear_overhang) * X[:, 2]
    rear = X[:, 1] - VEH.rear_overhang * X[:, 2]
    assert np.all(front[1:] <= limit + 2e-2) and np.all(rear[1:] <= limit + 2e-2)


def test_state_outside_bounds_is_recovered_not_infeasible(ltv):
    """Measured 1.1 m/s above the 0.8 m/s cap: the bound is widened to what braking can reach."""
    tr = RecedingHorizonTracker(ltv, CFG, VEH)
    tr.reset(straight_reference())
    cmd = tr.command(np.array([0.0, 0.0, 0.0, 1.1, 0.0]), 0.1)
    assert cmd.source == "mpc"
    X, U = tr._plan
    assert U[0, 0] == pytest.approx(-VEH.max_decel, abs=0.05)  # full braking first (to OSQP accuracy)
    lo, hi = ltv.bounds.state_bounds(X[0], CFG.horizon, CFG.dt)
    assert np.all(X[1:, 3] <= hi[:, 0] + 1e-6)
    assert hi[0, 0] == pytest.approx(1.1 - VEH.max_decel * CFG.dt) and hi[-1, 0] == pytest.approx(CFG.v_max)


def test_late_solve_counts_as_failure(ltv):
    cfg = CFG.model_copy(update={"enforce_time_budget": True, "time_budget": 1e-9, "fallback_steps": 2})
    tr = RecedingHorizonTracker(ltv, cfg, VEH)
    tr.reset(straight_reference())
    src = [tr.command(np.array([0.0, 0.05, 0.0, 0.5, 0.0]), 0.1).source for _ in range(3)]
    assert src == ["pure_pursuit"] * 3  # never a plan in time: straight to pure pursuit
    assert tr.stats.late == 3 and "late" in tr.events[0]


def test_rti_gn_linearizes_about_the_plan_and_converges():
    rti = LTVMPC(CFG, VEH, linearize_about="plan")
    assert rti.name == "rti_gn"
    tr = RecedingHorizonTracker(rti, CFG, VEH)
    lg = closed_loop(tr, straight_reference(), VEH, CFG.dt, x0=np.array([0.0, 0.3, 0.2, 0.0, 0.0]), max_time=12.0)
    assert np.max(np.abs(lg["lateral"][lg["t"] > 8.0])) < 0.02
    assert np.all(lg["source"] == 0)
    with pytest.raises(ValueError, match="linearize_about"):
        LTVMPC(CFG, VEH, linearize_about="nowhere")


def test_unconverged_osqp_status_goes_through_the_logged_fallback(monkeypatch, caplog):
    """An iteration-capped OSQP iterate ("maximum iterations reached") is not a plan, however
    small its residual: the tracker must replay the shifted plan and log it, never steer with
    it silently."""
    from types import SimpleNamespace

    ltv = LTVMPC(CFG, VEH)
    tr = RecedingHorizonTracker(ltv, CFG, VEH)
    tr.reset(straight_reference())
    state = np.array([0.0, 0.3, 0.0, 0.5, 0.0])
    assert tr.command(state, 0.1).source == "mpc"
    real = ltv._prob.solve

    def capped(**kw):  # the converged iterate, reported as OSQP does when max_iter stops it
        r = real(**kw)
        info = SimpleNamespace(status="maximum iterations reached", status_val=7, prim_res=0.1 * r.info.prim_res,
                               iter=r.info.iter)
        return SimpleNamespace(x=r.x, info=info)

    monkeypatch.setattr(ltv._prob, "solve", capped)
    with caplog.at_level(logging.WARNING, logger="optnav.mpc"):
        cmd = tr.command(state, 0.1)
    assert cmd.source == "shifted" and tr.stats.failed == 1
    assert any("maximum iterations" in r.getMessage() and "shifted" in r.getMessage() for r in caplog.records)


def test_iteration_capped_solve_is_not_a_success():
    ltv = LTVMPC(CFG.model_copy(update={"osqp_max_iter": 5}), VEH)
    tr = RecedingHorizonTracker(ltv, CFG, VEH)
    tr.reset(straight_reference())
    sol = ltv.solve(np.array([0.0, 0.3, 0.0, 0.5, 0.0]), np.zeros(2), tr._reference_horizon(0.0, 0.0, 0.5)[0], None, None)
    assert sol.status == "maximum iterations reached" and not sol.success
