"""optnav tune: Optuna on the sweep engine — a toy quadratic is minimised, constraints exclude
candidates, failures are data, interrupted studies resume without losing or repeating a run,
bad input is refused with one line, the shipped studies validate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from optnav.cli import main as optnav_main
from optnav.config import ConfigError, validate
from optnav.sweep.design import SweepConfig, base_dict_for
from optnav.sweep.engine import run_sweep
from optnav.sweep.table import RESULTS_FILE, RUNS_DIR
from optnav.sweep.study import TuneConfig, score_table, validate_space
from optnav.sweep.optuna_study import STUDY_FILE, first_candidates, open_study
from optnav.sweep.tune import TUNE_FILE, run_tune

import sweep_toys
from cli_runs import optnav_subprocess
from repo_paths import HELPERS, ROOT, helpers_env

# toy_run: lateral_mean_cm = 100 ((L − 0.7)² + (w − 1)²) + N(0, 0.01) per seed, crop_contacts = int(10 |L − 0.7|),
# rows.lateral_mean_cm = 50 (L − 0.7)²; a run with row_spacing w > 1.5 raises
TOY = {
    "name": "toy",
    "base": "default",
    "seeds": [3, 7],
    "n_trials": 12,
    "sampler": "gp",
    "n_startup": 4,
    "parallel": 1,
    "set": {"route.n_paths": 2},
    "space": {"vehicle.wheelbase": {"low": 0.55, "high": 0.8}, "field": {"row_spacing": {"low": 0.8, "high": 1.3}}},
    "objective": {"metric": "lateral_mean_cm"},
    "keep_artifacts": False,
}


def toy(**changes) -> TuneConfig:
    return validate(TuneConfig, {**TOY, **changes})


def noise(seed: int) -> float:
    return float(np.random.default_rng(seed).normal(0.0, 0.01))


# ---- it optimises ---------------------------------------------------------------------------


def test_a_quadratic_is_minimised_with_the_same_seeds_for_every_candidate(cluster, tmp_path):
    """The toy quadratic, minimised by 12 GP candidates × 2 seeds."""
    from optnav.sweep.report import plot_dir

    out = tmp_path / "study"
    trials, summary = run_tune(toy(), out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    assert summary.n_evaluated == summary.n_complete == 12 and summary.n_runs == summary.n_runs_new == 24
    floor = np.mean([noise(3), noise(7)])  # the value at the optimum (0.7, 1.0)
    best = summary.best[0]
    assert best["values"][0] - floor < 0.15, best  # 100·d² < 0.15: within 4 cm of (0.7, 1.0)
    assert abs(best["params"]["vehicle.wheelbase"] - 0.7) < 0.04 and abs(best["params"]["field.row_spacing"] - 1.0) < 0.04
    # random search over the same box does far worse: the sampler learned from what it was told
    first4 = trials[trials["trial"] < 4]["value"].min()
    assert best["values"][0] < first4 / 5
    # every run is a sweep row with its trial number; each candidate ran exactly the study's seeds
    table = pd.read_parquet(out / RESULTS_FILE)
    assert len(table) == 24 and table["run_id"].is_unique and (table["status"] == "ok").all()
    assert all(tuple(sorted(s)) == (3, 7) for _, s in table.groupby("trial")["seed"])
    assert sorted(table["trial"].unique()) == list(range(12))
    # the told value is the mean over the seeds of the runs' metric, and the metric is the toy's
    for _, t in trials.iterrows():
        rows = table[table["trial"] == t["trial"]]
        assert t["value"] == pytest.approx(rows["metric.lateral_mean_cm"].mean(), rel=1e-12)
        L, w = rows["vehicle.wheelbase"].iloc[0], rows["field.row_spacing"].iloc[0]
        assert (L, w) == (t["vehicle.wheelbase"], t["field.row_spacing"])
        assert t["value"] == pytest.approx(100 * ((L - 0.7) ** 2 + (w - 1.0) ** 2) + floor, rel=1e-9)
    assert (trials["best_so_far"].diff().dropna() <= 0).all() and trials["best_so_far"].iloc[-1] == best["values"][0]
    info = json.loads((out / TUNE_FILE).read_text())
    assert info["summary"]["n_evaluated"] == 12 and info["fingerprint"] == toy().fingerprint()
    assert (out / STUDY_FILE).exists() and (out / "trials.csv").exists()
    # `optnav plot DIR` knows a study folder
    files = {f.name for f in plot_dir(out)}
    assert {"history_value.pdf", "history_value.png", "slices_value.pdf", "importances_value.pdf"} <= files


def test_constraints_exclude_infeasible_candidates(cluster, tmp_path):
    # maximise the error: unconstrained, L → 0.5 (|L − 0.7| = 0.2: 2 contacts); feasible: |L − 0.7| < 0.1
    cfg = toy(
        sampler="tpe", n_trials=14, n_startup=6, seeds=[0],
        space={"vehicle.wheelbase": {"low": 0.5, "high": 0.8}, "field.row_spacing": {"low": 0.95, "high": 1.05}},
        objective={"metric": "lateral_mean_cm", "direction": "maximize"},
        constraints=[{"metric": "crop_contacts", "max": 0}],
    )
    trials, summary = run_tune(cfg, tmp_path / "c", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    table = pd.read_parquet(tmp_path / "c" / RESULTS_FILE)
    contacts = table.groupby("trial")["metric.crop_contacts"].max()
    feasible = trials.set_index("trial")["feasible"]
    assert (feasible == (contacts == 0)).all()  # feasibility is the constraint on every seed
    assert summary.n_infeasible == int((~feasible).sum()) >= 1
    best = summary.best[0]
    assert contacts[best["trial"]] == 0 and best["values"][0] <= 100 * (0.1**2 + 0.05**2) + 0.05
    # a better value existed, but only among infeasible candidates
    infeasible = trials[~trials["feasible"]]
    assert infeasible["value"].max() > best["values"][0]
    assert not trials["best_so_far"].isin(infeasible["value"]).any()


def test_a_failing_run_does_not_stop_the_study(cluster, tmp_path):
    cfg = toy(sampler="random", n_trials=10, seeds=[0], space={"field.row_spacing": {"low": 0.9, "high": 1.7}})
    trials, summary = run_tune(cfg, tmp_path / "f", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    failed = trials[trials["state"] == "FAIL"]
    assert summary.n_evaluated == 10 and summary.n_failed == len(failed) >= 1
    assert (failed["field.row_spacing"] > 1.5).all() and (trials[trials["state"] == "COMPLETE"]["field.row_spacing"] <= 1.5).all()
    assert failed["error"].str.contains("ValueError: toy failure: row_spacing").all()
    assert (trials[trials["trial"] > failed["trial"].min()]["state"] == "COMPLETE").any()  # it went on
    table = pd.read_parquet(tmp_path / "f" / RESULTS_FILE)
    assert len(table) == 10 and (table["status"] == "failed").sum() == len(failed)


# ---- resume ---------------------------------------------------------------------------------


def _each_run_once(out: Path, cfg: TuneConfig) -> pd.DataFrame:
    table = pd.read_parquet(out / RESULTS_FILE)
    assert len(table) == cfg.n_trials * len(cfg.seeds) and table["run_id"].is_unique
    assert not table.duplicated(["trial", "seed"]).any() and table["trial"].nunique() == cfg.n_trials
    assert len(list((out / RUNS_DIR).glob("*.parquet"))) == len(table)
    return table


def test_interrupted_study_resumes_without_losing_or_repeating_a_run(cluster, tmp_path):
    cfg = toy(sampler="tpe", n_trials=6, n_startup=3)
    ref, _ = run_tune(cfg, tmp_path / "ref", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    out = tmp_path / "cut"
    new = []
    _, s1 = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False, max_runs=5)  # stops inside candidate 2
    assert s1.n_evaluated == 2 and s1.n_runs_new == 5 and len(list((out / RUNS_DIR).glob("*.parquet"))) == 5
    study = open_study(out, cfg, create=False)
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE", "RUNNING"]
    _, s2 = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False, max_runs=4)
    assert s2.n_runs_reused == 1 and s2.n_evaluated == 4  # candidate 2 kept its done run and ran one more
    _, s3 = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    new = [s1.n_runs_new, s2.n_runs_new, s3.n_runs_new]
    assert sum(new) == 12 and s3.n_evaluated == 6
    _each_run_once(out, cfg)
    # with one candidate in flight, the interrupted study asked exactly what the uninterrupted one did
    cut = pd.read_csv(out / "trials.csv")
    cols = ["trial", "state", "value", "vehicle.wheelbase", "field.row_spacing"]
    pd.testing.assert_frame_equal(cut[cols], ref[cols].reset_index(drop=True), check_dtype=False)
    # started again when done: nothing to do
    _, s4 = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    assert s4.n_runs_new == 0 and s4.n_evaluated == 6
    # a larger budget continues the study
    _, s5 = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False, n_trials=7)
    assert s5.n_runs_new == 2 and s5.n_evaluated == 7


KILL_TUNE = """
import sys
sys.path.insert(0, {helpers!r})
import sweep_toys
from cli_runs import optnav_subprocess
from optnav.config import validate
from optnav.sweep.study import TuneConfig
from optnav.sweep.tune import run_tune
run_tune(validate(TuneConfig, {cfg!r}), {out!r}, run_fn=sweep_toys.toy_run, workers=2, progress=False)
"""


def test_sigkill_then_restart_has_each_run_exactly_once(tmp_path):
    out = tmp_path / "killed"
    raw = {**TOY, "sampler": "tpe", "n_trials": 8, "n_startup": 4}
    cfg = validate(TuneConfig, raw)
    env = helpers_env(OPTNAV_TOY_SLEEP="0.25")
    n_done = sweep_toys.kill_after_parts(KILL_TUNE.format(helpers=str(HELPERS), cfg=raw, out=str(out)), env, out / RUNS_DIR, 5, 90)
    assert 5 <= n_done < 16, n_done
    trials, summary = run_tune(cfg, out, run_fn=sweep_toys.toy_run, workers=2, progress=False)
    assert summary.n_evaluated == 8 and summary.n_runs_new == 16 - n_done  # what was done is not repeated
    _each_run_once(out, cfg)
    assert (trials["state"] == "COMPLETE").all() and len(trials) == 8  # (a kill inside an ask leaves a gap in the numbers)


# ---- a point asked again, the GP's noise -----------------------------------------------------

# four points in all: eight random candidates must repeat some
FOUR = {"sampler": "random", "n_trials": 8, "space": {"vehicle.wheelbase": {"choices": [0.6, 0.7]}, "field.row_spacing": {"choices": [0.9, 1.0]}}}


def test_a_point_asked_again_is_told_its_earlier_runs_and_runs_nothing(cluster, tmp_path):
    cfg = toy(**FOUR)
    out = tmp_path / "r"
    trials, summary = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    keys = ["vehicle.wheelbase", "field.row_spacing"]
    distinct = trials.drop_duplicates(keys)
    assert summary.n_evaluated == 8 and summary.n_repeats == 8 - len(distinct) >= 1, trials
    # one run per (distinct point, seed): a repeat spent none, and the runs column counts what was spent
    table = pd.read_parquet(out / RESULTS_FILE)
    assert len(table) == summary.n_runs == summary.n_runs_new == 2 * len(distinct) and table["run_id"].is_unique
    assert sorted(table["trial"].unique()) == sorted(distinct["trial"])
    assert trials["runs"].tolist() == (2 * (~trials["repeat_of"].notna())).astype(float).tolist()  # per candidate
    assert trials["runs_total"].tolist() == (2 * (~trials["repeat_of"].notna()).cumsum()).astype(float).tolist()
    first = distinct.set_index(keys)["trial"]
    for _, t in trials[trials["repeat_of"].notna()].iterrows():
        same = trials.set_index("trial").loc[int(t["repeat_of"])]
        assert int(t["repeat_of"]) == first[(t[keys[0]], t[keys[1]])] < t["trial"]
        assert t["value"] == same["value"] and t["feasible"] == same["feasible"]
    study = open_study(out, cfg, create=False)
    rep = next(ft for ft in study.trials if ft.user_attrs.get("repeat_of") is not None)
    assert rep.user_attrs["run_ids"] == study.trials[rep.user_attrs["repeat_of"]].user_attrs["run_ids"]
    assert "repeated an earlier one's parameters" in summary.line()
    # resumed at run boundaries it asks and tells the same (repeats included) as the uninterrupted study
    cut = tmp_path / "cut"
    for max_runs in (3, 1, 2, None):
        run_tune(cfg, cut, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False, max_runs=max_runs)
    again = pd.read_csv(cut / "trials.csv")
    cols = ["trial", "state", "value", *keys, "repeat_of", "runs"]
    pd.testing.assert_frame_equal(again[cols], trials[cols].reset_index(drop=True), check_dtype=False)
    assert len(pd.read_parquet(cut / RESULTS_FILE)) == len(table)


def test_a_repeat_killed_between_its_ask_and_its_tell_is_told_at_the_restart_without_a_run(cluster, tmp_path):
    cfg = toy(**{**FOUR, "n_trials": 2, "enqueue": [{"vehicle.wheelbase": 0.6, "field.row_spacing": 1.0}]})
    out = tmp_path / "k"
    run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False, n_trials=1)
    study = open_study(out, cfg, create=False)
    study.enqueue_trial({"vehicle.wheelbase": 0.6, "field.row_spacing": 1.0})
    study.ask(cfg.distributions())  # what a kill right after the ask of a repeat leaves: a RUNNING trial
    trials, summary = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    assert summary.n_evaluated == 2 and summary.n_runs_new == 0 and summary.n_repeats == 1 and summary.n_runs == 2
    assert trials["repeat_of"].tolist()[1] == 0 and trials["value"].nunique() == 1
    assert len(pd.read_parquet(out / RESULTS_FILE)) == 2


def test_deterministic_objective_reaches_the_gp_and_keeps_old_fingerprints():
    from optnav.sweep.optuna_study import make_sampler

    assert make_sampler(toy(deterministic_objective=True), 0)._deterministic is True
    assert make_sampler(toy(), 0)._deterministic is False
    # a study folder written before the key existed keeps its fingerprint; setting the key changes it
    assert toy().fingerprint() == toy(deterministic_objective=False).fingerprint() != toy(deterministic_objective=True).fingerprint()


def test_a_gp_that_has_converged_on_a_corner_asks_it_again_and_spends_no_run(cluster, tmp_path):
    """The toy bowl's minimum on a corner of the box: the GP (noise modelled, as Optuna's default)
    asks the corner again once it has it; those candidates are told its value and run nothing."""
    cfg = toy(n_trials=12, n_startup=3, seeds=[3], space={"vehicle.wheelbase": {"low": 0.7, "high": 0.8}, "field.row_spacing": {"low": 1.0, "high": 1.3}})
    out = tmp_path / "corner"
    trials, summary = run_tune(cfg, out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    corner = trials[(trials["vehicle.wheelbase"] == 0.7) & (trials["field.row_spacing"] == 1.0)]
    assert len(corner) >= 2 and corner["repeat_of"].iloc[1:].eq(corner["trial"].iloc[0]).all()
    assert summary.n_repeats >= 1 and summary.n_evaluated == 12
    assert len(pd.read_parquet(out / RESULTS_FILE)) == summary.n_runs == summary.n_runs_new == 12 - summary.n_repeats


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"bogus": 1}, "unknown key 'bogus'"),
        ({"space": {"vehicle.wheelbase": {"low": 0.7, "high": 0.7}}}, "empty range"),
        ({"space": {"vehicle.wheelbase": {"low": 0.8, "high": 0.6}}}, "low <= high"),
        ({"space": {"controller.kind": {"choices": ["reference"]}}}, "at least two different choices"),
        ({"space": {}}, "space"),
        ({"space": {"field.n_plots": {"low": 1, "high": 2.5, "integer": True}}}, "integer bounds"),
        ({"objective": None}, "objective"),
        ({"objective": {"metric": "x", "direction": "maximize", "target": 1.0}}, "direction must be 'minimize'"),
        ({"objective": [{"metric": "a"}, {"metric": "b"}, {"metric": "c"}]}, "at most 2"),
        ({"constraints": [{"metric": "crop_contacts"}]}, "needs min or max"),
        ({"constraints": [{"metric": "crop_contacts", "min": 2, "max": 1}]}, "min <= max"),
        ({"set": {"vehicle.wheelbase": 0.7}}, "both searched in \\[space\\] and fixed in \\[set\\]"),
        ({"enqueue": [{"vehicle.wheelbase": 0.7}]}, "'field.row_spacing' is missing"),
        ({"enqueue": [{"vehicle.wheelbase": 0.9, "field.row_spacing": 1.0}]}, "vehicle.wheelbase = 0.9 is outside"),
        ({"n_trials": 0}, "n_trials"),
        ({"sampler": "bayes"}, "sampler"),
        ({"sampler": "tpe", "deterministic_objective": True}, "deterministic_objective is a setting of the 'gp' sampler"),
        ({"deterministic_objective": "yes please"}, "deterministic_objective"),
    ],
)
def test_bad_study_files_are_refused(changes, needle):
    with pytest.raises(ConfigError, match=needle):
        toy(**changes)


@pytest.mark.skipif(__import__("importlib.util").util.find_spec("cmaes") is not None, reason="cmaes is installed")
def test_cmaes_without_its_package_is_refused_by_name():
    with pytest.raises(ConfigError, match="needs the Python package 'cmaes'"):
        toy(sampler="cmaes")


@pytest.mark.parametrize(
    "space, needle",
    [
        ({"vehicle.wheelbse": {"low": 0.6, "high": 0.7}}, "unknown key 'vehicle.wheelbse'"),
        ({"vehicle.wheelbase": {"low": 0.6, "high": 0.9}}, r"candidate \[vehicle.wheelbase=0.9\].*vehicle.length"),
        ({"controller.kind": {"choices": ["reference", "warp_drive"]}}, "warp_drive"),
    ],
)
def test_a_space_the_scenario_refuses_stops_the_study_before_anything_is_written(tmp_path, space, needle):
    cfg = toy(space=space)
    with pytest.raises(ConfigError, match=needle):
        validate_space(cfg, base_dict_for(cfg.base))
    with pytest.raises(ConfigError, match=needle):
        run_tune(cfg, tmp_path / "out", run_fn=sweep_toys.toy_run, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"objective": {"metric": "lateral_mean"}}, "objective metric 'lateral_mean' is not reported by the runs; did you mean 'lateral_mean_cm'"),
        ({"constraints": [{"metric": "crop_contact", "max": 0}]}, "constraint metric 'crop_contact' is not reported"),
        ({"objective": {"metric": "rows"}}, "objective metric 'rows' is not reported"),
    ],
)
def test_a_metric_no_run_reports_stops_the_study_at_the_first_result(cluster, tmp_path, changes, needle):
    out = tmp_path / "m"
    with pytest.raises(ConfigError, match=needle):
        run_tune(toy(**changes), out, run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    table = pd.read_parquet(out / RESULTS_FILE) if (out / RESULTS_FILE).exists() else pd.concat(pd.read_parquet(p) for p in (out / RUNS_DIR).glob("*.parquet"))
    assert 1 <= len(table) <= 2  # it stopped at once; the run it did is kept


def test_a_folder_of_another_study_or_a_sweep_is_refused(cluster, tmp_path):
    cfg = toy(sampler="random", n_trials=2, seeds=[0])
    run_tune(cfg, tmp_path / "st", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    other = toy(sampler="random", n_trials=2, seeds=[0], space={"vehicle.wheelbase": {"low": 0.6, "high": 0.8}})
    with pytest.raises(ConfigError, match="holds a study with another"):
        run_tune(other, tmp_path / "st", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    sweep = validate(SweepConfig, {"base": "default", "seeds": 1, "grid": {"vehicle.wheelbase": [0.7]}, "keep_artifacts": False})
    run_sweep(sweep, tmp_path / "sw", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    with pytest.raises(ConfigError, match="holds a sweep"):
        run_tune(cfg, tmp_path / "sw", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return optnav_subprocess("tune", *args, timeout=180, env=helpers_env())


@pytest.mark.parametrize(
    "body, needle",
    [
        ('[space]\n"vehicle.wheelbase" = { low = 0.8, high = 0.6 }\n[objective]\nmetric = "x"\n', "low <= high"),
        ('[space]\n"vehicle.wheelbse" = { low = 0.6, high = 0.7 }\n[objective]\nmetric = "x"\n', "unknown key 'vehicle.wheelbse'"),
        ('bogus = 1\n[space]\n"vehicle.wheelbase" = { low = 0.6, high = 0.7 }\n[objective]\nmetric = "x"\n', "unknown key 'bogus'"),
        ('deterministic_objective = true\n[space]\n"vehicle.wheelbase" = { low = 0.6, high = 0.7 }\n[objective]\nmetric = "x"\n',
         "deterministic_objective is a setting of the 'gp' sampler; this study's sampler is 'tpe'"),
    ],
)
def test_cli_refuses_bad_input_with_one_line_and_writes_nothing(tmp_path, body, needle):
    study = tmp_path / "bad.toml"
    study.write_text('base = "default"\nseeds = 1\nn_trials = 2\n' + body)
    r = _cli(str(study), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and needle in r.stderr and r.stderr.startswith("optnav: error: ")
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_cli_runs_a_real_study_and_stops_on_a_misspelt_metric(tmp_path):
    study = tmp_path / "tiny.toml"
    head = (
        'name = "tiny"\nbase = "default"\nseeds = 1\nn_trials = 2\nsampler = "random"\nkeep_artifacts = false\n'
        '[set]\n"field.row_length" = 6.0\n"route.n_paths" = 2\n"sim.progress" = false\n'
        '[space]\n"route.speed" = { low = 0.6, high = 0.9 }\n'
    )
    study.write_text(head + '[objective]\nmetric = "lateral_error_mean_cm"\n')
    r = _cli(str(study), "--out", str(tmp_path / "ok"), "--workers", "1", "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "study 'tiny': 2/2 candidates (2 complete, 0 failed, 0 infeasible) = 2 runs (2 new, 0 reused)" in r.stdout
    trials = pd.read_csv(tmp_path / "ok" / "trials.csv")
    table = pd.read_parquet(tmp_path / "ok" / RESULTS_FILE)
    assert trials["value"].tolist() == table.sort_values("trial")["metric.lateral_error_mean_cm"].tolist()
    assert trials["route.speed"].between(0.6, 0.9).all()

    study.write_text(head + '[objective]\nmetric = "lateral_eror_mean_cm"\n')
    r = _cli(str(study), "--out", str(tmp_path / "typo"), "--workers", "1", "--no-progress")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "objective metric 'lateral_eror_mean_cm' is not reported by the runs; did you mean 'lateral_error_mean_cm'" in r.stderr


# ---- without running ------------------------------------------------------------------------


def test_dry_run_lists_the_space_and_the_candidates_the_run_will_ask(cluster, tmp_path, capsys):
    cfg = toy(sampler="tpe", n_startup=4, n_trials=5, start_from_base=True)
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "toy"\nbase = "default"\nseeds = [3, 7]\nn_trials = 5\nsampler = "tpe"\nn_startup = 4\nparallel = 1\n'
        'start_from_base = true\nkeep_artifacts = false\n[set]\n"route.n_paths" = 2\n'
        '[space]\n"vehicle.wheelbase" = { low = 0.55, high = 0.8 }\n"field.row_spacing" = { low = 0.8, high = 1.3 }\n'
        # a metric the real experiment reports: the dry run probes it (the toy run below reports its own)
        '[objective]\nmetric = "lateral_error_mean_cm"\n'
    )
    assert optnav_main(["tune", str(path), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "5 candidates x 2 seeds [3, 7] = 10 runs" in text and "vehicle.wheelbase  float [0.55, 0.8]" in text
    assert "the first 4 candidates" in text and "minimize mean over seeds of lateral_error_mean_cm" in text
    first = first_candidates(cfg, base_dict_for("default"))
    assert first[0] == {"vehicle.wheelbase": 0.75, "field.row_spacing": 0.97}  # the default scenario's own values
    trials, _ = run_tune(cfg, tmp_path / "run", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    asked = trials[["vehicle.wheelbase", "field.row_spacing"]].to_dict("records")[:4]
    assert asked == first
    for params in first:
        assert f"vehicle.wheelbase={params['vehicle.wheelbase']:.6g}" in text
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("study", ["tune_pure_pursuit", "tune_nmpc", "tune_dwa", "calibrate_field"])
def test_shipped_studies_validate(study, capsys):
    assert optnav_main(["tune", str(ROOT / "studies" / f"{study}.toml"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "space valid" in out and "the first" in out


def test_tune_pure_pursuit_searches_the_grid_sweeps_box_with_its_seeds_and_set():
    from optnav.sweep.design import load_sweep
    from optnav.sweep.study import load_tune

    grid, _ = load_sweep(ROOT / "studies" / "sweep_pure_pursuit.toml")
    tune, _ = load_tune(ROOT / "studies" / "tune_pure_pursuit.toml")
    assert tune.base == grid.base and tune.seeds == grid.seeds and tune.set == grid.set
    assert set(tune.space) == set(grid.grid)
    for key, values in grid.grid.items():
        assert (tune.space[key].low, tune.space[key].high) == (min(values), max(values))
    assert tune.n_trials * len(tune.seeds) <= 20


# ---- scoring a grid, two objectives, figures ------------------------------------------------


def test_score_table_scores_a_sweep_grid_with_the_studys_objective(cluster, tmp_path):
    sweep = validate(SweepConfig, {"base": "default", "seeds": [3, 7], "set": {"route.n_paths": 2}, "keep_artifacts": False,
                                   "grid": {"vehicle.wheelbase": [0.55, 0.7], "field.row_spacing": [1.0, 2.0]}})
    table, _ = run_sweep(sweep, tmp_path / "g", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    scored = score_table(toy(constraints=[{"metric": "crop_contacts", "max": 0}]), table)
    assert len(scored) == 4 and scored["runs"].eq(2).all()
    best = scored.iloc[0]
    assert (best["vehicle.wheelbase"], best["field.row_spacing"]) == (0.7, 1.0) and bool(best["feasible"])
    assert best["value"] == pytest.approx(np.mean([noise(3), noise(7)]), abs=1e-12)
    assert scored[scored["field.row_spacing"] == 2.0]["error"].str.contains("toy failure").all()
    short = scored[(scored["vehicle.wheelbase"] == 0.55) & (scored["field.row_spacing"] == 1.0)].iloc[0]  # 1 contact
    assert not short["feasible"] and short["value"] == pytest.approx(100 * 0.15**2 + np.mean([noise(3), noise(7)]))


def test_two_objectives_give_a_pareto_front_and_its_figure(cluster, tmp_path):
    from optnav.sweep.report import plot_dir

    cfg = toy(
        sampler="tpe", n_trials=10, n_startup=5, seeds=[0],
        objective=[{"metric": "lateral_mean_cm"}, {"metric": "rows.lateral_mean_cm", "direction": "maximize"}],
    )
    trials, summary = run_tune(cfg, tmp_path / "mo", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    assert {"value_0", "value_1", "pareto"} <= set(trials.columns) and len(summary.best) == trials["pareto"].sum() >= 1
    done = trials[trials["state"] == "COMPLETE"]
    for _, p in done[done["pareto"]].iterrows():  # nothing complete dominates a front member
        dominated = (done["value_0"] <= p["value_0"]) & (done["value_1"] >= p["value_1"]) & ((done["value_0"] < p["value_0"]) | (done["value_1"] > p["value_1"]))
        assert not dominated.any()
    files = {f.name for f in plot_dir(tmp_path / "mo")}
    assert {"pareto_front.pdf", "pareto_front.png", "history_value_0.pdf", "history_value_1.pdf", "slices_value_0.png", "importances_value_0.pdf"} <= files


def test_optnav_plot_cli_draws_a_study_folder(cluster, tmp_path):
    run_tune(toy(sampler="random", n_trials=3, seeds=[0]), tmp_path / "p", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    r = subprocess.run([sys.executable, "-m", "optnav.cli", "plot", str(tmp_path / "p")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "history_value.png" in r.stdout and "slices_value.pdf" in r.stdout and (tmp_path / "p" / "figures" / "history_value.pdf").exists()


def test_history_figure_draws_each_value_and_the_best_so_far():
    from optnav.figures import optimisation_history, param_importances, slice_plots

    trials = pd.DataFrame({
        "trial": [0, 1, 2, 3, 4],
        "state": ["COMPLETE", "COMPLETE", "FAIL", "COMPLETE", "COMPLETE"],
        "value": [3.0, 1.0, np.nan, 0.5, 2.0],
        "feasible": [True, True, False, False, True],
        "runs": [2, 4, 6, 8, 10],
        "best_so_far": [3.0, 1.0, 1.0, 1.0, 1.0],
        "a.b": [0.1, 0.2, 0.3, 0.4, 0.5],
        "c": ["x", "y", "x", "y", "x"],
    })
    fig = optimisation_history(trials, reference={"grid best": 0.8})
    ax = fig.axes[0]
    step = [l for l in ax.lines if l.get_label() == "best so far"][0]
    assert list(step.get_xdata()) == [2, 4, 6, 8, 10] and list(step.get_ydata()) == [3.0, 1.0, 1.0, 1.0, 1.0]
    assert [l for l in ax.lines if l.get_label() == "grid best"][0].get_ydata()[0] == 0.8
    filled, hollow = ax.collections[0], ax.collections[1]
    assert len(filled.get_offsets()) == 3 and len(hollow.get_offsets()) == 1  # the failed one is not drawn
    fig = slice_plots(trials, ["a.b", "c"], log={"a.b": True})
    assert [a.get_xlabel() for a in fig.axes[:2]] == ["a.b", "c"] and fig.axes[0].get_xscale() == "log"
    fig = param_importances({"a.b": 0.7, "c": 0.3})
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["c", "a.b"]


def _study_script():
    import importlib.util

    spec = importlib.util.spec_from_file_location("tune_pure_pursuit_script", ROOT / "studies" / "tune_pure_pursuit.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_comparison_table_has_rows_when_nothing_is_feasible(cluster, tmp_path):
    # studies/tune_pure_pursuit.py crashed (IndexError on the study's best) when no candidate met
    # the constraints, as on the calibrated paper-gps field; its rows now say so instead
    script = _study_script()
    never = [{"metric": "crop_contacts", "max": -1}]  # no run has fewer than 0 contacts
    sweep = validate(SweepConfig, {"base": "default", "seeds": [3, 7], "set": {"route.n_paths": 2}, "keep_artifacts": False,
                                   "grid": {"vehicle.wheelbase": [0.6, 0.7], "field.row_spacing": [1.0, 1.1]}})
    table, _ = run_sweep(sweep, tmp_path / "g", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    cfg = toy(sampler="random", n_trials=3, constraints=never)
    scored = score_table(cfg, table)
    keys = ("vehicle.wheelbase", "field.row_spacing")
    row = script.grid_row(scored, len(table), keys)
    assert row["feasible points"] == "0/4" and row["best value [cm]"] is None and row["runs"] == 8
    trials, summary = run_tune(cfg, tmp_path / "t", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    row = script.study_row("t", trials, summary, scored.iloc[0], keys)
    assert row["feasible points"] == "0/3" and row["best value [cm]"] is None and row["runs"] == 6
    assert np.isnan(row["best within 20 runs [cm]"]) and row["runs to reach the grid's best"] is None
    # feasible: the same row gives the study's best and when it reached the grid's
    free = toy(sampler="random", n_trials=3)
    scored = score_table(free, table)
    trials, summary = run_tune(free, tmp_path / "f", run_fn=sweep_toys.toy_run, scheduler=cluster, progress=False)
    row = script.study_row("f", trials, summary, scored.iloc[0], keys)
    assert row["best value [cm]"] == pytest.approx(summary.best[0]["values"][0]) and row["feasible points"] == "3/3"
    assert row["best within 20 runs [cm]"] == pytest.approx(trials["best_so_far"].min())
    assert row["at lookahead / speed_gain"] == " / ".join(f"{summary.best[0]['params'][k]:.4g}" for k in keys)


def test_history_figure_of_a_study_with_no_feasible_candidate_has_no_empty_legend_entries():
    from optnav.figures import optimisation_history

    trials = pd.DataFrame({
        "trial": [0, 1, 2], "state": ["COMPLETE"] * 3, "value": [12.4, 28.0, 19.8],
        "feasible": [False] * 3, "runs": [3, 6, 9], "best_so_far": [np.nan] * 3,
    })
    ax = optimisation_history(trials, reference={"grid's best": 16.7}).axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["infeasible", "grid's best"]
    assert len(ax.collections) == 1 and len(ax.collections[0].get_offsets()) == 3  # the hollow ones only


def test_comparison_table_reports_the_plants_run_over_at_a_point():
    script = _study_script()
    keys = ("vehicle.wheelbase", "field.row_spacing")
    table = pd.DataFrame({"vehicle.wheelbase": [0.6, 0.6, 0.7], "field.row_spacing": [1.0, 1.0, 1.0], "metric.plants_run_over": [3, 5, 9]})
    assert script.plants_run_over(table, {"vehicle.wheelbase": 0.6, "field.row_spacing": 1.0}, keys) == 4.0
    assert script.plants_run_over(table, {"vehicle.wheelbase": 0.8, "field.row_spacing": 1.0}, keys) is None
    assert script.plants_run_over(table.drop(columns="metric.plants_run_over"), {"vehicle.wheelbase": 0.6, "field.row_spacing": 1.0}, keys) is None
    assert script.plants_run_over(table, None, keys) is None
