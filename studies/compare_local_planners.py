"""The tracker comparison with vision in the rows: DWA, pure pursuit and the NMPC as the hybrid's
local planner (``hybrid.local_planner``), and pure pursuit or the NMPC in the turns
(``hybrid.turn_tracker``, ``headland.tracker``), every other part of ``field-best`` the same, on the
same fields and seeds — does the actuator-aware NMPC now beat pure pursuit in the turns, and by how much?

    .venv/bin/python studies/compare_local_planners.py [--out docs/results/local-planners] [--seeds N]
        [--field-set [JSON] [--half holdout|tune|all] [--one-per-parent] [--candidates K]] [--set KEY=VALUE ...]
        [--workers N] [--gps-trackers]

All arms are driven by the same perception (the U-Net's error model, or the U-Net) and the same EKF
(:data:`ARMS`). With ``dwa`` and ``pure_pursuit`` the turns are field-best's GPS tracker on the planned
clothoid turns (``headland.tracker``: the feed-forward tracker); with ``nmpc`` the NMPC drives the turns
too. ``pp_turns_pp`` / ``pp_turns_nmpc`` keep pure pursuit on the perceived centreline in the rows
and put plain pure pursuit / the NMPC in the turns: their pair answers the question with the rows'
planner held fixed. The NMPC carries the steering actuator's rate limit as its δ̇ bound
(``vehicle.max_steer_rate``), cancels its lag by the set-point lead (``mpc.steer_lead``), never plans
to stop before the path's end (``mpc.v_progress``) and takes its reference speed from the planned
turns' speed profile and the rate cap (``mpc.rate_margin``).

``--gps-trackers`` adds the GPS-only tracker comparison on the same fields (``paper-gps``'s navigator:
EKF + recorded path; pure pursuit, the NMPC, and the NMPC as it was before the progress floor and the
rate cap: ``mpc.v_progress = 0``, ``mpc.rate_margin = 0``) — the ~150 cm of the field-set rankings.

Writes into ``--out``: ``comparison.{json,md,csv}`` and ``turns.{png,pdf}`` — per arm the true track
against the route overall / rows / turns (mean and 95 % t-interval over fields × seeds), the paper's
measure, plants run over, trials completed (``route_completed``), the NMPC's fallback ticks; and the
verdicts in the turns: paired differences per (field, seed) cell (common random numbers), their
interval and the ratio of the means. Stamped with the commit and field-best's hash. The sweeps go to ``--work``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from field_best import METRICS, base_of, field_set_fields, interval, stamp  # noqa: E402

from optnav.config import ConfigError, parse_override  # noqa: E402
from optnav.sweep.design import SweepConfig, across_field_set  # noqa: E402
from optnav.sweep.engine import run_sweep  # noqa: E402
from optnav.sweep.table import METRIC_PREFIX  # noqa: E402

BASE = "field-best"
# arm → (what it is, its overrides of field-best); the rows' planner / the turns' tracker
ARMS: dict[str, tuple[str, dict[str, Any]]] = {
    "dwa_turns_pp": ("DWA / pure pursuit", {"hybrid.local_planner": "dwa", "headland.tracker": "pure_pursuit"}),
    "pp_turns_pp": ("pure pursuit / pure pursuit", {"hybrid.local_planner": "pure_pursuit", "headland.tracker": "pure_pursuit"}),
    "nmpc": ("NMPC / NMPC", {"hybrid.local_planner": "nmpc"}),
    "pp_turns_nmpc": ("pure pursuit / NMPC", {"hybrid.local_planner": "pure_pursuit", "hybrid.turn_tracker": "nmpc"}),
    "field_best": ("pure pursuit / feed-forward (= field-best)", {"hybrid.local_planner": "pure_pursuit"}),
}
DEFAULT_ARMS = ("dwa_turns_pp", "pp_turns_pp", "nmpc", "pp_turns_nmpc")
PLANNERS = tuple(ARMS)
# (a, b, what): the paired turn-error difference a − b per (field, seed)
VERDICTS = (
    ("pp_turns_nmpc", "pp_turns_pp", "NMPC vs pure pursuit in the turns, pure pursuit in the rows"),
    ("nmpc", "pp_turns_pp", "the NMPC in rows and turns vs pure pursuit in rows and turns"),
    ("nmpc", "dwa_turns_pp", "the NMPC in rows and turns vs DWA in the rows, pure pursuit in the turns"),
    ("pp_turns_nmpc", "field_best", "NMPC vs field-best's feed-forward tracker in the turns"),
)
GPS_BASE = "paper-gps"
GPS_ARMS: dict[str, dict[str, Any]] = {
    "gps_pure_pursuit": {"controller.kind": "gps"},
    "gps_nmpc": {"controller.kind": "nmpc"},
    "gps_nmpc_before": {"controller.kind": "nmpc", "mpc.v_progress": 0.0, "mpc.rate_margin": 0.0},
}
GPS_VERDICTS = (("gps_nmpc", "gps_pure_pursuit", "GPS only: NMPC vs pure pursuit"),
                ("gps_nmpc_before", "gps_pure_pursuit", "GPS only: the NMPC before the fix vs pure pursuit"))


def build_sweep(seeds: int, extra: dict[str, Any], fields: dict[str, Any] | None) -> SweepConfig:
    sweep = SweepConfig.model_validate({
        "name": "local_planners", "base": BASE, "seeds": seeds,
        "set": {"sim.progress": False, "experiment.trials": 1, "experiment.plots": False,
                "mpc.corridor": True, "mpc.enforce_time_budget": False, **extra},
        "variants": {p: ov for p, (_, ov) in ARMS.items()},
    })
    return field_major(across_field_set(sweep, fields)) if fields is not None else sweep


def field_major(sweep: SweepConfig) -> SweepConfig:
    """The variants ordered field by field (every arm of a field, then the next field), so a sweep stopped
    early leaves complete pairs."""
    names = sorted(sweep.variants, key=lambda v: (str(v).partition("@")[2], list(ARMS).index(base_of(v)) if base_of(v) in ARMS else 0))
    return sweep.model_copy(update={"variants": {k: sweep.variants[k] for k in names}})


def build_gps_sweep(seeds: int, extra: dict[str, Any], fields: dict[str, Any] | None) -> SweepConfig:
    """The GPS-only trackers (``paper-gps``'s recording and EKF) on the same fields, roads and seeds."""
    sweep = SweepConfig.model_validate({
        "name": "gps_trackers", "base": GPS_BASE, "seeds": seeds,
        "set": {"sim.progress": False, "experiment.trials": 1, "experiment.plots": False, "mpc.solver": "fatrop",
                "mpc.enforce_time_budget": False, **extra},
        "variants": GPS_ARMS,
    })
    return across_field_set(sweep, fields) if fields is not None else sweep


def fallback_share(work: Path, table: pd.DataFrame) -> pd.Series:
    """Per run: the share [%] of the NMPC's ticks that were not its own fresh plan (shifted previous plan or
    the pure-pursuit fallback: ``mpc_source`` > 0 in the trials' logs), NaN where the NMPC never ran."""
    out = []
    for rid in table.get("run_id", pd.Series([None] * len(table))):
        vals = []
        for f in sorted((work / "artifacts" / str(rid)).rglob("log.parquet")) if rid is not None else []:
            try:
                src = pd.read_parquet(f, columns=["mpc_source"])["mpc_source"].to_numpy(float)
            except (KeyError, ValueError, OSError):
                continue
            src = src[np.isfinite(src)]
            if len(src):
                vals.append(100.0 * float(np.mean(src > 0)))
        out.append(float(np.mean(vals)) if vals else math.nan)
    return pd.Series(out, index=table.index)


def _values(df: pd.DataFrame, metric: str) -> np.ndarray:
    col = METRIC_PREFIX + metric
    return pd.to_numeric(df[col], errors="coerce").to_numpy(float) if col in df else np.full(len(df), math.nan)


def summarise(table: pd.DataFrame, arms: tuple[str, ...] = PLANNERS,
              verdicts: tuple[tuple[str, str, str], ...] = VERDICTS) -> dict[str, Any]:
    """Per arm: each metric's mean, interval and per-cell values; and each verdict's paired turn difference."""
    table = table.assign(planner=table["variant"].map(base_of), field=table["variant"].map(lambda v: str(v).partition("@")[2] or "scenario"))
    out: dict[str, Any] = {"planners": {}}
    for p in arms:
        allp = table[table["planner"] == p]
        df = allp[allp["status"] == "ok"].sort_values(["field", "seed"])
        row: dict[str, Any] = {"cells": [f"{f}/seed {s}" for f, s in zip(df["field"], df["seed"])], "failed": int(len(allp) - len(df))}
        for k, m in METRICS.items():
            v = _values(df, m)
            mean, lo, hi = interval(v)
            row[k] = {"mean": mean, "ci95": [lo, hi], "per_cell": [float(x) for x in v]}
        runs = np.asarray(row["plants_run_over"]["per_cell"])
        row["share_zero_run_over"] = float(np.mean(runs == 0)) if len(runs) else math.nan
        row["all_completed"] = bool(row["failed"] == 0 and len(df) and all(c >= 1 for c in row["completed"]["per_cell"]))
        fb = pd.to_numeric(df["nmpc_fallback_pct"], errors="coerce").to_numpy(float) if "nmpc_fallback_pct" in df else np.array([])
        row["nmpc_fallback_pct"] = float(np.nanmean(fb)) if np.isfinite(fb).any() else math.nan
        out["planners"][p] = row
    ok = table[table["status"] == "ok"]
    pivot = ok.pivot_table(index=["field", "seed"], columns="planner", values=METRIC_PREFIX + METRICS["turns"], aggfunc="first")
    out["verdicts"] = []
    for a, b, what in verdicts:
        verdict: dict[str, Any] = {"a": a, "b": b, "what": what, "metric": "true track against the route in the turns [cm]"}
        if {a, b} <= set(pivot.columns):
            pair = pivot[[a, b]].apply(pd.to_numeric, errors="coerce").dropna()
            d = (pair[a] - pair[b]).to_numpy(float)
            mean, lo, hi = interval(d)
            verdict.update({
                "pairs": int(len(d)), "a_mean": float(pair[a].mean()) if len(d) else math.nan,
                "b_mean": float(pair[b].mean()) if len(d) else math.nan, "cells": [f"{f}/seed {s}" for f, s in pair.index],
                "difference_mean": mean, "difference_ci95": [lo, hi], "per_pair": [float(x) for x in d],
                "a_wins": int(np.sum(d < 0)),
            })
            verdict["ratio"] = verdict["a_mean"] / verdict["b_mean"] if len(d) and verdict["b_mean"] else math.nan
            verdict["a_beats_b"] = bool(len(d) and mean < 0)
            verdict["significant"] = bool(len(d) > 1 and math.isfinite(hi) and (hi < 0 or lo > 0))
        out["verdicts"].append(verdict)
    return out


def _fmt(v: Any) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.2f}"


def verdict_lines(verdicts: list[dict[str, Any]]) -> list[str]:
    fmt = _fmt
    lines = []
    for v in verdicts:
        if v.get("pairs"):
            how = "beats" if v["a_beats_b"] else "does not beat"
            lines.append(f"- **{v['what']}**: `{v['a']}` {how} `{v['b']}` in the turns: {fmt(v['a_mean'])} vs {fmt(v['b_mean'])} cm "
                         f"(ratio {fmt(v['ratio'])}); paired difference {fmt(v['difference_mean'])} cm "
                         f"[{fmt(v['difference_ci95'][0])}, {fmt(v['difference_ci95'][1])}] over {v['pairs']} (field, seed) pairs, "
                         f"`{v['a']}` lower on {v['a_wins']} of them"
                         + ("" if v["significant"] else "; the interval includes 0 (not resolved at this size)") + ".")
        else:
            lines.append(f"- {v['what']}: no (field, seed) pair where both completed a run: no verdict.")
    return lines


def arm_table(summary: dict[str, Any], label: str, describe: dict[str, str]) -> list[str]:
    fmt = _fmt
    lines = [f"| {label} | cells | overall [cm] | rows [cm] | turns [cm] | plants run over / trial | trials with none | completed | NMPC fallback ticks [%] | paper's measure overall / rows / turns [cm] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for p, r in summary["planners"].items():
        def iv(k: str) -> str:
            m, (lo, hi) = r[k]["mean"], r[k]["ci95"]  # noqa: B023 - called in this iteration
            return f"{fmt(m)} [{fmt(lo)}, {fmt(hi)}]"

        done = "all" if r["all_completed"] else f"{int(np.nansum(np.asarray(r['completed']['per_cell']) >= 1))} of {len(r['cells']) + r['failed']}"
        lines.append(f"| `{p}` {describe.get(p, '')} | {len(r['cells']) + r['failed']} | {iv('overall')} | {iv('rows')} | {iv('turns')} | {iv('plants_run_over')} | "
                     f"{100 * r['share_zero_run_over']:.0f} % | {done} | {fmt(r.get('nmpc_fallback_pct', math.nan))} | "
                     f"{fmt(r['paper_overall']['mean'])} / {fmt(r['paper_rows']['mean'])} / {fmt(r['paper_turns']['mean'])} |")
    return lines


def markdown(summary: dict[str, Any], st: dict[str, str], extra: dict[str, Any], chosen: dict[str, Any] | None,
             gps: dict[str, Any] | None = None, command: str = "") -> str:
    lines = [f"<!-- generated by studies/compare_local_planners.py; commit {st['commit']}; scenario {BASE} {st['scenario_' + BASE]}; "
             f"overrides {json.dumps(extra, sort_keys=True)} -->", "",
             "# The tracker comparison across the field set, with vision in the rows (generated)", "",
             f"Made by `{command}` at commit `{st['commit']}`; the runs by code version(s) {st.get('runs_code_versions') or st['commit']}.", "",
             "## The hybrid (field-best): the rows' planner / the turns' tracker", "",
             "True track against the route, mean [95 % t-interval] over fields × seeds.", "",
             *arm_table(summary, "arm: rows / turns", {p: f"({d})" for p, (d, _) in ARMS.items()})]
    cells = next(iter(summary["planners"].values()))["cells"]
    reduced = f", with {', '.join(f'{k} = {v}' for k, v in extra.items())}" if extra else ""
    which = "one per GPS parent of " if chosen and chosen.get("one_per_parent") else ""
    where = (f"{which}the {chosen['half']} half of the field set {chosen['file']}: candidates {chosen['candidates']}{reduced}" if chosen
             else f"one field: the current calibrated paper-hybrid field{reduced} (no feasible field set yet)")
    lines += ["", f"Over {len(cells)} cells (fields x seeds), one trial each; {where}; "
              f"base {BASE} with only the arm's keys changed (overrides above).", "",
              "Paired differences in the turns (arm a − arm b, per field and seed):", "", *verdict_lines(summary["verdicts"])]
    if gps is not None:
        lines += ["", f"## GPS only ({GPS_BASE}'s navigator: EKF + recorded path, the recording's turns)", "",
                  *arm_table(gps, "tracker", {"gps_nmpc_before": "(mpc.v_progress = 0, mpc.rate_margin = 0)"}), "",
                  "Paired differences in the turns:", "", *verdict_lines(gps["verdicts"])]
    lines += ["", "Files: `comparison.json` (every per-cell value), `comparison.csv` (one row per run), `turns.png` (turn error per field)."]
    return "\n".join(lines) + "\n"


def complete_fields(table: pd.DataFrame, arms: tuple[str, ...]) -> pd.DataFrame:
    """The rows of ``table`` on the (field, seed) cells where every arm of ``arms`` has a run (ok or failed)."""
    field = table["variant"].map(lambda v: str(v).partition("@")[2])
    arm = table["variant"].map(base_of)
    have = table.assign(_f=field, _a=arm).groupby(["_f", "seed"])["_a"].agg(lambda a: set(a) >= set(arms))
    keep = {k for k, ok in have.items() if ok}
    return table[[(f, s) in keep for f, s in zip(field, table["seed"])]]


def figure(summary: dict[str, Any], stem: Path) -> None:
    """Turn error per (field, seed) cell, one marker per arm: the pairs the verdicts are made of."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    cells = next(iter(summary["planners"].values()))["cells"]
    x = {c: i for i, c in enumerate(cells)}
    for j, (p, r) in enumerate(summary["planners"].items()):
        xs = [x.get(c, math.nan) + 0.12 * (j - 1.5) for c in r["cells"]]
        ax.plot(xs, r["turns"]["per_cell"], "o", label=f"{p} (mean {_fmt(r['turns']['mean'])})")
    ax.set_xticks(range(len(cells)), [c.replace("candidate_", "c").replace("/seed ", "/s") for c in cells], rotation=60, fontsize=7)
    ax.set_ylabel("true track vs route, turns [cm]")
    ax.set_title("Turn error per field and seed (field-best; rows / turns tracker)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(f"{stem}.{ext}", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="studies/compare_local_planners.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/local-planners")
    p.add_argument("--work", default="results/studies/local_planners")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override in every cell")
    p.add_argument("--field-set", nargs="?", const="", default=None, metavar="JSON")
    p.add_argument("--half", choices=("holdout", "tune", "all"), default="holdout")
    p.add_argument("--one-per-parent", action="store_true", help="only the first candidate of each GPS parent")
    p.add_argument("--candidates", type=int, default=None, metavar="K")
    p.add_argument("--arms", default=",".join(DEFAULT_ARMS), help=f"comma-separated subset of {', '.join(PLANNERS)}")
    p.add_argument("--gps-trackers", action="store_true", help="also the GPS-only trackers on the same fields")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: the page from the runs already in --work, on the fields where every arm has a run")
    args = p.parse_args(argv)
    command = "python studies/compare_local_planners.py " + " ".join(argv if argv is not None else sys.argv[1:])
    try:
        extra = {}
        for kv in args.set:
            keys, value = parse_override(kv)
            extra[".".join(keys)] = value
        arms = tuple(a for a in args.arms.split(",") if a)
        bad = [a for a in arms if a not in ARMS]
        if bad:
            raise ConfigError(f"--arms: unknown arm(s) {', '.join(bad)}; choose from {', '.join(PLANNERS)}")
        fields, chosen = (field_set_fields(args.field_set, args.half, args.candidates, one_per_parent=args.one_per_parent)
                          if args.field_set is not None else (None, None))
        work = Path(args.work)
        gps = None
        frames = []

        def sweep_table(cfg: SweepConfig, where: Path) -> pd.DataFrame:
            if args.report_only:
                from optnav.sweep.table import read_parts

                done = read_parts(where / "runs")
                done = done[done["variant"].isin(list(cfg.variants))]
                return complete_fields(done, tuple(dict.fromkeys(base_of(v) for v in cfg.variants)))
            tab, summ = run_sweep(cfg, where, workers=args.workers, progress=not args.no_progress, retry_failed=True)
            print(summ.line())
            return tab

        if args.gps_trackers:  # first: the shorter one, and the diagnosis (the NMPC with and without its progress floor and rate cap)
            gwork = work.parent / (work.name + "_gps")
            gtable = sweep_table(build_gps_sweep(args.seeds, extra, fields), gwork)
            gtable = gtable.assign(nmpc_fallback_pct=fallback_share(gwork, gtable))
            gps = summarise(gtable, tuple(GPS_ARMS), GPS_VERDICTS)
            frames.append(gtable.assign(section="gps"))
        sweep = build_sweep(args.seeds, extra, fields)
        sweep = sweep.model_copy(update={"variants": {k: v for k, v in sweep.variants.items() if base_of(k) in arms}})
        table = sweep_table(sweep, work)
        table = table.assign(nmpc_fallback_pct=fallback_share(work, table))
        summary = summarise(table, arms, tuple(v for v in VERDICTS if v[0] in arms and v[1] in arms))
        frames.insert(0, table.assign(section="hybrid"))
        st = stamp()
        versions = sorted({str(v) for f in frames for v in f.get("code_version", pd.Series(dtype=str)).dropna()})
        st["runs_code_versions"] = ", ".join(versions)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "comparison.json").write_text(json.dumps({"stamp": st, "command": command, "overrides": extra, "field_set": chosen,
                                                         **summary, "gps_trackers": gps}, indent=2) + "\n")
        keep = ["section", "variant", "seed", "status", "nmpc_fallback_pct"] + [METRIC_PREFIX + m for m in METRICS.values()]
        both = pd.concat(frames, ignore_index=True)
        both[[c for c in keep if c in both]].to_csv(out / "comparison.csv", index=False)
        (out / "comparison.md").write_text(markdown(summary, st, extra, chosen, gps, command))
        figure(summary, out / "turns")
        print((out / "comparison.md").read_text())
        print(f"written: {out}/comparison.{{json,md,csv}}, {out}/turns.{{png,pdf}}")
    except ConfigError as exc:
        print(f"compare_local_planners: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
