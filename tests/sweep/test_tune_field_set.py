"""optnav tune across a field set ([field_set]): the objective is the mean plus a tail over the tuning
half's fields × seeds, plants run over are a hard constraint, the held-out half and fresh seeds are
only used by the report — and the split is deterministic and written down."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from optnav.config import ConfigError, validate
from optnav.sweep.holdout import HOLDOUT_DIR
from optnav.sweep.study import FieldSetSplit, Objective, TuneConfig, split_field_set
from optnav.sweep.table import RESULTS_FILE, read_parts
from optnav.sweep.tune import TUNE_FILE, run_tune

import sweep_toys
from repo_paths import ROOT

KEYS = ("vehicle.antenna_x", "sensors.gps.latency", "operator.lateral_sigma")


def write_field_set(path: Path, n: int = 8, shift_holdout: float = 0.0) -> dict:
    """A synthetic field set of ``n`` candidates in the calibration's layout, their values spread over
    studies/priors.toml's ranges (antenna_x rising with the position; odd positions + ``shift_holdout``)."""
    priors = tomllib.loads((ROOT / "studies" / "priors.toml").read_text())
    cands = []
    for i in range(n):
        u = (i + 0.5) / n
        values = {k: priors["prior"][k]["low"] + u * (priors["prior"][k]["high"] - priors["prior"][k]["low"]) for k in KEYS}
        if i % 2:
            values["vehicle.antenna_x"] += shift_holdout
        cands.append({"candidate": 10 + i, "values": values, "I_max": 1.0})
    data = {"about": "synthetic (test)", "set": dict(priors["set"]), "candidates": cands, "medoid": None}
    path.write_text(json.dumps(data))
    return data


def study(fs_file: Path, **changes) -> TuneConfig:
    base = {
        "name": "robust", "base": "default", "seeds": [0, 1], "n_trials": 3, "sampler": "random", "parallel": 1,
        "keep_artifacts": False,
        "space": {"pure_pursuit.lookahead": {"choices": [1.0, 1.5, 2.0]}},
        "enqueue": [{"pure_pursuit.lookahead": 1.0}, {"pure_pursuit.lookahead": 1.5}, {"pure_pursuit.lookahead": 2.0}],
        "objective": {"metric": "lateral_error_mean_cm", "aggregate": "mean_plus_tail", "tail_quantile": 0.9},
        "constraints": [{"metric": "plants_run_over", "max": 0}],
        "field_set": {"file": str(fs_file), "split": "even", "holdout_seeds": [100, 101]},
    }
    base.update(changes)
    return validate(TuneConfig, base)


def test_mean_plus_tail_is_the_mean_plus_the_90th_percentile():
    o = Objective(metric="m", aggregate="mean_plus_tail")
    x = [4.0] * 6 + [14.0, 14.0]
    assert o.value(x) == pytest.approx(np.mean(x) + np.quantile(x, 0.9))
    assert o.value(x) > Objective(metric="m").value(x) + 10.0  # the tail counts ...
    assert o.value([7.0] * 8) == pytest.approx(14.0)  # ... so the even 7 cm beats the 5.25 cm mean with a 14 cm tail
    with pytest.raises(ConfigError, match="minimize"):
        validate(Objective, {"metric": "m", "aggregate": "mean_plus_tail", "direction": "maximize"})


def test_the_split_is_deterministic_disjoint_and_complete(tmp_path):
    f = tmp_path / "fs.json"
    write_field_set(f, n=9)
    even = split_field_set(FieldSetSplit(file=str(f), split="even"))
    odd = split_field_set(FieldSetSplit(file=str(f), split="odd"))
    assert even["tune_index"] == [0, 2, 4, 6, 8] and even["holdout_index"] == [1, 3, 5, 7] == odd["tune_index"]
    assert [lab for lab, _ in even["tune"]] == ["candidate_10", "candidate_12", "candidate_14", "candidate_16", "candidate_18"]
    seeded = [split_field_set(FieldSetSplit(file=str(f), split="seeded", split_seed=s)) for s in (0, 0, 1)]
    assert seeded[0]["tune_index"] == seeded[1]["tune_index"] != seeded[2]["tune_index"]
    for sp in (even, odd, *seeded):
        t, h = set(sp["tune_index"]), set(sp["holdout_index"])
        assert not t & h and t | h == set(range(9)) and len(t) == (4 if sp is odd else 5)
    # the study's own keys win over a candidate's (as a sweep's do)
    own = split_field_set(FieldSetSplit(file=str(f)), {"vehicle.antenna_x"})
    assert all("vehicle.antenna_x" not in v and "sensors.gps.latency" in v for _, v in own["tune"])


def test_bad_field_set_input_is_refused_in_one_line(tmp_path):
    f = tmp_path / "fs.json"
    write_field_set(f)
    with pytest.raises(ConfigError, match="holdout_seeds must be fresh: seed 1"):
        study(f, field_set={"file": str(f), "holdout_seeds": [1, 5]})
    write_field_set(f, n=1)
    with pytest.raises(ConfigError, match="at least 2"):
        study(f)
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"candidates": [], "n_run": 10}))
    with pytest.raises(ConfigError, match="no feasible candidate"):
        study(empty)


def test_tuning_uses_the_tail_the_constraint_and_only_its_half(cluster, tmp_path):
    f = tmp_path / "fs.json"
    data = write_field_set(f)
    cfg = study(f)
    assert cfg.runs_per_candidate == 4 * 2
    out = tmp_path / "robust"
    trials, summary = run_tune(cfg, out, run_fn=sweep_toys.field_toy_run, scheduler=cluster, progress=False)
    # 2.0 has the lowest error but runs a plant over: infeasible; 1.0 has the best mean, but its tail
    # (antenna_x > 0.45: position 6 of the tuning half, 7 held out) makes 1.5 the robust best
    assert summary.best[0]["params"] == {"pure_pursuit.lookahead": 1.5}
    row = trials.set_index("pure_pursuit.lookahead")
    assert not row.loc[2.0, "feasible"] and row.loc[1.0, "feasible"]
    assert row.loc[1.0, "value"] > row.loc[1.5, "value"]

    # the split is written into tune.json ...
    rec = json.loads((out / TUNE_FILE).read_text())["field_set_split"]
    tune_labels = {f"candidate_{10 + i}" for i in (0, 2, 4, 6)}
    hold_labels = {f"candidate_{10 + i}" for i in (1, 3, 5, 7)}
    assert set(rec["tune"]) == tune_labels and set(rec["holdout"]) == hold_labels and rec["split"] == "even"
    # ... every tuning run is on a tuning field, with that field's values, on the study's seeds
    runs = pd.read_parquet(out / RESULTS_FILE)
    assert set(runs["variant"]) == tune_labels and set(runs["seed"]) == {0, 1}
    ax = {f"candidate_{c['candidate']}": c["values"]["vehicle.antenna_x"] for c in data["candidates"]}
    assert np.allclose(runs["metric.field_antenna_x"], runs["variant"].map(ax))
    # ... and the held-out fields and the fresh seeds appear only in the report
    rep = read_parts(out / HOLDOUT_DIR / "runs")
    fields = rep["variant"].str.removeprefix("report@")
    assert set(fields[rep["seed"].isin([0, 1])]) == hold_labels
    assert set(rep["seed"]) == {0, 1, 100, 101}
    report = json.loads((out / "holdout.json").read_text())["groups"]["best"]
    held = report["held-out fields, study seeds"]
    odd_ax = [ax[lab] for lab in sorted(hold_labels)]
    assert held["mean"] == pytest.approx(7.0 + np.mean(odd_ax), abs=0.01) and held["fields"] == sorted(hold_labels)
    assert report["tuning fields, study seeds"]["value"] == pytest.approx(row.loc[1.5, "value"])
    assert held["share meeting plants_run_over <= 0"] == 1.0
    assert (out / "holdout.md").read_text().count("| best") == 4


def test_the_held_out_fields_do_not_change_the_tuning(cluster, tmp_path):
    """Moving every held-out field changes no candidate's value: nothing of them leaks into the study."""
    values = []
    for shift in (0.0, 0.05):
        f = tmp_path / f"fs{shift}.json"
        write_field_set(f, shift_holdout=shift)
        cfg = study(f, field_set={"file": str(f), "split": "even", "report": False})
        trials, _ = run_tune(cfg, tmp_path / f"s{shift}", run_fn=sweep_toys.field_toy_run, scheduler=cluster, progress=False)
        values.append(trials.sort_values("trial")["value"].to_numpy())
    assert np.array_equal(values[0], values[1])


def test_without_the_tail_the_mean_picks_the_fragile_candidate(cluster, tmp_path):
    """The control of the tail test: the same study scored by the mean alone prefers 1.0."""
    f = tmp_path / "fs.json"
    write_field_set(f)
    cfg = study(f, objective={"metric": "lateral_error_mean_cm", "aggregate": "mean"},
                field_set={"file": str(f), "report": False})
    _, summary = run_tune(cfg, tmp_path / "mean", run_fn=sweep_toys.field_toy_run, scheduler=cluster, progress=False)
    assert summary.best[0]["params"] == {"pure_pursuit.lookahead": 1.0}


def test_the_shipped_robust_study_validates_on_a_field_set(tmp_path):
    """studies/tune_field_best.toml: every searched key at its ends on every field of a (synthetic) set."""
    from optnav.sweep.design import base_dict_for
    from optnav.sweep.study import load_tune, validate_space

    f = tmp_path / "fs.json"
    write_field_set(f, n=4)
    text = (ROOT / "studies" / "tune_field_best.toml").read_text().replace('file = ""', f'file = "{f}"')
    (tmp_path / "study.toml").write_text(text)
    cfg, root = load_tune(tmp_path / "study.toml")
    assert cfg.objective[0].aggregate == "mean_plus_tail" and cfg.constraints[0].metric == "plants_run_over"
    assert cfg.runs_per_candidate == 2 * 2
    validate_space(cfg, base_dict_for(cfg.base, root))
