"""Sweep engine: design, up-front validation, the Parquet table, failures, SIGKILL + restart."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.config import ConfigError, validate
from optnav.sweep.engine import run_sweep
from optnav.sweep.table import RESULTS_FILE, RUNS_DIR, consolidate, flatten_metrics, load_results
from optnav.sweep.design import SweepConfig, run_id_for, validate_points

import sweep_toys
from repo_paths import HELPERS, helpers_env

TOY = {
    "name": "toy",
    "base": "default",
    "seeds": 3,
    "set": {"route.n_paths": 2},
    "grid": {"vehicle": {"wheelbase": [0.6, 0.7, 0.8]}, "field.row_spacing": [0.9, 1.0, 2.0]},
}


def toy_cfg(**changes) -> SweepConfig:
    return validate(SweepConfig, {**TOY, **changes})


# ---- the design -----------------------------------------------------------------------------


def test_grid_design_is_the_full_factorial_times_seeds():
    cfg = toy_cfg()
    assert cfg.swept_keys == ["vehicle.wheelbase", "field.row_spacing"]  # TOML dotted keys flattened
    specs = cfg.runs()
    assert len(specs) == 3 * 3 * 3
    assert [s.index for s in specs] == list(range(27))
    assert len({s.run_id for s in specs}) == 27
    s = specs[4]  # wheelbase 0.6, row_spacing 1.0, seed 1
    assert s.values == {"vehicle.wheelbase": 0.6, "field.row_spacing": 1.0} and s.seed == 1
    assert s.scenario["vehicle"]["wheelbase"] == 0.6 and s.scenario["field"]["row_spacing"] == 1.0
    assert s.scenario["seed"] == 1 and s.scenario["route"]["n_paths"] == 2
    assert s.scenario["experiment"]["trials"] == 1  # one trial per run unless the sweep says so
    assert s.scenario["experiment"]["plots"] is False  # runs skip their own figures unless asked


def test_run_id_is_stable_and_order_independent():
    a = run_id_for(None, {"a.b": 1.5, "c": "x"}, 3)
    assert a == run_id_for(None, {"c": "x", "a.b": 1.5}, 3)
    assert a != run_id_for(None, {"a.b": 1.5, "c": "x"}, 4)
    assert a != run_id_for("nmpc", {"a.b": 1.5, "c": "x"}, 3)
    assert a == "2cf8e3f0ac970877"  # a hash of the content, not of Python's hash seed
    # the same value in another process gives the same id
    out = subprocess.run(
        [sys.executable, "-c", "from optnav.sweep.design import run_id_for; print(run_id_for(None, {'c': 'x', 'a.b': 1.5}, 3))"],
        capture_output=True, text=True, check=True, env={**os.environ, "PYTHONHASHSEED": "123"},
    )
    assert out.stdout.strip() == a


def test_variants_cross_the_design_and_may_start_from_their_own_base(tmp_path):
    (tmp_path / "wide.toml").write_text('base = "default"\n[field]\nrow_spacing = 1.1\n')
    cfg = validate(
        SweepConfig,
        {
            "seeds": [0, 1],
            "grid": {"vehicle.wheelbase": [0.6, 0.7]},
            "variants": {
                "narrow": {"base": "default", "field": {"row_spacing": 0.9}},
                "wide": {"base": "wide.toml"},
            },
        },
    )
    specs = cfg.runs(root=tmp_path)
    assert len(specs) == 2 * 2 * 2
    spacing = {(s.variant, s.values["vehicle.wheelbase"], s.seed): s.scenario["field"]["row_spacing"] for s in specs}
    assert {v for (var, _, _), v in spacing.items() if var == "narrow"} == {0.9}
    assert {v for (var, _, _), v in spacing.items() if var == "wide"} == {1.1}
    assert "base" not in specs[0].scenario
    validate_points(cfg, specs)
    with pytest.raises(ConfigError, match="needs a base scenario"):
        validate(SweepConfig, {"seeds": 1, "variants": {"a": {"base": "default"}, "b": {"seed": 1}}})


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.lists(st.floats(0.6, 0.8, allow_nan=False), min_size=1, max_size=4, unique=True), min_size=1, max_size=3),
    st.lists(st.integers(0, 2**31 - 1), min_size=1, max_size=4, unique=True),
)
def test_any_grid_gives_product_times_seeds_unique_stable_ids(value_lists, seeds):
    keys = ["vehicle.wheelbase", "vehicle.track_width", "field.row_spacing"][: len(value_lists)]
    cfg = validate(SweepConfig, {"base": "default", "seeds": seeds, "grid": dict(zip(keys, value_lists))})
    pts = cfg.points()
    assert len(pts) == int(np.prod([len(v) for v in value_lists]))
    ids = [run_id_for(None, p, s) for p in pts for s in seeds]
    assert len(set(ids)) == len(ids)
    # the same point in another key order has the same id (the id is of content, not order)
    assert [run_id_for(None, dict(reversed(list(p.items()))), seeds[0]) for p in pts] == [run_id_for(None, p, seeds[0]) for p in pts]


def test_random_design_is_seeded_and_in_range():
    cfg = validate(
        SweepConfig,
        {
            "base": "default",
            "seeds": [5, 6],
            "random": {
                "n": 50,
                "seed": 7,
                "params": {
                    "vehicle.wheelbase": {"low": 0.6, "high": 0.9},
                    "field": {"row_spacing": {"low": 0.8, "high": 1.2, "log": True}},
                    "field.n_plots": {"low": 1, "high": 3, "integer": True},
                    "controller.kind": {"choices": ["reference"]},
                },
            },
        },
    )
    pts = cfg.points()
    assert len(pts) == 50 and pts == cfg.points()  # same seed → same design
    wb = np.array([p["vehicle.wheelbase"] for p in pts])
    rs = np.array([p["field.row_spacing"] for p in pts])
    assert wb.min() >= 0.6 and wb.max() <= 0.9 and rs.min() >= 0.8 and rs.max() <= 1.2
    assert {p["field.n_plots"] for p in pts} <= {1, 2, 3} and all(isinstance(p["field.n_plots"], int) for p in pts)
    assert len(cfg.runs()) == 100
    other = validate(SweepConfig, {**cfg.model_dump(), "random": {**cfg.random.model_dump(), "seed": 8}})
    assert other.points() != pts


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"seeds": 0}, "seeds"),
        ({"seeds": [1, 1]}, "repeat"),
        ({"grid": {"vehicle.wheelbase": []}}, "no values"),
        ({"random": {"n": 3, "params": {"vehicle.wheelbase": {"low": 2, "high": 1}}}}, "low <= high"),
        ({"set": {"vehicle.wheelbase": 0.7}}, "both swept and fixed"),
        ({"bogus": 1}, "unknown key 'bogus'"),
    ],
)
def test_bad_sweep_files_are_refused(changes, needle):
    with pytest.raises(ConfigError, match=needle):
        toy_cfg(**changes)


@pytest.mark.parametrize(
    "grid, needle",
    [
        ({"vehicle.wheelbase": [0.7, -1.0]}, r"design point \[vehicle.wheelbase=-1.0\]: key 'vehicle.wheelbase'"),
        ({"vehicle.wheelbse": [0.7]}, "unknown key 'vehicle.wheelbse'"),
        ({"route.turn_radius": [1.0, 0.2]}, "turn_radius"),
    ],
)
def test_bad_design_points_stop_the_sweep_before_any_run(tmp_path, grid, needle):
    cfg = toy_cfg(grid=grid)
    with pytest.raises(ConfigError, match=needle):
        validate_points(cfg, cfg.runs())
    with pytest.raises(ConfigError, match=needle):
        run_sweep(cfg, tmp_path / "out", run_fn=sweep_toys.toy_run, progress=False)
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


def test_flatten_metrics_keeps_scalars_and_drops_lists():
    m = {"a": 1.5, "b": {"c": 2, "d": None}, "trials": [{"a": 1}], "ok": True, "name": "x", "n": np.float64(3.0)}
    assert flatten_metrics(m) == {"a": 1.5, "b.c": 2, "b.d": None, "ok": True, "name": "x", "n": 3.0}


# ---- running it -----------------------------------------------------------------------------


def test_sweep_table_has_one_row_per_run_with_values_seed_metrics_and_failures(tmp_path):
    out = tmp_path / "sweep"
    table, summary = run_sweep(toy_cfg(), out, run_fn=sweep_toys.toy_run, workers=2, progress=False)
    assert summary.n_total == summary.n_run == 27 and summary.n_failed == 9 and summary.n_ok == 18
    assert summary.runs_per_min > 0 and summary.wall_s > 0
    disk = pd.read_parquet(out / RESULTS_FILE)
    pd.testing.assert_frame_equal(disk, table)
    assert len(table) == 27 and table["run_id"].is_unique
    assert list(table["index"]) == list(range(27))
    for col in ["run_id", "seed", "status", "error", "wall_s", "vehicle.wheelbase", "field.row_spacing", "metric.lateral_mean_cm", "metric.rows.lateral_mean_cm"]:
        assert col in table.columns, col
    assert "metric.trials" not in table.columns  # per-trial lists stay in the run's own metrics.json
    ok = table[table["status"] == "ok"]
    expected = [
        100 * ((r["vehicle.wheelbase"] - 0.7) ** 2 + (r["field.row_spacing"] - 1.0) ** 2) + np.random.default_rng(int(r["seed"])).normal(0, 0.01)
        for _, r in ok.iterrows()
    ]
    np.testing.assert_allclose(ok["metric.lateral_mean_cm"], expected, rtol=1e-12)
    assert (ok["metric.trials_count"] == 1).all()
    failed = table[table["status"] == "failed"]
    assert (failed["field.row_spacing"] == 2.0).all() and len(failed) == 9
    assert failed["error"].str.contains("ValueError: toy failure: row_spacing 2.0 > 1.5").all()
    assert failed["metric.lateral_mean_cm"].isna().all()
    info = json.loads((out / "sweep.json").read_text())
    assert info["n_run"] == 27 and info["runs_per_min"] == pytest.approx(summary.runs_per_min)
    assert (out / "artifacts" / ok["run_id"].iloc[0] / "metrics.json").exists()

    # started again: nothing to do, the table is unchanged
    again, s2 = run_sweep(toy_cfg(), out, run_fn=sweep_toys.toy_run, progress=False)
    assert s2.n_run == 0 and s2.n_skipped == 27
    pd.testing.assert_frame_equal(again.drop(columns="finished_at"), table.drop(columns="finished_at"))

    # a grown grid reuses the runs it shares with the old one; failed runs run again only when asked
    bigger = toy_cfg(grid={"vehicle.wheelbase": [0.6, 0.65, 0.7, 0.8], "field.row_spacing": [0.9, 1.0, 2.0]})
    grown, s3 = run_sweep(bigger, out, run_fn=sweep_toys.toy_run, retry_failed=True, progress=False)
    assert s3.n_skipped == 18 and s3.n_run == 9 + 9 and s3.n_failed == 9 + 3
    assert len(grown) == 36 and grown["run_id"].is_unique and list(grown["index"]) == list(range(36))

    # a folder of another base sweep is refused
    with pytest.raises(ConfigError, match="different base"):
        run_sweep(toy_cfg(set={"route.n_paths": 3}), out, run_fn=sweep_toys.toy_run, progress=False)


def test_a_run_whose_base_scenario_changed_is_run_again_not_reused(tmp_path):
    """The run id names the point and seed; the base file it started from may change under the same
    name (a re-calibrated field). A resumed sweep runs those points again instead of mixing in results
    of the old scenario; an unchanged base is still reused."""
    base = tmp_path / "base.toml"
    base.write_text('name = "b"\nbase = "default"\n[vehicle]\nwheelbase = 0.7\n')
    cfg = toy_cfg(base=str(base), grid={"field.row_spacing": [0.9, 1.0]}, seeds=1)
    out = tmp_path / "sweep"
    first, s1 = run_sweep(cfg, out, run_fn=sweep_toys.toy_run, workers=1, progress=False)
    assert s1.n_run == 2 and first["scenario_digest"].notna().all()
    _, s2 = run_sweep(cfg, out, run_fn=sweep_toys.toy_run, workers=1, progress=False)
    assert (s2.n_run, s2.n_skipped) == (0, 2)
    base.write_text('name = "b"\nbase = "default"\n[vehicle]\nwheelbase = 0.8\n')  # same name, new content
    again, s3 = run_sweep(cfg, out, run_fn=sweep_toys.toy_run, workers=1, progress=False)
    assert (s3.n_run, s3.n_skipped) == (2, 0)
    assert set(again["scenario_digest"]).isdisjoint(first["scenario_digest"])
    # the toy's error depends on the wheelbase: the table holds the new base's numbers, not the old
    assert not np.allclose(again.sort_values("run_id")["metric.lateral_mean_cm"], first.sort_values("run_id")["metric.lateral_mean_cm"])


def test_consolidate_ignores_partial_temp_files_and_keeps_the_newest_part(tmp_path):
    runs = tmp_path / RUNS_DIR
    runs.mkdir()
    base = {"index": 0, "variant": None, "seed": 0, "error": None, "wall_s": 1.0, "worker": "w"}
    pd.DataFrame([{**base, "run_id": "a", "status": "failed", "finished_at": 1.0}]).to_parquet(runs / "a.parquet")
    pd.DataFrame([{**base, "run_id": "b", "status": "ok", "finished_at": 2.0, "metric.x": 3.0}]).to_parquet(runs / "b.parquet")
    (runs / ".c.123.tmp").write_bytes(b"PAR1 half a file")
    (runs / "d.parquet").write_bytes(b"not parquet")  # damaged outside the engine: skipped (to be rerun), kept
    df = consolidate(tmp_path)
    assert sorted(df["run_id"]) == ["a", "b"]
    assert (runs / "d.parquet").read_bytes() == b"not parquet"  # reading never deletes (issue 15)
    assert load_results(tmp_path)["metric.x"].dropna().tolist() == [3.0]


KILL_SWEEP = """
import sys
sys.path.insert(0, {helpers!r})
import sweep_toys
from optnav.sweep.engine import run_sweep
from optnav.config import validate
from optnav.sweep.design import SweepConfig
cfg = validate(SweepConfig, {cfg!r})
run_sweep(cfg, {out!r}, run_fn=sweep_toys.toy_run, workers=2, progress=False)
"""


def test_sigkill_halfway_then_restart_has_each_run_exactly_once(tmp_path):
    out = tmp_path / "killed"
    cfg = {**TOY, "grid": {"vehicle.wheelbase": [0.55, 0.6, 0.65, 0.7, 0.75, 0.8], "field.row_spacing": [0.9, 1.0]}, "seeds": [0, 1]}
    n_total = 24
    env = helpers_env(OPTNAV_TOY_SLEEP="0.25")
    n_done = sweep_toys.kill_after_parts(KILL_SWEEP.format(helpers=str(HELPERS), cfg=cfg, out=str(out)), env, out / RUNS_DIR, 6, 60)
    assert 6 <= n_done < n_total, n_done  # killed halfway

    table, summary = run_sweep(validate(SweepConfig, cfg), out, run_fn=sweep_toys.toy_run, workers=2, progress=False)
    assert summary.n_skipped >= n_done and summary.n_skipped + summary.n_run == n_total
    assert len(table) == n_total and table["run_id"].is_unique
    specs = validate(SweepConfig, cfg).runs()
    assert set(table["run_id"]) == {s.run_id for s in specs}
    assert len(list((out / RUNS_DIR).glob("*.parquet"))) == n_total
    assert not list((out / RUNS_DIR).glob(".*.tmp"))
    assert (table["status"] == "ok").all()


def test_cli_runs_a_real_sweep_and_prints_wall_time_and_runs_per_minute(tmp_path):
    sweep = tmp_path / "tiny.toml"
    sweep.write_text(
        'name = "cli"\nbase = "default"\nseeds = 1\n[set]\n"field.row_length" = 6.0\n"route.n_paths" = 2\n'
        '"sim.progress" = false\n[grid]\n"route.speed" = [0.7]\n'
    )
    r = subprocess.run(
        [sys.executable, "-m", "optnav.cli.sweep", str(sweep), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress"],
        capture_output=True, text=True, timeout=180,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1 runs (1 ok, 0 failed; 0 already done)" in r.stdout
    assert re.search(r"wall time \d+\.\d s, \d+\.\d runs/min", r.stdout), r.stdout
    t = pd.read_parquet(tmp_path / "o" / RESULTS_FILE)
    assert len(t) == 1 and t["status"].iloc[0] == "ok" and t["metric.route_completed"].iloc[0]
    assert (tmp_path / "o" / "artifacts" / t["run_id"].iloc[0] / "log.parquet").exists()
    assert not (tmp_path / "o" / "artifacts" / t["run_id"].iloc[0] / "trajectory.png").exists()  # runs skip their figures


def test_cli_refuses_a_bad_design_point_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "default"\nseeds = 1\n[grid]\n"vehicle.wheelbase" = [-0.7]\n')
    r = subprocess.run([sys.executable, "-m", "optnav.cli.sweep", str(bad), "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "vehicle.wheelbase" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_study_summary_is_mean_and_std_over_seeds_with_failures_counted(tmp_path):
    from optnav.sweep.report import summarize, write_table

    t = pd.DataFrame({
        "variant": ["a", "a", "a", "b", "b"],
        "seed": [0, 1, 2, 0, 1],
        "status": ["ok", "ok", "failed", "ok", "ok"],
        "metric.lateral_error_mean_cm": [1.0, 3.0, None, 5.0, 5.0],
        "metric.route_completed": [True, False, None, True, True],
    })
    s = summarize(t, ["variant"]).set_index("variant")
    assert s.loc["a", "runs"] == 3 and s.loc["a", "failed"] == 1
    assert s.loc["a", "lateral_error_mean_cm"] == 2.0 and s.loc["a", "lateral_error_mean_cm_std"] == pytest.approx(np.sqrt(2))
    assert s.loc["a", "route_completed"] == 0.5 and s.loc["b", "route_completed"] == 1.0
    csv, md = write_table(s.reset_index(), tmp_path / "table")
    assert pd.read_csv(csv)["lateral_error_mean_cm"].tolist() == [2.0, 5.0]
    assert md.read_text().splitlines()[0].startswith("| variant")


def test_study_set_turns_the_study_onto_the_ideal_field():
    """``studies/<study>.py --set KEY=VALUE``: added to every run's scenario (over the file's
    [set]); ``--set sim.ideal=true`` runs the study on the ideal field (no field error source).
    The run ids hash the design point and seed only, so such a run needs its own ``--out``."""
    from optnav.sweep.report import load_study

    cal, root = load_study("ablation_sensors.toml", seeds=1)
    ideal, _ = load_study("ablation_sensors.toml", seeds=1, overrides=["sim.ideal=true", "route.n_paths=2"])
    assert ideal.set["sim.ideal"] is True and ideal.set["route.n_paths"] == 2 and ideal.set["field.row_length"] == 10.0
    (c,), (i,) = ([r for r in cfg.runs(root) if r.variant == "baseline"] for cfg in (cal, ideal))
    assert c.scenario["vehicle"]["antenna_z"] > 0.0 and c.scenario["sensors"]["gps"]["latency"] > 0.0  # the calibrated field's lever arm and fix age
    assert i.scenario["sensors"]["gps"]["latency"] == 0.0 and i.scenario["vehicle"]["antenna_z"] == 0.0
    assert i.scenario["route"]["n_paths"] == 2 and i.scenario["perception"]["mode"] == "unet"  # the variant still applies
    assert c.run_id == i.run_id
