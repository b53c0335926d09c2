"""The compiled DWA (``dwa.backend = "numba"``) against the NumPy reference and the JAX planner.

The float64 NumPy reference (:func:`optnav.planners.dwa.reference.reference_evaluate`) is the
oracle: the kernel computes the same float64 quantities in another order, so every candidate's
terms agree to 1e-9. Against the JAX planner (float32) the plans agree to float32 round-off:
the same candidate wherever the best total leads the runner-up by more than float32 noise.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa import cached_dwa, make_dwa
from optnav.planners.dwa.compiled import CompiledDWA
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.reference import reference_evaluate

VEH = VehicleParams()
CONFIGS = {
    "rect": DWAConfig(v_samples=5, steer_samples=9, obstacle_pad=48),
    "circles": DWAConfig(v_samples=4, steer_samples=7, obstacle_pad=48, footprint="circles"),
    "field": DWAConfig(v_samples=3, steer_samples=5, footprint="circles", obstacle_mode="field", field_resolution=0.05,
                       field_extent=(-1.0, 4.0, -2.0, 2.0)),
    # the calibrated scenarios' window (paper-hybrid, paper-vision)
    "paper": DWAConfig(v_samples=11, steer_samples=101, v_max=0.8, obstacle_pad=64),
}


def _scene(rng: np.random.Generator, n_max: int = 40) -> tuple[float, float, tuple[float, float], np.ndarray]:
    """A random (v0, δ0, goal, obstacles): boundary-like points either side and a few anywhere."""
    n = int(rng.integers(0, n_max))
    side = rng.choice([-1.0, 1.0], n)
    pts = np.column_stack([rng.uniform(-1.0, 4.0, n), side * rng.uniform(0.2, 1.5, n)])
    k = n // 5
    pts[:k] = np.column_stack([rng.uniform(-1.0, 4.0, k), rng.uniform(-2.0, 2.0, k)])
    v0 = float(rng.uniform(0.0, VEH.max_speed))
    d0 = float(rng.uniform(-VEH.max_steer, VEH.max_steer))
    return v0, d0, (float(rng.uniform(0.3, 4.0)), float(rng.uniform(-2.0, 2.0))), pts


@pytest.mark.parametrize("name", ["rect", "circles", "field", "paper"])
def test_compiled_scores_match_numpy_reference(name):
    cfg = CONFIGS[name]
    dwa = CompiledDWA(cfg, VEH)
    rng = np.random.default_rng(7)
    checked = admissible_seen = 0
    for _ in range(12 if name == "paper" else 40):
        v0, d0, g, pts = _scene(rng)
        ref = reference_evaluate(cfg, VEH, v0, d0, g, pts)
        out = dwa.evaluate(v0, d0, g, pts)
        for key in ("v", "steer", "omega"):
            np.testing.assert_allclose(out[key], ref[key], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(out["admissible"], ref["admissible"])
        for key in ("clearance", "free_dist"):
            fin = np.isfinite(ref[key])
            np.testing.assert_array_equal(np.isfinite(out[key]), fin)
            np.testing.assert_allclose(out[key][fin], ref[key][fin], rtol=0, atol=1e-9)
        adm = ref["admissible"]
        assert int(out["n_admissible"]) == int(adm.sum())
        if adm.any():
            admissible_seen += 1
            for term in ("heading", "clearance", "velocity"):
                np.testing.assert_allclose(out[f"term_{term}"][adm], ref[f"term_{term}"][adm], rtol=0, atol=1e-7)
            np.testing.assert_allclose(out["total"][adm], ref["total"][adm], rtol=0, atol=1e-7)
            assert np.all(np.isneginf(out["total"][~adm]))
            top = np.sort(ref["total"][adm])[::-1]
            if len(top) == 1 or top[0] - top[1] > 1e-6:
                assert int(out["best"]) == int(ref["best"])
        checked += 1
    assert checked and admissible_seen > checked // 2


def test_compiled_plans_agree_with_jax_planner():
    """The same chosen candidate as the JAX planner on random boundary scenes wherever the best total
    leads the runner-up by more than float32 noise (1e-4), and then the same command to float32 precision."""
    cfg = CONFIGS["paper"]
    jax_dwa = make_dwa(cfg.model_copy(update={"backend": "jax"}), VEH)
    nb = make_dwa(cfg, VEH)
    assert type(nb) is CompiledDWA and type(jax_dwa).__name__ == "DWA"
    rng = np.random.default_rng(11)
    same = decided = 0
    for _ in range(60):
        v0, d0, g, pts = _scene(rng, n_max=64)
        a, b = jax_dwa.plan(v0, d0, g, pts), nb.plan(v0, d0, g, pts)
        assert a.ok == b.ok and a.n_admissible == b.n_admissible
        if not b.ok:
            assert (a.v, a.steer) == pytest.approx((b.v, b.steer), abs=1e-6)
            continue
        total = nb.evaluate(v0, d0, g, pts)["total"]
        top = np.sort(total[np.isfinite(total)])[::-1]
        if len(top) > 1 and top[0] - top[1] <= 1e-4:
            continue  # a near tie: float32 may pick either
        decided += 1
        same += a.index == b.index
        assert a.index == b.index, (a, b)
        assert (a.v, a.omega, a.steer) == pytest.approx((b.v, b.omega, b.steer), abs=2e-6)
        assert a.clearance == pytest.approx(b.clearance, abs=2e-5) or a.clearance == b.clearance == np.inf
    assert decided >= 40 and same == decided


def test_no_admissible_candidate_brakes_as_the_jax_planner_does():
    cfg = DWAConfig(v_samples=5, steer_samples=5, obstacle_pad=8, ignore_inside=False)  # a point inside the chassis
    a = make_dwa(cfg.model_copy(update={"backend": "jax"}), VEH).plan(1.0, 0.1, (3.0, 0.0), [[0.3, 0.0]])
    b = CompiledDWA(cfg, VEH).plan(1.0, 0.1, (3.0, 0.0), [[0.3, 0.0]])
    assert not b.ok and b.index == -1 and b.n_admissible == 0 and "no admissible" in b.reason
    assert (a.v, a.steer, a.omega, a.ok) == (b.v, b.steer, b.omega, b.ok)
    assert b.v == pytest.approx(1.0 - VEH.max_decel * 0.2)
    rest = CompiledDWA(cfg, VEH).plan(0.0, 0.0, (3.0, 0.0), [[0.3, 0.0]])
    assert rest.ok and rest.v == 0.0  # standing still is always admissible


def test_obstacle_input_checks_and_mask():
    cfg = CONFIGS["rect"]
    dwa = CompiledDWA(cfg, VEH)
    with pytest.raises(ValueError, match="exceed dwa.obstacle_pad = 48"):
        dwa.plan(0.5, 0.0, (2.0, 0.0), np.ones((49, 2)))
    with pytest.raises(ValueError, match="obstacle mask has 2 entries for 3 points"):
        dwa.plan(0.5, 0.0, (2.0, 0.0), np.ones((3, 2)), mask=[True, False])
    with pytest.raises(ValueError, match="goal must be finite"):
        dwa.plan(0.5, 0.0, (np.nan, 0.0), None)
    # masked-out and non-finite rows are ignored: the plan is the one without them
    pts = np.array([[1.0, 0.5], [0.9, 0.0], [np.nan, 1.0]])
    with_mask = dwa.evaluate(0.5, 0.0, (2.0, 0.3), pts, mask=[True, False, True])
    alone = dwa.evaluate(0.5, 0.0, (2.0, 0.3), pts[:1])
    np.testing.assert_array_equal(with_mask["total"], alone["total"])
    blocked = dwa.evaluate(0.5, 0.0, (2.0, 0.3), pts[:2])
    assert not np.array_equal(blocked["total"], alone["total"])  # the masked point matters when kept


def test_backend_is_selectable_and_cached_per_config():
    assert DWAConfig().backend == "numba"
    cfg = CONFIGS["rect"]
    assert cached_dwa(cfg, VEH) is cached_dwa(cfg, VEH)
    assert type(cached_dwa(cfg, VEH)) is CompiledDWA
    assert type(cached_dwa(cfg.model_copy(update={"backend": "jax"}), VEH)).__name__ == "DWA"
    from optnav.config import ConfigError, validate

    with pytest.raises(ConfigError, match="backend"):
        validate(DWAConfig, {"backend": "torch"}, "dwa")


def test_compiled_planner_imports_no_jax():
    code = ("import sys; from optnav.planners.dwa import make_dwa, DWAConfig; from optnav.models.vehicle import VehicleParams; "
            "p = make_dwa(DWAConfig(v_samples=3, steer_samples=5), VehicleParams()).plan(0.5, 0.0, (2.0, 0.0), [[1.0, 0.6]]); "
            "assert p.ok; print('jax' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
