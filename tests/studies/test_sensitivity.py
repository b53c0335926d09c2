"""studies/sensitivity.py and optnav.sweep.priors: priors format, the Saltelli design, Sobol on a known function (no simulation)."""

import importlib.util

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.sweep.priors import check_against, load_priors, parse_priors
from repo_paths import ROOT

pytest.importorskip("SALib")

spec = importlib.util.spec_from_file_location("sensitivity", ROOT / "studies" / "sensitivity.py")
sa = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sa)


def test_priors_format_ranges_sets_and_refusals(tmp_path):
    p = tmp_path / "priors.toml"
    p.write_text('["pure_pursuit.lookahead"]\nlow = 0.8\nhigh = 2.0\nsource = "paper"\n'
                 '["sensors.imu1.declination_deg"]\nvalues = [0.0, -5.4]\nalso = ["sensors.imu2.declination_deg"]\nsource = "WMM"\n')
    pr = load_priors(p)
    assert pr["pure_pursuit.lookahead"].from_unit(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.8, 1.4, 2.0])
    dec = pr["sensors.imu1.declination_deg"]
    assert dec.from_unit(np.array([0.1, 0.49, 0.51, 1.0])) == [0.0, 0.0, -5.4, -5.4]  # equal-width bins
    assert dec.overrides("sensors.imu1.declination_deg", -5.4) == {"sensors.imu1.declination_deg": -5.4, "sensors.imu2.declination_deg": -5.4}
    check_against(pr, "paper-gps")
    for bad, msg in (({"a.b": {"low": 1.0, "high": 0.5, "source": "x"}}, "low < high"),
                     ({"a.b": {"low": 0.0, "high": 1.0}}, "source"),
                     ({"a.b": {"low": 0.0, "high": 1.0, "values": [1, 2], "source": "x"}}, "not both")):
        with pytest.raises(ConfigError, match=msg):
            parse_priors(bad)
    with pytest.raises(ConfigError, match="prior 'vehicle.antenna_x' = 9.0"):  # outside the key's own allowed range
        check_against(parse_priors({"vehicle.antenna_x": {"low": 0.0, "high": 9.0, "source": "x"}}), "paper-gps")


def test_shipped_config_priors_build_valid_scenarios():
    cfg, priors, src = sa.load_config(ROOT / "studies" / "sensitivity.toml")
    assert {"pure_pursuit.lookahead", "vehicle.antenna_x", "sensors.gps.latency", "sensors.gps.correlated_sigma",
            "sensors.imu1.declination_deg", "operator.lateral_sigma", "operator.heading_sigma_deg", "perception.error_model_scale"} <= set(priors)
    assert priors["perception.error_model_scale"].low == 0.0  # s is a ranged unknown
    for e in cfg.experiments.values():
        check_against({u: priors[u] for u in e.unknowns}, e.base, e.set)
    e = cfg.experiments["gps"]
    X, points = sa.design(priors, e.unknowns, 4, 0)
    assert len(points) == 4 * (len(e.unknowns) + 2)
    sweep = sa.study_sweep(cfg, "gps", e, points)
    runs = sweep.runs()
    assert len(runs) == len(points) and {r.seed for r in runs} == {cfg.run_seed}  # common random numbers
    la = [r.scenario["pure_pursuit"]["lookahead"] for r in runs]
    assert min(la) >= 0.8 and max(la) <= 2.0 and all(r.scenario["pure_pursuit"]["lookahead_gain"] == 0.0 for r in runs)
    dec = {(r.scenario["sensors"]["imu1"]["declination_deg"], r.scenario["sensors"]["imu2"]["declination_deg"]) for r in runs}
    assert dec == {(0.0, 0.0), (-5.4, -5.4)}
    # the priors file's [set] holds in every run: the calibration's region, not the shipped field's
    assert {(r.scenario["vehicle"]["steer_actuator"], r.scenario["sensors"]["gps"]["float_model"]) for r in runs} == {("linear", "drift")}


def test_sobol_indices_of_a_known_function_and_incomplete_runs():
    """y = 4·x0 + x1 on U(0,1)², x2 inert: S1 = ST ≈ 16/17, 1/17, 0. A run marked incomplete (with a
    wild value) is left out of the indices it enters, and changes nothing else."""
    from optnav.sweep.priors import Prior

    priors = {k: Prior(low=0.0, high=1.0, source="t") for k in ("x0", "x1", "x2")}
    prob = sa.problem(priors, ["x0", "x1", "x2"])
    X, _ = sa.design(priors, ["x0", "x1", "x2"], 512, 0)
    y = 4 * X[:, 0] + X[:, 1]
    want = [16 / 17, 1 / 17, 0.0]
    df = sa.sobol_indices(prob, y, np.ones(len(y), bool), 200, 0)
    assert df["blocks"].tolist() == [512] * 3
    assert df["S1"].tolist() == pytest.approx(want, abs=0.05) and df["ST"].tolist() == pytest.approx(want, abs=0.05)
    assert (df["ST ±95%"].iloc[:2] > 0).all() and df["ST ±95%"].iloc[2] == 0.0  # x2 moves nothing in any resample
    y2, valid = y.copy(), np.ones(len(y), bool)
    y2[7], valid[7] = 1e6, False  # block 1 (5 runs a block), position 2: AB_1, the x1 mix
    df2 = sa.sobol_indices(prob, y2, valid, 200, 0)
    assert df2["blocks"].tolist() == [512, 511, 512]
    assert df2["S1"].tolist() == pytest.approx(want, abs=0.05) and df2["ST"].tolist() == pytest.approx(want, abs=0.05)
    y2[5], valid[5] = -1e6, False  # block 1's A run: every unknown loses that base point
    assert sa.sobol_indices(prob, y2, valid, 200, 0)["blocks"].tolist() == [511, 511, 511]


def test_config_refusals(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('priors_file = ""\nn = 6\n[experiments.x]\nbase = "paper-gps"\nunknowns = ["a", "b"]\noutputs = { r = "m" }\n')
    with pytest.raises(ConfigError, match="power of 2"):
        sa.load_config(p)
    p.write_text('priors_file = "none.toml"\n[priors."vehicle.antenna_x"]\nlow = 0.0\nhigh = 0.6\nsource = "x"\n'
                 '[experiments.x]\nbase = "paper-gps"\nunknowns = ["vehicle.antenna_x", "nope"]\noutputs = { r = "m" }\n')
    with pytest.raises(ConfigError, match="'nope' has no prior"):
        sa.load_config(p)
    assert sa.main(["--config", str(p), "--out", str(tmp_path / "o")]) == 2
