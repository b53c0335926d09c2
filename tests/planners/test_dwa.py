"""DWA (JAX) against its NumPy reference, and its physical invariants."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from optnav.config import ConfigError, validate
from optnav.models.bicycle import rollout
from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa.clearance import distance_field, field_shape, footprint_distance
from optnav.planners.dwa.planner import DWA, arc_at, steer_from_omega
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.reference import arc_pose as reference_arc
from optnav.planners.dwa.reference import reference_evaluate

VEH = VehicleParams()
SMALL = DWAConfig(v_samples=4, steer_samples=7, obstacle_pad=32)
CIRCLES = SMALL.model_copy(update={"footprint": "circles"})
FIELD = DWAConfig(v_samples=3, steer_samples=5, footprint="circles", obstacle_mode="field", field_resolution=0.05,
                  field_extent=(-1.0, 4.0, -2.0, 2.0))
PLANNERS = {name: DWA(cfg, VEH) for name, cfg in (("rect", SMALL), ("circles", CIRCLES), ("field", FIELD))}
PROP = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])  # the same examples every run

coord = st.floats(-1.0, 4.0, allow_nan=False, width=32)
lat = st.floats(-2.0, 2.0, allow_nan=False, width=32)
points = st.lists(st.tuples(coord, lat), min_size=0, max_size=30)
speed = st.floats(0.0, VEH.max_speed, allow_nan=False)
steer = st.floats(-VEH.max_steer, VEH.max_steer, allow_nan=False)
goal = st.tuples(st.floats(0.3, 4.0, allow_nan=False), st.floats(-2.0, 2.0, allow_nan=False))


def _compare(name: str, v0: float, d0: float, g: tuple[float, float], pts: list[tuple[float, float]]) -> None:
    dwa = PLANNERS[name]
    # bilinear lookups at float32 grid coordinates (u ~ 100 cells) lose ~1e-7 m; normalised over a
    # clearance span of a few mm that is ~1e-5, so the field mode is held to 1e-4
    tol = 1e-4 if name == "field" else 1e-5
    obs = np.array(pts, dtype=np.float32).reshape(-1, 2)
    ref = reference_evaluate(dwa.cfg, VEH, v0, d0, g, obs.astype(np.float64))
    out = {k: np.asarray(v) for k, v in dwa.evaluate(v0, d0, g, obs).items()}
    # a collision decision right at the safety margin may flip between float32 and float64
    near = np.abs(ref["clearance"] - dwa.cfg.safety_margin) < 1e-4
    assume(not near.any())
    shape = "circles" if dwa.cfg.obstacle_mode == "field" else dwa.cfg.footprint
    dist0 = footprint_distance(obs, dwa.footprint, shape, xp=np)
    assume(not (np.abs(dist0 - dwa.cfg.safety_margin) < 1e-4).any())
    np.testing.assert_allclose(out["v"], ref["v"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out["steer"], ref["steer"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out["omega"], ref["omega"], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(out["admissible"], ref["admissible"])
    fin = np.isfinite(ref["clearance"])
    np.testing.assert_array_equal(np.isfinite(out["clearance"]), fin)
    np.testing.assert_allclose(out["clearance"][fin], ref["clearance"][fin], rtol=tol, atol=2e-6)
    adm = ref["admissible"]
    if not adm.any():
        assert int(out["n_admissible"]) == 0
        return
    # min-max normalisation divides by the term's span over the admissible set, amplifying
    # float32 rounding by scale/span: compare the normalised terms (and totals) where the span
    # is at least 5 % of the term's scale (≤ 20× amplification), or exactly zero
    scales = {"heading": math.pi, "clearance": dwa.cfg.critics.clearance.cap, "velocity": VEH.max_speed}
    conditioned = True
    for term, scale in scales.items():
        t_jax, raw = out[f"term_{term}"], ref[f"raw_{term}"][adm]
        assert np.all((t_jax[adm] >= -1e-6) & (t_jax[adm] <= 1 + 1e-6))
        span = float(raw.max() - raw.min())
        if span > 0.05 * scale:
            np.testing.assert_allclose(t_jax[adm], ref[f"term_{term}"][adm], rtol=tol, atol=tol)
        elif span > 0:
            conditioned = False
    if conditioned:
        # total = Σ w·term, each term within tol + tol·|term| ≤ 2 tol: the total is held to what those allow
        wsum = sum(getattr(dwa.cfg.critics, term).weight for term in scales)
        np.testing.assert_allclose(out["total"][adm], ref["total"][adm], rtol=0, atol=2 * wsum * tol)
        top = np.sort(ref["total"][adm])[::-1]
        if len(top) == 1 or top[0] - top[1] > 1e-4:
            assert int(out["best"]) == int(ref["best"])


@PROP
@given(speed, steer, goal, points)
def test_jax_scores_match_numpy_reference_rectangle(v0, d0, g, pts):
    _compare("rect", v0, d0, g, pts)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(speed, steer, goal, points)
def test_jax_scores_match_numpy_reference_circles(v0, d0, g, pts):
    _compare("circles", v0, d0, g, pts)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(speed, steer, goal, points)
def test_jax_scores_match_numpy_reference_distance_field(v0, d0, g, pts):
    _compare("field", v0, d0, g, pts)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.05, 1.2), steer, st.floats(0.1, 2.0))
def test_closed_form_arc_matches_bicycle_rollout(v, d, t):
    n = 200
    traj = rollout(np.zeros(3), np.tile([v, d], (n, 1)), t / n, VEH.wheelbase)
    x, y, th = (float(a) for a in arc_at(jnp.float32(v) * jnp.float32(t), jnp.float32(math.tan(d) / VEH.wheelbase)))
    np.testing.assert_allclose(reference_arc(v * t, math.tan(d) / VEH.wheelbase), traj[-1], atol=1e-6)
    np.testing.assert_allclose([x, y, th], traj[-1], atol=1e-5)


@pytest.mark.parametrize("gy, sign", [(1.5, 1.0), (-1.5, -1.0)])
def test_heading_critic_prefers_goal_direction(gy, sign):
    dwa = DWA(DWAConfig(v_samples=5, steer_samples=41, obstacle_pad=8), VEH)
    out = {k: np.asarray(v) for k, v in dwa.evaluate(0.6, 0.0, (2.0, gy), None).items()}
    h = out["term_heading"]
    # at every speed the heading term grows monotonically toward the goal side
    s = out["steer"].reshape(5, 41)
    for row_h, row_s in zip(h.reshape(5, 41), s):
        order = np.argsort(sign * row_s)
        assert np.all(np.diff(row_h[order]) >= -1e-6)
    plan = dwa.plan(0.6, 0.0, (2.0, gy), None)
    assert plan.ok and np.sign(plan.steer) == sign and abs(plan.steer) > math.radians(10)
    ahead = dwa.plan(0.6, 0.0, (3.0, 0.0), None)
    assert abs(ahead.steer) < math.radians(2.0) and ahead.v == pytest.approx(min(0.6 + VEH.max_accel * 0.2, VEH.max_speed), rel=1e-5)


def test_wall_ahead_makes_fast_candidates_inadmissible():
    dwa = DWA(DWAConfig(v_samples=13, steer_samples=9, obstacle_pad=64), VEH)
    # front bumper at 0.875 m, wall at 1.15 m: ~0.2 m of free arc, so only v ≤ √(2·2·0.2) ≈ 0.89 m/s can stop
    wall = np.stack([np.full(61, 1.15), np.linspace(-1.5, 1.5, 61)], axis=1)
    v0 = 1.0
    free = {k: np.asarray(v) for k, v in dwa.evaluate(v0, 0.0, (3.0, 0.0), None).items()}
    assert free["admissible"].all()
    out = {k: np.asarray(v) for k, v in dwa.evaluate(v0, 0.0, (3.0, 0.0), wall).items()}
    v, adm, dist = out["v"], out["admissible"], out["free_dist"]
    assert np.all(v[adm] ** 2 <= 2 * VEH.max_decel * dist[adm] + 1e-6)  # Fox: can stop in time
    assert (v > 0.9).sum() > 20 and not adm[v > 0.9].any()
    assert adm[v < 0.85].any()
    plan = dwa.plan(v0, 0.0, (3.0, 0.0), wall)
    assert plan.ok and plan.v < 0.9


def test_obstacle_in_footprint_stops_safely():
    dwa = DWA(DWAConfig(v_samples=5, steer_samples=5, obstacle_pad=8, ignore_inside=False), VEH)
    plan = dwa.plan(1.0, 0.0, (3.0, 0.0), [[0.3, 0.0]])
    assert not plan.ok and "no admissible" in plan.reason and plan.v == pytest.approx(1.0 - VEH.max_decel * 0.2)
    rest = dwa.plan(0.0, 0.0, (3.0, 0.0), [[0.3, 0.0]])
    assert rest.ok and rest.v == 0.0  # standing still is always admissible


def test_obstacles_already_touching_the_footprint_are_ignored():
    dwa = DWA(DWAConfig(v_samples=5, steer_samples=5, obstacle_pad=8), VEH)
    touching = [[0.6, 0.32], [0.3, 0.0]]  # inside / within the margin of the chassis at the start
    plan = dwa.plan(0.5, 0.0, (3.0, 0.0), touching)
    assert plan.ok and plan.v > 0.5
    ahead = dwa.plan(0.5, 0.0, (3.0, 0.0), touching + [[1.1, 0.0]])  # a new obstacle ahead still counts
    assert not ahead.ok or ahead.v < plan.v


@settings(max_examples=30, deadline=None)
@given(speed, st.floats(-1.0, 1.0), goal)
def test_chosen_command_respects_ackermann_and_rate_limits(v0, d0, g):
    dwa = PLANNERS["rect"]
    out = {k: np.asarray(v) for k, v in dwa.evaluate(v0, d0, g, None).items()}
    v, om, s = out["v"], out["omega"], out["steer"]
    I = dwa.cfg.interval
    assert np.all(np.abs(om) <= v * math.tan(VEH.max_steer) / VEH.wheelbase * (1 + 1e-5) + 1e-7)
    assert np.all(np.abs(s) <= VEH.max_steer + 1e-6)
    d_ref = min(max(d0, -VEH.max_steer), VEH.max_steer)
    assert np.all(np.abs(s - d_ref) <= VEH.max_steer_rate * I + 1e-5)
    assert np.all((v >= max(v0 - VEH.max_decel * I, 0) - 1e-5) & (v <= min(v0 + VEH.max_accel * I, VEH.max_speed) + 1e-5))
    plan = dwa.plan(v0, d0, g, None)
    assert abs(plan.omega) <= plan.v * math.tan(VEH.max_steer) / VEH.wheelbase * (1 + 1e-5) + 1e-7
    assert abs(plan.steer - d_ref) <= VEH.max_steer_rate * I + 1e-5
    if plan.v > 1e-3:
        assert steer_from_omega(plan.v, plan.omega, VEH.wheelbase) == pytest.approx(plan.steer, abs=1e-5)


def test_jit_compiles_once_for_any_obstacle_count_up_to_pad():
    dwa = DWA(DWAConfig(v_samples=4, steer_samples=9, obstacle_pad=64), VEH)
    rng = np.random.default_rng(3)
    for m in (0, 1, 17, 40, 64):
        dwa.plan(0.5, 0.0, (2.0, 0.0), rng.uniform(-1, 3, size=(m, 2)))
    dwa.plan(0.7, 0.1, (2.0, 0.5), rng.uniform(-1, 3, size=(10, 2)), mask=rng.random(10) > 0.5)
    assert dwa.trace_count == {"evaluate": 0, "plan": 1}
    dwa.evaluate(0.5, 0.0, (2.0, 0.0), rng.uniform(-1, 3, size=(5, 2)))
    dwa.evaluate(0.5, 0.0, (2.0, 0.0), rng.uniform(-1, 3, size=(50, 2)))
    assert dwa.trace_count == {"evaluate": 1, "plan": 1}
    with pytest.raises(ValueError, match="obstacle_pad = 64"):
        dwa.plan(0.5, 0.0, (2.0, 0.0), np.zeros((65, 2)))


def test_mask_and_padding_ignore_unused_points():
    dwa = DWA(DWAConfig(v_samples=4, steer_samples=9, obstacle_pad=16), VEH)
    keep = np.array([[1.5, 0.45], [1.8, -0.5]])
    junk = np.array([[0.5, 0.0], [1.0, 0.1]])  # would block everything if used
    a = np.asarray(dwa.evaluate(0.5, 0.0, (2, 0), keep)["total"])
    b = np.asarray(dwa.evaluate(0.5, 0.0, (2, 0), np.vstack([keep, junk]), mask=[True, True, False, False])["total"])
    np.testing.assert_array_equal(a, b)


def test_distance_field_is_within_half_a_cell_diagonal_of_exact():
    rng = np.random.default_rng(1)
    pts = rng.uniform([-1, -2], [4, 2], size=(40, 2))
    grid = distance_field(pts, FIELD)
    h, w = field_shape(FIELD)
    assert grid.shape == (h, w)
    x0, _, y0, _ = FIELD.field_extent
    r = FIELD.field_resolution
    ys, xs = np.mgrid[0:h, 0:w]
    nodes = np.stack([x0 + xs * r, y0 + ys * r], axis=-1)
    exact = np.min(np.linalg.norm(nodes[:, :, None, :] - pts[None, None], axis=-1), axis=-1)
    assert np.max(np.abs(grid - exact)) <= r * math.sqrt(2) / 2 + 1e-6


def test_config_rejects_bad_values_with_one_line():
    with pytest.raises(ConfigError, match="dwa.v_samples"):
        validate(DWAConfig, {"v_samples": 0}, prefix="dwa")
    with pytest.raises(ConfigError, match="footprint"):
        validate(DWAConfig, {"obstacle_mode": "field"}, prefix="dwa")
    assert DWAConfig().with_samples(2000).n_candidates == 2000
    assert DWAConfig().with_samples(20000).n_candidates == 20000


def test_each_critic_reads_its_own_section():
    from optnav.planners.dwa.config import DWACriticsConfig
    from optnav.planners.dwa.critics import CRITICS

    assert list(CRITICS) == list(DWACriticsConfig.model_fields)
    cfg = validate(DWAConfig, {"v_samples": 4, "steer_samples": 9, "obstacle_pad": 8,
                               "critics": {"heading": {"weight": 1.5}, "clearance": {"weight": 0.0, "cap": 0.3},
                                           "velocity": {"weight": 0.7}}}, prefix="dwa")
    out = {k: np.asarray(v) for k, v in DWA(cfg, VEH).evaluate(0.5, 0.1, (2.0, 0.4), [[1.5, 0.45]]).items()}
    adm = out["admissible"]
    np.testing.assert_allclose(out["total"][adm], 1.5 * out["term_heading"][adm] + 0.7 * out["term_velocity"][adm], rtol=1e-6)
    ref = reference_evaluate(cfg, VEH, 0.5, 0.1, (2.0, 0.4), np.array([[1.5, 0.45]]))
    assert ref["raw_clearance"].max() <= 0.3  # the clearance critic's own cap
    with pytest.raises(ConfigError, match="dwa.critics.heading.weight"):
        validate(DWAConfig, {"critics": {"heading": {"weight": -1.0}}}, prefix="dwa")
    with pytest.raises(ConfigError, match="dwa.heading_weight"):
        validate(DWAConfig, {"heading_weight": 2.0}, prefix="dwa")


def test_dwa_step_holds_its_plan_for_one_control_interval():
    """The navigators' DWA plans at dwa.interval (the camera period), not every 50 ms tick:
    a goal that moves inside the interval changes nothing until the interval has passed."""
    from optnav.navigators.common import DWAStep
    from optnav.scenario import load_scenario

    from kind_hardware import KIND_HARDWARE

    sc = load_scenario("paper-vision", ["dwa.interval=0.2", *KIND_HARDWARE])  # a steering rate that turns within one interval
    step = DWAStep(sc)
    none = np.zeros((0, 2))
    left, right = np.array([2.0, 0.6]), np.array([2.0, -0.6])
    p0, i0 = step(0.5, left, none, t=0.0)
    p1, i1 = step(0.5, right, none, t=0.15)  # inside the interval: the held plan
    p2, i2 = step(0.5, right, none, t=0.2)   # the interval has passed: a new plan toward the right
    assert i0["dwa_replanned"] == 1.0 and i1["dwa_replanned"] == 0.0 and i2["dwa_replanned"] == 1.0
    assert p1 is p0 and p0.steer > 0.0 and p2.steer < 0.0
    step.release()
    p3, i3 = step(0.5, left, none, t=0.25)  # released: plans at once
    assert i3["dwa_replanned"] == 1.0 and p3.steer > 0.0
    # without a time the planner runs on every call (library use)
    assert step(0.5, right, none)[1]["dwa_replanned"] == 1.0
