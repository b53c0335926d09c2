"""``perception.error_model_scale`` s: the error model's offset / heading draws and no-path rate
times s; s = 0 is exactly the oracle, and the perceived lane's spread scales with s (once)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from optnav.perception.config import PerceptionConfig
from optnav.perception.modes.error_model import ErrorModelPerception, ErrorProcess, load_model, model_statistics
from optnav.perception.modes.oracle import OraclePerception


def _masks(n: int = 40):
    """Ground-truth masks of straight paths, 0.8 m wide, centred and turned a little differently each frame."""
    cam = OraclePerception().to_path.model
    xy, hit = cam.ground_grid()
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        y0, a = rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)
        out.append(hit & (np.abs(xy[..., 1] - y0 - a * xy[..., 0]) < 0.4) & (xy[..., 0] > 0))
    return out


def _perceive(scale: float, masks, seed: int = 5):
    per = ErrorModelPerception(cfg=PerceptionConfig(mode="error-model", error_model_scale=scale), seed=seed)
    return [per.process(SimpleNamespace(t=0.2 * k, mask=m)) for k, m in enumerate(masks)]


def test_scale_zero_is_exactly_the_oracle():
    masks = _masks()
    oracle = OraclePerception(seed=5)
    truth = [oracle.process_mask(m) for m in masks]
    got = _perceive(0.0, masks)
    assert all(r.ok for r in truth)
    for a, b in zip(got, truth):
        assert a.ok == b.ok
        for key in ("goal_xy", "centerline", "obstacles"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        assert (a.n_obstacles, a.lateral_offset, a.heading_error, a.width) == (b.n_obstacles, b.lateral_offset, b.heading_error, b.width)
    # the default (s = 1) does move the lane: the test above compares something
    moved = _perceive(1.0, masks)
    assert max(abs(a.lateral_offset - b.lateral_offset) for a, b in zip(moved, truth) if a.ok) > 0.05


def test_scale_zero_never_reports_no_path():
    proc = ErrorProcess(load_model(), tau=1.6, no_path_tau=1.6, seed=1, scale=0.0)
    out = np.array([proc.step(0.2 * k) for k in range(5000)])
    assert not out[:, 2].any() and not out[:, :2].any()


def test_the_draws_are_the_fitted_ones_times_s():
    params = load_model()
    default = ErrorProcess(params, 1.6, 1.6, seed=2)  # no scale given: the fitted network (s = 1)
    procs = {s: ErrorProcess(params, 1.6, 1.6, seed=2, scale=s) for s in (1.0, 0.3)}
    draws = {s: np.array([p.step(0.2 * k)[:2] for k in range(2000)]) for s, p in procs.items()}
    assert np.allclose(draws[0.3], 0.3 * draws[1.0], rtol=1e-12, atol=0.0)
    assert np.array_equal(np.array([default.step(0.2 * k)[:2] for k in range(2000)]), draws[1.0])


def test_perceived_offset_spread_scales_with_s():
    """Through the perception (the lane the planner gets): the residual against the oracle's lane,
    offset read at the pivot (where the model's offsets were measured), heading exact."""
    masks = _masks(60)
    truth = [OraclePerception().process_mask(m) for m in masks]
    pivot = float(load_model()["pivot_x_m"])

    def at_pivot(r):
        return r.lateral_offset + pivot * math.tan(r.heading_error)

    def residuals(scale):
        res = _perceive(scale, masks)
        return {i: (at_pivot(r) - at_pivot(truth[i]), r.heading_error - truth[i].heading_error) for i, r in enumerate(res) if r.ok}

    r1, r2, r4 = residuals(0.1), residuals(0.2), residuals(0.4)
    common = sorted(set(r1) & set(r2) & set(r4))
    assert len(common) > 30
    e1, e2, e4 = (np.array([d[i] for i in common]) for d in (r1, r2, r4))
    assert e1[:, 0].std() > 0.01 and e1[:, 1].std() > math.radians(0.5)
    # ignored → ratio 1, applied twice → 4 (s²); small angles, so the offset at the pivot is ~linear
    assert e2[:, 0].std() / e1[:, 0].std() == pytest.approx(2.0, rel=0.05)
    assert e4[:, 0].std() / e1[:, 0].std() == pytest.approx(4.0, rel=0.1)
    assert e2[:, 1].std() / e1[:, 1].std() == pytest.approx(2.0, rel=1e-6)
    assert e4[:, 1].std() / e1[:, 1].std() == pytest.approx(4.0, rel=1e-6)


def test_no_path_rate_scales_with_s():
    params = load_model()
    p = params["no_path_rate"]
    st = model_statistics(params, tau=1.6, no_path_tau=1.6, seconds=20_000.0, scale=3.0)
    assert st["no_path_rate"] == pytest.approx(3.0 * p, rel=0.25)
    assert st["offset_m"]["median"] == pytest.approx(3.0 * params["real_ground_statistics"]["offset_m"]["median"], rel=0.12)
    assert ErrorProcess(params, 1.6, 1.6, scale=1000.0).p_np == 1.0  # clipped: a share


@pytest.mark.parametrize("bad", ["-0.1", "nan", "inf", "11", "abc"])
def test_bad_scale_is_refused_in_one_line(bad):
    from optnav.config import ConfigError
    from optnav.scenario import load_scenario

    with pytest.raises(ConfigError) as e:
        load_scenario("paper-vision", [f"perception.error_model_scale={bad}"])
    msg = str(e.value)
    assert "error_model_scale" in msg and "\n" not in msg.strip()
    with pytest.raises(ValueError):
        ErrorProcess(load_model(), 1.6, 1.6, scale=-1.0 if bad != "nan" else math.nan)


def test_error_model_cli_prints_the_statistics_at_the_given_scale(capsys):
    """``optnav perception error-model --scale S``: the model's |offset| and |heading| at s = S,
    S times those at s = 1 (common random numbers), beside the same real-image statistics."""
    import json

    from optnav.cli import main

    stats = {}
    for s in (1.0, 0.25):
        assert main(["perception", "error-model", "--scale", str(s), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["scale"] == s
        stats[s] = out
    for k in ("offset_m", "heading_deg"):
        ratio = stats[0.25]["model_statistics"][k]["mean"] / stats[1.0]["model_statistics"][k]["mean"]
        assert ratio == pytest.approx(0.25, rel=0.05)
    assert stats[0.25]["real_ground_statistics"] == stats[1.0]["real_ground_statistics"]
