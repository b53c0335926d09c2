"""Perception error model (``perception.mode = "error-model"``): fitted marginals, persistence,
no-path rate, the sign of every perturbation, and closed-loop runs without torch."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from optnav.perception.modes.error_model import DEFAULT_MODEL, ErrorModelPerception, ErrorProcess, load_model, model_statistics, perturbed
from optnav.perception.modes.error_model_fit import fit, image_to_ground
from optnav.perception.modes.oracle import OraclePerception
from repo_paths import CRDLD


def _constant_model(offset: float, heading: float, no_path: float = 0.0) -> dict:
    return {"levels": [0.0, 1.0], "offset_m_quantiles": [offset, offset], "heading_rad_quantiles": [heading, heading],
            "no_path_rate": no_path, "copula_correlation": 0.0, "pivot_x_m": 0.25}


def test_shipped_model_marginals_persistence_and_no_path_rate():
    params = load_model()
    st = model_statistics(params, tau=1.6, no_path_tau=1.6, seconds=4000.0)
    real = params["real_ground_statistics"]
    for key in ("offset_m", "heading_deg"):
        for s in ("median", "p90"):
            assert st[key][s] == pytest.approx(real[key][s], rel=0.12)
    assert st["no_path_rate"] == pytest.approx(params["no_path_rate"], rel=0.3)
    # OU latent: correlation e^-1 one tau apart → Spearman (6/π) asin(e^-1 / 2) ≈ 0.35 (0 if white)
    assert st["offset_rank_correlation_at_tau"] == pytest.approx(6 / math.pi * math.asin(math.exp(-1) / 2), abs=0.05)
    short = model_statistics(params, tau=0.05, no_path_tau=1.6, seconds=1000.0)  # one frame apart: e^-2
    assert short["offset_rank_correlation_at_tau"] < 0.2


def test_no_path_episodes_last_no_path_tau():
    proc = ErrorProcess(_constant_model(0.0, 0.0, no_path=0.2), tau=1.0, no_path_tau=2.0, seed=3)
    blind = np.array([proc.step(k * 0.1)[2] for k in range(50_000)])
    assert blind.mean() == pytest.approx(0.2, rel=0.1)
    starts = np.flatnonzero(np.diff(blind.astype(int)) == 1)
    assert 0.1 * blind.sum() / len(starts) == pytest.approx(2.0, rel=0.15)  # mean episode [s]


def test_perturbation_signs_offset_left_and_heading_turns_left():
    oracle = OraclePerception()
    cam = oracle.to_path.model
    # a straight path of the oracle: ground-truth mask of the band |y| < 0.4 m
    xy, hit = cam.ground_grid()
    mask = hit & (np.abs(xy[..., 1]) < 0.4) & (xy[..., 0] > 0)
    base = oracle.process_mask(mask)
    assert base.ok and abs(base.lateral_offset) < 0.02
    r = perturbed(base, 0.1, 0.0, pivot_x=0.25)
    assert r.lateral_offset - base.lateral_offset == pytest.approx(0.1, abs=1e-9)
    assert r.goal_xy[1] - base.goal_xy[1] == pytest.approx(0.1, abs=1e-9)
    h = math.radians(5.0)
    r = perturbed(base, 0.0, h, pivot_x=0.25)
    assert r.heading_error - base.heading_error == pytest.approx(h)
    # the goal 2 m ahead swings left by (2 − pivot) sin h
    assert r.goal_xy[1] - base.goal_xy[1] == pytest.approx((base.goal_xy[0] - 0.25) * math.sin(h), abs=1e-3)


def test_error_model_mode_moves_the_oracle_lane(tmp_path):
    from types import SimpleNamespace

    from optnav.perception.config import PerceptionConfig

    path = tmp_path / "m.json"
    path.write_text(json.dumps(_constant_model(-0.07, 0.0)))
    per = ErrorModelPerception(cfg=PerceptionConfig(mode="error-model", error_model=str(path)))
    cam = per.to_path.model
    xy, hit = cam.ground_grid()
    mask = hit & (np.abs(xy[..., 1]) < 0.4) & (xy[..., 0] > 0)
    truth = OraclePerception().process_mask(mask)
    got = per.process(SimpleNamespace(t=0.0, mask=mask))
    assert got.lateral_offset - truth.lateral_offset == pytest.approx(-0.07, abs=1e-9)
    path.write_text(json.dumps(_constant_model(0.0, 0.0, no_path=1.0)))
    load_model.cache_clear()
    per = ErrorModelPerception(cfg=PerceptionConfig(mode="error-model", error_model=str(path)))
    assert not per.process(SimpleNamespace(t=0.0, mask=mask)).ok


def test_image_residuals_map_to_the_ground_with_the_right_signs():
    off, head, pivot = image_to_ground(np.array([0.0, 0.0, 10.0]), np.array([0.0, 0.05, 0.0]))
    assert pivot > 0.0
    assert off[0] == pytest.approx(0.0, abs=1e-9) and head[0] == pytest.approx(0.0, abs=1e-9)
    assert off[1] < -0.05  # lane's foot right of the image centre → path to the right
    assert head[2] < -math.radians(3.0) and abs(off[2]) < 1e-6  # leans right going up → turns right, same foot at the pivot


def test_fit_keeps_the_residual_distribution():
    rng = np.random.default_rng(0)
    h = rng.standard_t(3, 400) * 5.0
    f = rng.normal(0.0, 0.05, 400)
    p = fit({"heading_deg": h, "offset_frac": f, "images": 420, "no_path": 20, "weights": "w.pt", "dataset": "d"})
    assert p["no_path_rate"] == pytest.approx(20 / 420)
    assert p["real_image_statistics"]["heading_error_deg"]["median"] == pytest.approx(np.median(np.abs(h)))
    _, head, _ = image_to_ground(h, f)
    assert p["heading_rad_quantiles"][50] == pytest.approx(np.median(head))
    assert p["heading_rad_quantiles"][0] == pytest.approx(head.min()) and p["heading_rad_quantiles"][-1] == pytest.approx(head.max())


def test_shipped_model_file_is_the_crdld_fit():
    p = json.loads(DEFAULT_MODEL.read_text())
    assert p["source"]["weights"] == "unet_crdld.pt" and p["source"]["images"] > 100
    assert len(p["levels"]) == len(p["offset_m_quantiles"]) == len(p["heading_rad_quantiles"])
    # fitted to the side-tolerant residuals (tie frames scored on either band), the strict ones kept beside
    assert p["scoring"].startswith("side-tolerant") and p["source"]["with_path"] + p["source"]["no_path"] == p["source"]["images"]
    tol, strict = p["real_image_statistics"], p["real_image_statistics_strict"]
    assert tol["offset_error_frac"]["mean"] < strict["offset_error_frac"]["mean"]  # forgiving the side only removes error


def test_default_model_is_the_shipped_checkpoint_s_and_the_calibrated_scenarios_use_it():
    """The default fit is of the shipped CRDLD checkpoint (a new checkpoint needs a refit); the
    calibrated `paper-vision` / `paper-hybrid` read that fit at the field set medoid's scale s, and
    b06af14's older fit stays loadable by name."""
    from optnav.config import ConfigError
    from optnav.field_set import load_field_set
    from optnav.perception.config import DEFAULT_WEIGHTS, error_model_path
    from optnav.perception.modes.error_model_fit import file_sha256
    from optnav.scenario import load_scenario

    if DEFAULT_WEIGHTS["crdld"].is_file():
        assert json.loads(DEFAULT_MODEL.read_text())["source"]["weights_sha256"] == file_sha256(DEFAULT_WEIGHTS["crdld"])
    data = load_field_set()
    med = next(c for c in data["candidates"] if c["candidate"] == data["medoid"])
    for name in ("paper-vision", "paper-hybrid"):
        sc = load_scenario(name)
        assert error_model_path(sc.perception.error_model) == DEFAULT_MODEL
        assert sc.perception.error_model_scale == pytest.approx(med["values"]["perception.error_model_scale"])
        assert 0.0 <= sc.perception.error_model_scale <= 0.25  # inside its prior
    assert load_model("error_model_crdld_b06af14.json")["source"]["weights_sha256"].startswith("0405fe78")
    with pytest.raises(ConfigError, match="error_model"):
        load_scenario("paper-vision", ["perception.error_model=error_model_none.json"])


def test_error_model_navigator_perceives_without_torch():
    code = """
import sys
from pathlib import Path
import numpy as np
from optnav.navigators.common import make_perception
from optnav.scenario import load_scenario
from optnav.messages import CameraFrame
sc = load_scenario('paper-vision', ['perception.mode=error-model'])
perceive = make_perception(sc)
cam = sc.camera
mask = np.zeros((cam.height, cam.width), bool)
mask[cam.height // 2:, cam.width // 3: 2 * cam.width // 3] = True
perceive(CameraFrame(t=0.0, image=np.zeros((cam.height, cam.width, 3), np.uint8), mask=mask))
print('TORCH', 'torch' in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "TORCH False" in out.stdout


@pytest.mark.slow
def test_paper_vision_and_hybrid_run_in_error_model_mode_without_torch(tmp_path):
    code = f"""
import sys
from pathlib import Path
from optnav.cli import main
small = ['--set', 'field.row_length=10.0', '--set', 'experiment.plots=false', '--set', 'sim.progress=false',
         '--set', 'perception.mode=error-model', '--set', 'experiment.trials=1']
assert main(['run', 'paper-vision', '--out', r'{tmp_path}/v', *small]) == 0
assert main(['run', 'paper-hybrid', '--out', r'{tmp_path}/h', *small, '--set', 'route.n_paths=1']) == 0
print('TORCH', 'torch' in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "TORCH False" in out.stdout
    for name in ("v", "h"):
        assert json.loads((tmp_path / name / "metrics.json").read_text())["perception"] == "error-model"


def test_bad_error_model_keys_are_refused_at_load():
    from optnav.config import ConfigError
    from optnav.scenario import load_scenario

    for bad, key in (("perception.error_model=/no/such.json", "error_model"), ("perception.error_model_tau=0", "error_model_tau"),
                     ("perception.mode=error_model", "mode")):
        with pytest.raises(ConfigError, match=key):
            load_scenario("paper-vision", [bad])


CRDLD_VAL = CRDLD / "val"


@pytest.mark.skipif(not (CRDLD_VAL / "image").is_dir(), reason="CRDLD folder absent")
def test_fit_residuals_are_the_eval_lane_residuals():
    """`error-model --fit` measures the lane as `perception eval` does: the same signed residuals per image."""
    pytest.importorskip("torch")
    from optnav.perception.config import DEFAULT_WEIGHTS
    from optnav.perception.modes.error_model_fit import crdld_residuals
    from optnav.perception.network.evaluate import evaluate_crdld

    res = crdld_residuals(CRDLD_VAL, DEFAULT_WEIGHTS["crdld"], limit=12)
    ev = evaluate_crdld(CRDLD_VAL, DEFAULT_WEIGHTS["crdld"], limit=12)
    ok = [f for f in ev["frames"] if f["ok"]]
    assert res["images"] == ev["images"] and res["no_path"] == ev["no_path_frames"] and len(ok) >= 8
    from optnav.perception.modes.error_model_fit import file_sha256

    assert res["weights_sha256"] == file_sha256(DEFAULT_WEIGHTS["crdld"])  # the checkpoint, whatever its name
    np.testing.assert_allclose(res["heading_deg"], [f["heading_residual_deg"] for f in ok], atol=1e-9)
    np.testing.assert_allclose(res["offset_frac"], [f["offset_residual_frac"] for f in ok], atol=1e-9)
    np.testing.assert_allclose(res["offset_frac_strict"], [f["offset_residual_strict_frac"] for f in ok], atol=1e-9)


def test_the_model_says_whether_it_was_fitted_to_the_shipped_checkpoint(tmp_path, capsys):
    """A fit records its checkpoint's SHA-256; `perception error-model` compares it with the
    shipped CRDLD checkpoint's (None where a fit recorded none)."""
    from optnav.cli import main
    from optnav.perception.config import DEFAULT_WEIGHTS
    from optnav.perception.modes.error_model_fit import file_sha256, save

    if not DEFAULT_WEIGHTS["crdld"].is_file():
        pytest.skip("CRDLD checkpoint not present")
    rng = np.random.default_rng(1)
    base = {"heading_deg": rng.normal(0, 3, 50), "offset_frac": rng.normal(0, 0.04, 50), "images": 52, "no_path": 2,
            "weights": "w.pt", "dataset": "d"}
    shipped = file_sha256(DEFAULT_WEIGHTS["crdld"])
    assert len(shipped) == 64
    for name, sha, want in (("same", shipped, True), ("other", "0" * 64, False), ("unknown", None, None)):
        save(fit({**base, **({"weights_sha256": sha} if sha else {})}), tmp_path / f"{name}.json")
        assert main(["perception", "error-model", "--model", str(tmp_path / f"{name}.json"), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["fitted_to_shipped_checkpoint"] is want
    assert main(["perception", "error-model", "--model", str(tmp_path / "other.json")]) == 0
    assert "not the shipped unet_crdld.pt" in capsys.readouterr().out
