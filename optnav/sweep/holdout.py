"""The held-out report of a study tuned across a field set (``[field_set]`` of ``optnav tune``).

A study with a ``[field_set]`` tunes on one half of the set's candidates (fields) × its seeds
(:func:`optnav.sweep.study.split_field_set`). Afterwards its best candidate — and with
``report_base`` the base scenario's own values, the untuned stack — is run on what the study never
saw: the held-out fields with the study's seeds and with the fresh ``holdout_seeds``, and the tuning
fields with the fresh seeds. Every group is scored as the study scores a candidate (its objective
over the group's runs, each constraint's worst excess), with the mean's 95 % Student-t interval over
the runs (fields × seeds), the tail quantile and each constraint's share of runs that meet it.

The runs stream into ``DIR/holdout/runs/`` (a restarted study reruns only what is missing);
``DIR/holdout.json`` and ``DIR/holdout.md`` hold the report.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from optnav.files import atomic_path, markdown_table, write_json
from optnav.sweep.design import RunSpec
from optnav.sweep.engine import ARTIFACTS_DIR, Cluster, prepare_runs_dir, record
from optnav.sweep.study import TuneConfig, field_specs, score
from optnav.sweep.table import read_parts

HOLDOUT_DIR = "holdout"
HOLDOUT_FILE = "holdout"  # .json and .md
TAG = "report@"  # the variant prefix of a report run (its run ids differ from the study's own)


def _groups(cfg: TuneConfig, split: Mapping[str, Any]) -> dict[str, tuple[list, list[int]]]:
    assert cfg.field_set is not None
    fresh = list(cfg.field_set.holdout_seeds)
    groups = {"held-out fields, study seeds": (split["holdout"], list(cfg.seeds))}
    if fresh:
        groups["held-out fields, fresh seeds"] = (split["holdout"], fresh)
        groups["tuning fields, fresh seeds"] = (split["tune"], fresh)
    return groups


def interval(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the mean's 95 % Student-t interval over the values (NaN bounds for one value)."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return math.nan, math.nan, math.nan
    m = float(np.mean(x))
    if len(x) < 2 or float(np.std(x)) == 0.0:
        return (m, m, m) if len(x) >= 2 else (m, math.nan, math.nan)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=m, scale=stats.sem(x))
    return m, float(lo), float(hi)


def group_stats(cfg: TuneConfig, rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    """A group of runs scored as a candidate is (:func:`optnav.sweep.study.score`), with the spread."""
    o = cfg.objective[0]
    ok = [r for r in rows if r.get("status") == "ok"]
    values, violations, error = score(cfg, rows)
    x = pd.to_numeric(pd.Series([r.get(o.column) for r in ok], dtype=object), errors="coerce").to_numpy(float)
    m, lo, hi = interval(x)
    q = o.tail_quantile if o.aggregate == "mean_plus_tail" else 0.9
    out: dict[str, Any] = {
        "runs": len(rows), "failed": len(rows) - len(ok), "error": error,
        "value": values[0] if values else math.nan, "metric": o.metric,
        "mean": m, "mean_ci95": [lo, hi], f"q{round(100 * q)}": float(np.quantile(x[np.isfinite(x)], q)) if np.isfinite(x).any() else math.nan,
        "fields": sorted({str(r.get("variant", "")).removeprefix(TAG) for r in rows}),
        "seeds": sorted({int(r["seed"]) for r in rows}),
    }
    for c in cfg.constraints:
        v = pd.to_numeric(pd.Series([r.get(c.column) for r in ok], dtype=object), errors="coerce").to_numpy(float)
        meets = np.ones(len(v), bool)
        if c.max is not None:
            meets &= v <= c.max
        if c.min is not None:
            meets &= v >= c.min
        out[f"share meeting {c.name}"] = float(np.mean(meets)) if len(v) else math.nan
        out[f"violation {c.name}"] = violations.get(c.name, math.nan) if values else math.nan
    return out


def _points(cfg: TuneConfig, study: Any) -> dict[str, tuple[int, dict[str, Any]]]:
    """What is reported: the best candidate, and the base's values (trial 0 of ``start_from_base``)."""
    best = study.best_trial
    points = {"best": (best.number, dict(best.params))}
    if cfg.field_set is not None and cfg.field_set.report_base:
        first = min((t for t in study.get_trials(deepcopy=False) if t.state.is_finished()), key=lambda t: t.number, default=None)
        if first is not None and first.params:
            points["base"] = (first.number, dict(first.params))
    return points


def run_holdout(cfg: TuneConfig, out: Path, study: Any, split: Mapping[str, Any], base_dict: Mapping[str, Any], *,
                scheduler: str | None = None, workers: int = 2, run_fn: Any = None, progress: bool = False) -> dict[str, Any]:
    """Run (or finish) the held-out report of a finished study; returns it (also written to ``DIR/holdout.*``)."""
    runs_dir = prepare_runs_dir(out / HOLDOUT_DIR)
    done = {r["run_id"]: r for r in read_parts(runs_dir).to_dict("records")}
    own = {r["run_id"]: r for r in read_parts(out / "runs").to_dict("records")} if (out / "runs").is_dir() else {}
    points = _points(cfg, study)
    plan: dict[tuple[str, str], list[RunSpec]] = {}
    for who, (number, params) in points.items():
        for group, (fields, seeds) in _groups(cfg, split).items():
            plan[(who, group)] = field_specs(cfg, fields, seeds, number, params, base_dict, tag=TAG)
    todo = [s for specs in plan.values() for s in specs if s.run_id not in done]
    todo = list({s.run_id: s for s in todo}.values())
    if todo:
        artifacts = str((out / ARTIFACTS_DIR).resolve()) if cfg.keep_artifacts else None
        cluster = Cluster(scheduler, workers)
        try:
            from distributed import as_completed

            submitted = [(cluster.submit(spec, run_fn, artifacts), spec) for spec in todo]
            by_key = {f.key: spec for f, spec in submitted}
            for fut in as_completed([f for f, _ in submitted]):
                spec = by_key[fut.key]
                done[spec.run_id] = record(runs_dir, spec, fut)
        finally:
            cluster.close()
    report: dict[str, Any] = {"objective": cfg.objective[0].describe(), "split": {k: split[k] for k in ("tune_index", "holdout_index")},
                              "points": {who: {"trial": n, "params": p} for who, (n, p) in points.items()}, "groups": {}}
    tuned = {t.number: t for t in study.get_trials(deepcopy=False)}
    for who, (number, _params) in points.items():
        ids = tuned[number].user_attrs.get("run_ids") or []
        report["groups"].setdefault(who, {})["tuning fields, study seeds"] = group_stats(cfg, [own[i] for i in ids if i in own])
        for (w, group), specs in plan.items():
            if w == who:
                report["groups"][who][group] = group_stats(cfg, [done[s.run_id] for s in specs])
    write_json(out / f"{HOLDOUT_FILE}.json", report)
    with atomic_path(out / f"{HOLDOUT_FILE}.md") as tmp:
        tmp.write_text(markdown(cfg, report))
    return report


def markdown(cfg: TuneConfig, report: Mapping[str, Any]) -> str:
    """The report as a table: one row per (point, group of runs)."""
    rows = []
    for who, groups in report["groups"].items():
        for group, st in groups.items():
            rows.append({"point": who, "runs": group, "n": st["runs"], "failed": st["failed"], "value": st["value"],
                         f"mean {st['metric']}": st["mean"], "95 % CI": "[{:.3g}, {:.3g}]".format(*st["mean_ci95"]),
                         **{k: v for k, v in st.items() if k.startswith("q") or k.startswith("share meeting")}})
    df = pd.DataFrame(rows)
    head = (f"Held-out report of study '{cfg.name}': {report['objective']}; tuned on field-set positions "
            f"{report['split']['tune_index']}, held out {report['split']['holdout_index']}.\n\n")
    return head + markdown_table(df, ".4g") + "\n"

