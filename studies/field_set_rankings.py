"""Do the study rankings hold across the calibrated field set?

    .venv/bin/python studies/field_set_rankings.py [--trials 2] [--dwa-seeds 1] [--workers 2]
        [--out runs/field_set_rankings] [--field-set optnav/scenarios/field_set.json] [--skip-dwa]

Two rankings, each re-run on every feasible candidate of the field set (its values under the
study's own keys; :func:`optnav.sweep.design.across_field_set`) on the sweep engine:

1. **Trackers** (``tracker-comparison``: pure pursuit, Stanley, NMPC, LTV-MPC following one
   recording, same seeds): ranked per candidate by the true track against the route, overall and
   in the turns.
2. **DWA gains** (``studies/sweep_dwa_gains.toml``, 27 cells of α × β × γ): ranked per candidate
   by the paper's measure in the row.

Per ranking: the order on each candidate, the pooled order (mean over candidates), whether the
candidate's order equals the pooled one, Kendall's τ against it (``scipy.stats.kendalltau``) and
whether the pooled winner wins there too. Writes ``docs/results/field_set_rankings.md`` (stamped
with the commit and the field set's code version).
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import kendalltau

from optnav.field_set import FIELD_SET, distinct_fields, feasible, load_field_set, subset
from optnav.sweep.stamp import scenario_stamp, stamp_lines
from optnav.sweep.design import SweepConfig, across_field_set, load_sweep
from optnav.sweep.engine import run_sweep

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parent / "docs" / "results"
TRACKERS = ("pure_pursuit", "stanley", "nmpc", "ltv_mpc")
DWA_KEYS = ("dwa.critics.heading.weight", "dwa.critics.clearance.weight", "dwa.critics.velocity.weight")
# Neither ranking reads the camera: the trackers follow GPS alone, the DWA sweep sets oracle
# perception. Candidates that differ only under these prefixes are one field to both (checked on
# a sibling each time, below), so each ranking runs one representative per group.
UNREAD = ("perception.",)


def expand(values: pd.DataFrame, groups: dict[int, list[int]]) -> pd.DataFrame:
    """Representative rows → one row per candidate of its group."""
    rows = {m: values.loc[rep] for rep, members in groups.items() if rep in values.index for m in members}
    return pd.DataFrame(rows).T.sort_index().astype(float).rename_axis("candidate")


def sibling_check(cfg: SweepConfig, data: dict, groups: dict[int, list[int]], rep_table: pd.DataFrame, out: Path,
                  metric_cols: list[str], workers: int) -> str:
    """Run the largest group's second member and require its numbers to equal its representative's
    (the assumption that lets the study skip siblings). Returns the sentence the page prints."""
    rep, members = max(groups.items(), key=lambda kv: len(kv[1]))
    if len(members) < 2:
        return "No two candidates share their GPS and vehicle values: every candidate was run."
    sib = members[1]
    table, _ = run_sweep(across_field_set(cfg, subset(data, [sib])), out, workers=workers, progress=False)
    got = table[table.status == "ok"].copy()
    want = rep_table[rep_table.variant.map(candidate_of) == rep].copy()
    key = [c for c in ("seed", *DWA_KEYS) if c in got]
    a = got.set_index(key)[metric_cols].astype(float).sort_index()
    b = want.set_index(key)[metric_cols].astype(float).sort_index().loc[a.index]
    if len(a) == 0 or not np.allclose(a.to_numpy(), b.to_numpy(), rtol=0.0, atol=1e-12, equal_nan=True):
        raise SystemExit(f"field_set_rankings: candidate {sib} differs from {rep} though they differ only under {UNREAD}: "
                         "the study reads those keys; run it without the grouping")
    return (f"Candidates that differ only under {', '.join(f'`{u}*`' for u in UNREAD)} (which neither ranking reads) are one "
            f"field here: {len(groups)} distinct fields were run, and each candidate takes its field's numbers. Checked: "
            f"candidate {sib} was run too and gives candidate {rep}'s numbers exactly ({len(a)} run{'s' if len(a) != 1 else ''}).")


def candidate_of(variant: str) -> int:
    """'…candidate_<k>' → k."""
    return int(str(variant).rsplit("candidate_", 1)[1])


def ranking_table(values: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """``values``: rows = candidates, columns = the ranked items (lower is better).

    Returns (per-candidate table: order, same as pooled, Kendall τ, pooled winner wins; pooled order)."""
    pooled = list(values.mean(axis=0).sort_values().index)
    rows = []
    for cand, r in values.iterrows():
        order = list(r.sort_values().index)
        tau = kendalltau([pooled.index(x) for x in r.index], [order.index(x) for x in r.index]).statistic
        rows.append({"candidate": cand, "order (best first)": " < ".join(map(str, order)), "same as pooled": order == pooled,
                     "Kendall tau": float(tau), "pooled winner wins": order[0] == pooled[0]})
    return pd.DataFrame(rows), pooled


def trackers(data: dict, groups: dict[int, list[int]], args) -> tuple[dict[str, pd.DataFrame], str]:
    cfg = SweepConfig.model_validate({
        "name": "field_set_trackers", "base": "tracker-comparison", "seeds": [0], "one_trial_per_run": False,
        "set": {**data.get("set", {}), "experiment.trials": args.trials, "sim.progress": False},
    })
    table, summary = run_sweep(across_field_set(cfg, subset(data, list(groups))), Path(args.out) / "trackers",
                               workers=args.workers, progress=True)
    print(summary.line())
    ok = table[table.status == "ok"].copy()
    ok["candidate"] = ok.variant.map(candidate_of)
    out = {}
    for place, metric in (("overall", "lateral_error_mean_cm"), ("turns", "lateral_error_turns_mean_cm"), ("rows", "lateral_error_rows_mean_cm")):
        cols = {t: f"metric.{t}.{metric}" for t in TRACKERS if f"metric.{t}.{metric}" in ok}
        rep = ok.set_index("candidate")[list(cols.values())].rename(columns={v: k for k, v in cols.items()}).astype(float)
        out[place] = expand(rep, groups)
    cols = [f"metric.{t}.lateral_error_mean_cm" for t in TRACKERS if f"metric.{t}.lateral_error_mean_cm" in ok]
    check = sibling_check(cfg, data, groups, ok, Path(args.out) / "trackers-sibling", cols, args.workers)
    return out, check


def dwa(data: dict, groups: dict[int, list[int]], args) -> tuple[pd.DataFrame, str]:
    cfg, _ = load_sweep(HERE / "sweep_dwa_gains.toml")
    cfg = cfg.model_copy(update={"seeds": list(range(args.dwa_seeds))})
    table, summary = run_sweep(across_field_set(cfg, subset(data, list(groups))), Path(args.out) / "dwa",
                               workers=args.workers, progress=True)
    print(summary.line())
    ok = table[table.status == "ok"].copy()
    ok["candidate"] = ok.variant.map(candidate_of)
    ok["cell"] = [" ".join(f"{float(v):g}" for v in vals) for vals in ok[list(DWA_KEYS)].to_numpy()]
    rep = ok.groupby(["candidate", "cell"])["metric.paper_measure_mean_cm"].mean().unstack("cell").astype(float)
    one_cell = cfg.model_copy(update={"grid": {k: v[:1] for k, v in cfg.grid.items()}})  # the check needs one cell
    check = sibling_check(one_cell, data, groups, ok, Path(args.out) / "dwa-sibling", ["metric.paper_measure_mean_cm"], args.workers)
    return expand(rep, groups), check


def section(title: str, what: str, values: pd.DataFrame, show_values: bool) -> list[str]:
    per, pooled = ranking_table(values)
    n_same, n_win = int(per["same as pooled"].sum()), int(per["pooled winner wins"].sum())
    lines = [f"## {title}", "", what, "",
             f"Pooled order (mean over {len(values)} candidates, best first): {' < '.join(map(str, pooled[:8]))}"
             f"{' < …' if len(pooled) > 8 else ''}.", "",
             f"**The pooled order holds on {n_same} of {len(values)} candidates; the pooled winner ({pooled[0]}) wins on "
             f"{n_win} of {len(values)}**; Kendall τ against the pooled order: median {per['Kendall tau'].median():.2f}, "
             f"min {per['Kendall tau'].min():.2f}.", ""]
    if show_values:
        lines += [values.round(2).reset_index().to_markdown(index=False), ""]
    else:
        per = per.assign(**{"order (best first)": per["order (best first)"].map(lambda s: " < ".join(s.split(" < ")[:3]) + " < …")})
    lines += [per.to_markdown(index=False, floatfmt=".2f"), ""]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--field-set", default=str(FIELD_SET))
    ap.add_argument("--trials", type=int, default=2, help="trials per tracker per candidate")
    ap.add_argument("--dwa-seeds", type=int, default=1, help="seeds per DWA cell per candidate")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/field_set_rankings")
    ap.add_argument("--skip-dwa", action="store_true")
    args = ap.parse_args(argv)
    data = load_field_set(args.field_set)
    cands = feasible(data, args.field_set)  # refuses an empty set in one line
    t0, started = time.time(), datetime.now(timezone.utc)
    groups = distinct_fields(data, UNREAD)
    tr, tr_check = trackers(data, groups, args)
    lines = [
        "# Do the rankings hold across the field set? (generated)", "",
        f"Made by `python studies/field_set_rankings.py {' '.join(sys.argv[1:])}`; field set "
        f"`{Path(args.field_set).name}` ({len(cands)} feasible candidates, calibrated at `{data.get('code_version')}`).", "",
        stamp_lines({"tracker-comparison": scenario_stamp("tracker-comparison", data.get("set", {})),
                     "paper-vision": scenario_stamp("paper-vision", data.get("set", {}))}, started=started, wall_s=time.time() - t0), "",
        *section("Trackers, true track vs the route, overall [cm]",
                 f"`tracker-comparison` (its reduced field: 4 paths of 20 m rows), {args.trials} trials per tracker per candidate. "
                 + tr_check, tr["overall"], True),
        *section("Trackers, true track vs the route, turns [cm]", "The same runs, headland turns only.", tr["turns"], True),
    ]
    if not args.skip_dwa:
        cells, dwa_check = dwa(data, groups, args)
        lines += section("DWA gains α β γ (heading, clearance, velocity weights), paper's measure in the row [cm]",
                         f"`studies/sweep_dwa_gains.toml` (oracle perception, 10 m row), {args.dwa_seeds} seed(s) per cell per candidate. "
                         + dwa_check, cells, False)
    lines.append("Finished runs are reused: the wall time above is this invocation's, up to the trackers' table.")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "field_set_rankings.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
