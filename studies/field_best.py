"""Beyond the paper: the field-ready stack (`field-best`) against the paper's system
(`paper-hybrid`) on the same field and seeds, and each component's share (Shapley) of the change.

    .venv/bin/python studies/field_best.py [--out docs/results/field-best] [--seeds N] [--workers N]

The components are groups of scenario keys; "on" takes each key's value from ``field-best``,
"off" from ``paper-hybrid`` (the paper's system, every default). Every coalition of groups is one
variant of one sweep on the sweep engine, all with the same seeds (common random numbers: the
same recording, field, terrain and sensor noise in every cell of a seed); the empty coalition is
the paper's system, the full one ``field-best``. Shapley values over the groups (exact, 2^n
coalitions) come from the error budget's machinery (``studies/error_budget.py``: ``coalitions``,
``shapley``), per metric: the true track against the route overall / rows / turns, and the plants
run over.

Writes into ``--out``: ``comparison.{json,md}`` (both systems: mean and 95 % t-interval over seeds
of each metric, per-seed values, plants run over, completion, the paper's measure beside, the
targets 6.05 / 4.75 / 7.3 cm = half the paper's 12.1 / 9.5 / 14.6 cm and which are met),
``components.{csv,md}`` (Shapley share of each group), ``components.{png,pdf}`` (the figure), every
file stamped with the git commit and the scenarios' hashes. The sweep itself goes to
``--work`` (default ``results/studies/field_best``).

On a field set (``--field-set``): ``--half`` picks the held-out or tuning half, ``--one-per-parent`` the first
candidate of each GPS parent in it (candidates of one parent differ only in the camera's error scale),
``--candidates K`` the first K; ``--comparison-only --pair-only`` runs only the paper's system and field-best.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from error_budget import coalitions, shapley, variant_name  # noqa: E402

from optnav.config import ConfigError, parse_override  # noqa: E402
from optnav.scenario import load_scenario  # noqa: E402
from optnav.sweep.design import SweepConfig  # noqa: E402
from optnav.sweep.engine import run_sweep  # noqa: E402
from optnav.sweep.report import markdown  # noqa: E402
from optnav.sweep.table import METRIC_PREFIX  # noqa: E402

BASE, BEST = "paper-hybrid", "field-best"
GROUPS: dict[str, list[str]] = {
    "estimation": ["ekf.heading_bias.enabled", "ekf.heading_bias.deviation_deg", "ekf.gps.lever_arm_compensation",
                   "ekf.gps.latency_compensation"],
    "rows_in_ekf": ["hybrid.row_measurement", "hybrid.row_map_beyond", "ekf.gps.bias_state", "ekf.gps.bias_sigma", "ekf.gps.bias_tau",
                    "ekf.gps.bias_float_sigma", "ekf.gps.bias_float_tau"],
    "speed_loop": ["pid.low_speed_below", "pid.low_speed_kp", "pid.low_speed_ki", "pid.overspeed_margin", "pid.overspeed_tau"],
    "planned_turns": ["headland.enabled", "headland.speed", "headland.margin", "headland.shape", "headland.radius",
                      "headland.row_end", "headland.entry", "headland.blend", "headland.lookahead", "headland.speed_profile",
                      "headland.max_speed", "headland.accel", "headland.curve_speed", "headland.merge_gap",
                      "headland.tracker", "headland.ff_distance", "headland.ff_damping", "headland.ff_preview", "headland.settle",
                      "headland.governor", "headland.governor_preview"],
    "local_planner": ["hybrid.local_planner", "hybrid.row_goal", "hybrid.row_lookahead", "hybrid.goal_max_gap", "hybrid.map_rows_in_gps_mode"],
}
METRICS = {
    "overall": "lateral_error_mean_cm", "rows": "lateral_error_rows_mean_cm", "turns": "lateral_error_turns_mean_cm",
    "plants_run_over": "plants_run_over", "completed": "trials_completed",
    "paper_overall": "paper_measure_mean_cm", "paper_rows": "paper_measure_rows_mean_cm", "paper_turns": "paper_measure_turns_mean_cm",
}
TARGETS = {"overall": 6.05, "rows": 4.75, "turns": 7.3}  # half the paper's 12.1 / 9.5 / 14.6 cm
PAPER = {"overall": 12.1, "rows": 9.5, "turns": 14.6}


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def group_values() -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """Group → (on, off) dotted overrides: on = field-best's values, off = paper-hybrid's."""
    best, base = load_scenario(BEST), load_scenario(BASE)
    return {g: ({k: _get(best, k) for k in keys}, {k: _get(base, k) for k in keys}) for g, keys in GROUPS.items()}


def stamp() -> dict[str, str]:
    """The git commit (``-dirty`` with uncommitted changes) and each scenario's SHA-256 (its validated JSON)."""
    def git(*a: str) -> str:
        return subprocess.run(["git", *a], cwd=HERE, capture_output=True, text=True).stdout.strip()

    commit = git("rev-parse", "HEAD") + ("-dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
    h = {n: hashlib.sha256(json.dumps(load_scenario(n).to_json_dict(), sort_keys=True, default=str).encode()).hexdigest()[:16]
         for n in (BASE, BEST)}
    return {"commit": commit, **{f"scenario_{n}": v for n, v in h.items()}}


def parent_key(cand: dict[str, Any]) -> str:
    """A candidate's GPS parent: its values without the camera's (``perception.*``), which the calibration
    draws per parent (candidates of one parent share the field, the vehicle and the sensors)."""
    vals = cand.get("values", {})
    return json.dumps({k: v for k, v in vals.items() if not k.startswith("perception.")}, sort_keys=True, default=str)


def field_set_fields(path: str | None, half: str, n: int | None, one_per_parent: bool = False) -> tuple[dict[str, Any], dict[str, Any]]:
    """(a field set holding only the chosen candidates, what was chosen): ``half`` = 'holdout' (the odd
    positions: the half ``optnav tune``'s even split holds out, studies/tune_field_best.toml), 'tune'
    (the even ones) or 'all'; with ``one_per_parent`` only the first of each GPS parent (:func:`parent_key`);
    the first ``n`` of them (all: None)."""
    from optnav.field_set import feasible, load_field_set

    data = load_field_set(path or None)
    cands = feasible(data, path or None)
    idx = {"holdout": list(range(1, len(cands), 2)), "tune": list(range(0, len(cands), 2)), "all": list(range(len(cands)))}[half]
    if one_per_parent:
        seen: set[str] = set()
        idx = [i for i in idx if not (parent_key(cands[i]) in seen or seen.add(parent_key(cands[i])))]
    if not idx:
        raise ConfigError(f"field set '{path or 'shipped'}': its {half} half is empty ({len(cands)} candidate(s))")
    idx = idx[:n] if n else idx
    chosen = {"file": path or "optnav/scenarios/field_set.json", "half": half, "one_per_parent": one_per_parent, "positions": idx,
              "candidates": [cands[i].get("candidate", i) for i in idx], "n_in_set": len(cands)}
    return {**data, "candidates": [cands[i] for i in idx]}, chosen


def base_of(variant: Any) -> str:
    """A sweep variant's name without its field-set candidate (``name@candidate_k`` → ``name``)."""
    return str(variant).split("@")[0]


def build_sweep(seeds: int, trials: int, extra: dict[str, Any], ends_only: bool = False,
                fields: dict[str, Any] | None = None, pair_only: bool = False) -> tuple[SweepConfig, list[frozenset], list[str]]:
    over = group_values()
    groups = list(GROUPS)
    cs, _ = coalitions(groups, 0, 0)
    if ends_only:  # the comparison alone: the paper's system, field-best, and field-best on the recording's turns
        cs = [frozenset(), frozenset(groups), frozenset(groups) - {"planned_turns"}]
        if pair_only:  # the two systems alone: a third fewer runs on the full field
            cs = cs[:2]
    variants = {}
    for c in cs:
        v: dict[str, Any] = {}
        for g in groups:
            v.update(over[g][0] if g in c else over[g][1])
        variants[variant_name(c).replace("ideal", "paper")] = v
    sweep = SweepConfig.model_validate({
        "name": "field_best", "base": BASE, "seeds": seeds,
        "set": {"sim.progress": False, "experiment.trials": trials, "experiment.plots": False,
                "mpc.corridor": True, "mpc.enforce_time_budget": False, **extra},
        "variants": variants,
    })
    if fields is not None:  # every variant on every chosen field of the set (common random numbers per field and seed)
        from optnav.sweep.design import across_field_set

        sweep = across_field_set(sweep, fields)
    return sweep, cs, groups


def interval(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): 95 % Student-t interval over the values (NaN width for one value)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    m = float(np.mean(x))
    if len(x) < 2:
        return m, math.nan, math.nan
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=m, scale=stats.sem(x)) if np.std(x) > 0 else (m, m)
    return m, float(lo), float(hi)


def cell(table: pd.DataFrame, c: frozenset, ok_only: bool = True) -> pd.DataFrame:
    rows = table[table["status"] == "ok"] if ok_only else table
    return rows[rows["variant"].map(base_of) == variant_name(c).replace("ideal", "paper")].sort_values(["seed", "variant"])


def comparison(table: pd.DataFrame, groups: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, c in (("paper-hybrid", frozenset()), ("field-best", frozenset(groups)),
                    ("field-best, recording's turns", frozenset(groups) - {"planned_turns"})):
        df = cell(table, c)
        if not len(df):
            continue
        row: dict[str, Any] = {"seeds": [int(s) for s in df["seed"]], "fields": [str(v).partition("@")[2] or "scenario" for v in df["variant"]]}
        for k, m in METRICS.items():
            vals = pd.to_numeric(df.get(METRIC_PREFIX + m), errors="coerce").to_numpy(float) if METRIC_PREFIX + m in df else np.array([])
            mean, lo, hi = interval(vals)
            row[k] = {"mean": mean, "ci95": [lo, hi], "per_seed": [float(v) for v in vals]}
        runs = row["plants_run_over"]["per_seed"]
        row["share_zero_run_over"] = float(np.mean(np.asarray(runs) == 0)) if runs else math.nan
        n_cells = len(cell(table, c, ok_only=False))  # a cell that failed (raised) is a trial that did not complete
        row["cells_failed"] = int(n_cells - len(df))
        row["all_completed"] = bool(row["cells_failed"] == 0 and all(v >= 1 for v in row["completed"]["per_seed"]))
        out[name] = row
    best = out["field-best"]
    out["targets_cm"] = TARGETS
    out["paper_cm"] = PAPER
    out["met"] = {k: bool(best[k]["mean"] <= t) for k, t in TARGETS.items()}
    out["met"]["zero_run_over_in_95pct"] = bool(best["share_zero_run_over"] >= 0.95)
    out["met"]["every_trial_completes"] = best["all_completed"]
    alt = out.get("field-best, recording's turns")
    if alt is not None:
        out["met_recording_turns"] = {k: bool(alt[k]["mean"] <= t) for k, t in TARGETS.items()}
        out["met_recording_turns"]["zero_run_over_in_95pct"] = bool(alt["share_zero_run_over"] >= 0.95)
        out["met_recording_turns"]["every_trial_completes"] = alt["all_completed"]
    return out


def comparison_md(comp: dict[str, Any], phi: dict[str, dict[str, float]], st: dict[str, str]) -> str:
    fmt = lambda v: "n/a" if v is None or not math.isfinite(v) else f"{v:.2f}"  # noqa: E731
    lines = [f"<!-- generated by studies/field_best.py; commit {st['commit']}; scenarios "
             f"{BASE} {st['scenario_' + BASE]}, {BEST} {st['scenario_' + BEST]} -->",
             "", "| system | overall [cm] | rows [cm] | turns [cm] | plants run over / trial | trials with none | completed | paper's measure overall / rows / turns [cm] |",
             "|---|---|---|---|---|---|---|---|"]
    for name in ("paper-hybrid", "field-best", "field-best, recording's turns"):
        if name not in comp:
            continue
        r = comp[name]

        def iv(k: str) -> str:
            m, (lo, hi) = r[k]["mean"], r[k]["ci95"]  # noqa: B023 - called in this iteration
            return f"{fmt(m)} [{fmt(lo)}, {fmt(hi)}]"

        lines.append(f"| {name} | {iv('overall')} | {iv('rows')} | {iv('turns')} | {iv('plants_run_over')} | "
                     f"{100 * r['share_zero_run_over']:.0f} % | {'all' if r['all_completed'] else 'not all'} | "
                     f"{fmt(r['paper_overall']['mean'])} / {fmt(r['paper_rows']['mean'])} / {fmt(r['paper_turns']['mean'])} |")
    red = comp.get("overrides") or {}
    reduced = f", reduced ({', '.join(f'{k} = {v}' for k, v in red.items())})" if red else ""
    fs = comp.get("field_set")
    if fs:
        where = (f"the {fs['half']} half of the field set {fs['file']}: candidates {fs['candidates']} (positions {fs['positions']} "
                 f"of {fs['n_in_set']}){reduced}; intervals over candidates x seeds")
        over = f"{len(fs['candidates'])} candidates x seeds {sorted(set(comp['field-best']['seeds']))}"
    else:
        where = f"one field: the current calibrated paper-hybrid field{reduced}; not the field-shape issue's feasible set"
        over = f"seeds {comp['field-best']['seeds']}"
    lines += ["", f"True track against the route, mean [95 % t-interval] over {over}, one trial each "
              f"({where}). "
              f"Targets (half the paper's): overall {TARGETS['overall']}, rows {TARGETS['rows']}, turns {TARGETS['turns']} cm.", ""]
    for k, t in TARGETS.items():
        m = comp["field-best"][k]["mean"]
        if comp["met"][k]:
            lines.append(f"- {k}: {fmt(m)} cm, target {t} cm met.")
        else:
            share = phi.get(k, {})
            if share:
                worst = max(share, key=lambda g: share[g])
                why = f"the component that adds most there: {worst} ({fmt(share[worst])} cm Shapley share)"
            else:
                why = "the components' shares: components.md of the Shapley run (docs/results/field-best-components)"
            lines.append(f"- {k}: {fmt(m)} cm, target {t} cm missed by {fmt(m - t)} cm; {why}.")
    lines.append(f"- zero plants run over in >= 95 % of trials: {'met' if comp['met']['zero_run_over_in_95pct'] else 'missed'} "
                 f"({100 * comp['field-best']['share_zero_run_over']:.0f} % of trials).")
    lines.append(f"- every trial completes: {'met' if comp['met']['every_trial_completes'] else 'missed'}.")
    if "met_recording_turns" in comp:
        met = comp["met_recording_turns"]
        lines.append("- field-best on the recording's turns (planned turns off): "
                     + ", ".join(f"{k} {'met' if v else 'missed'}" for k, v in met.items())
                     + ". The truth measure scores a turn against the route's arcs: the recording's turns are the operator's, "
                     "driven by eye (and widened where the slow actuator cannot follow them at walking pace).")
    return "\n".join(lines) + "\n"


def plot(phi: dict[str, dict[str, float]], stem: Path) -> list[Path]:
    from optnav.figures.style import label, new_figure, paper_style, save

    parts = ["overall", "rows", "turns"]
    groups = list(next(iter(phi.values())))
    with paper_style():
        fig, ax = new_figure("column", aspect=0.7)
        w = 0.8 / len(groups)
        for i, g in enumerate(groups):
            ax.bar(np.arange(len(parts)) + (i - (len(groups) - 1) / 2) * w, [phi[p][g] for p in parts], width=w, label=g)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xticks(range(len(parts)), parts)
        ax.set_ylabel(label("Shapley share of the change (field-best − paper)", "cm"))
        ax.legend(fontsize="x-small")
        return save(fig, stem)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="studies/field_best.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/field-best")
    p.add_argument("--work", default="results/studies/field_best")
    p.add_argument("--seeds", type=int, default=2, help="seeds (each: one recording + the trials)")
    p.add_argument("--trials", type=int, default=1, help="trials per seed")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override in every cell")
    p.add_argument("--comparison-only", action="store_true", help="run only the paper's system and field-best (no Shapley table)")
    p.add_argument("--pair-only", action="store_true",
                   help="with --comparison-only: the paper's system and field-best alone (not field-best on the recording's turns)")
    p.add_argument("--field-set", nargs="?", const="", default=None, metavar="JSON",
                   help="run on a field set's candidates (default file: optnav/scenarios/field_set.json)")
    p.add_argument("--half", choices=("holdout", "tune", "all"), default="holdout",
                   help="which half of the field set (holdout: odd positions, the half optnav tune's even split holds out)")
    p.add_argument("--candidates", type=int, default=None, metavar="K", help="the first K candidates of that half")
    p.add_argument("--one-per-parent", action="store_true",
                   help="only the first candidate of each GPS parent in that half (candidates of one parent differ only in the camera's error scale)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        extra = {}
        for kv in args.set:
            keys, value = parse_override(kv)  # TOML-typed, as `optnav run --set`
            extra[".".join(keys)] = value
        fields, chosen = field_set_fields(args.field_set, args.half, args.candidates, args.one_per_parent) if args.field_set is not None else (None, None)
        sweep, cs, groups = build_sweep(args.seeds, args.trials, extra, args.comparison_only, fields, args.pair_only)
        table, summary = run_sweep(sweep, Path(args.work), workers=args.workers, progress=not args.no_progress, retry_failed=True)
        print(summary.line())
        phi: dict[str, dict[str, float]] = {}
        rows = []
        for part, m in [] if args.comparison_only else (("overall", METRICS["overall"]), ("rows", METRICS["rows"]), ("turns", METRICS["turns"]),
                        ("plants_run_over", METRICS["plants_run_over"])):
            value = {c: float(pd.to_numeric(cell(table, c)[METRIC_PREFIX + m], errors="coerce").mean()) for c in cs}
            phi[part] = shapley(value, groups)
            for g in groups:
                rows.append({"metric": part, "component": g, "alone [cm or plants]": value[frozenset({g})] - value[frozenset()],
                             "Shapley [cm or plants]": phi[part][g]})
            rows.append({"metric": part, "component": "paper-hybrid (none)", "Shapley [cm or plants]": value[frozenset()]})
            rows.append({"metric": part, "component": "field-best (all)", "Shapley [cm or plants]": value[frozenset(groups)]})
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        st = stamp()
        comp = comparison(table, groups)
        comp["stamp"] = st
        comp["overrides"] = extra
        comp["field_set"] = chosen
        comp["groups"] = GROUPS
        comp["shapley"] = phi
        (out / "comparison.json").write_text(json.dumps(comp, indent=2) + "\n")
        (out / "comparison.md").write_text(comparison_md(comp, phi, st))
        print((out / "comparison.md").read_text())
        if rows:
            df = pd.DataFrame(rows)
            df.to_csv(out / "components.csv", index=False)
            (out / "components.md").write_text(f"<!-- generated by studies/field_best.py; commit {st['commit']}; overrides {extra} -->\n\n"
                                               + markdown(df) + "\n")
            written = plot(phi, out / "components")
            print(markdown(df))
            print(f"written: {out}/components.{{csv,md}}, {', '.join(map(str, written))}")
        print(f"written: {out}/comparison.{{json,md}}")
    except ConfigError as exc:
        print(f"field_best: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
