"""What-if study: which field mechanism the simulated hybrid lacks to reach the paper's rows / turns.

    .venv/bin/python studies/hybrid_mechanisms.py [--trials 2] [--workers 1] [--out runs/hybrid_mechanisms]
        [--report docs/results/hybrid_mechanisms.md]

The calibrated field's untuned hybrid prediction misses the paper: the feasible set's
5–95 % interval is rows 5.2–9.4, turns 8.6–12.9 cm against Mwitta & Rains (2024) §3.2.3's
9.5 / 14.6 cm (``docs/results/calibrate_field_hybrid.md``). This study is *not* a tuning: it runs
``paper-hybrid`` at the shipped medoid (``optnav/scenarios/paper-field.toml``), full field, the
scenario's own seeds (recording seed 0, trials 1 … N), once as shipped and once per variant, each
variant one mechanism moved to its prior's upper end or beyond, and reports the paper's measure
(logged GPS track against the recorded path) in rows and turns beside the paper's. Nothing
shipped changes.

Mechanisms (:data:`VARIANTS`), each with the paper's sentence it rests on:

* **(a) the recording's wander** (``operator.*``) and how far the robot follows it in the rows
  (``hybrid.goal_corridor``): "the path profiles for all the runs look the same because they were
  trying to go straight forced by the DWA local planner while the GPS coordinates were not as
  straight", and the average "skewed … by the pre-recorded GPS points not making a smooth straight path";
* **(b) the row-end hand-over** (``hybrid.vision_timeout``, ``hybrid.vision_confirm``): "when
  the robot does not detect the path, at the end of the rows, the robot uses GPS only solution to
  navigate until it detects the path again";
* **(c) what the simulator sets kindly at row ends and in turns** (camera latency, the headland's
  loose soil): "it was skewed at the turning locations".

Runs go on the sweep engine (:func:`optnav.sweep.engine.run_sweep`, one variant per mechanism,
``DIR/``); finished runs are reused, so ``--report`` after a commit re-reads them without
re-simulating. The page lists the code versions its runs were made with.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from optnav.config import ConfigError
from optnav.metrics import METRIC_PREFIX
from optnav.sweep.design import SweepConfig
from optnav.sweep.engine import ARTIFACTS_DIR, run_sweep
from optnav.sweep.stamp import scenario_stamp, stamp_lines

BASE = "paper-hybrid"
PAPER_ROWS_CM, PAPER_TURNS_CM = 9.5, 14.6  # Mwitta & Rains 2024, §3.2.3
SHIPPED = "shipped"


class Variant(NamedTuple):
    mechanism: str  # (a) / (b) / (c)
    what: str  # the change, in words
    set: dict[str, Any]  # dotted overrides on paper-hybrid


VARIANTS: dict[str, Variant] = {
    SHIPPED: Variant("—", "the medoid as shipped (optnav/scenarios/paper-field.toml; vision timeout 1 s, goal corridor 5 cm)", {}),
    "wander_5cm": Variant("(a)", "operator row wander σ 5 cm (the prior's upper end)", {"operator.lateral_sigma": 0.05}),
    "wander_8cm": Variant("(a)", "operator row wander σ 8 cm (beyond the prior)", {"operator.lateral_sigma": 0.08}),
    "wander_slow": Variant("(a)", "operator wander correlation τ 10 s (the prior's upper end: long, smooth bends)",
                           {"operator.perception_tau": 10.0}),
    "wander_8cm_slow": Variant("(a)", "σ 8 cm and τ 10 s together", {"operator.lateral_sigma": 0.08, "operator.perception_tau": 10.0}),
    "straight_rows": Variant("(a)", "DWA goal on the seen centreline, not the recording (goal corridor 0; shipped 5 cm): the robot goes straight",
                             {"hybrid.goal_corridor": 0.0}),
    "straight_rows_8cm": Variant("(a)", "goal corridor 0 and operator row wander σ 8 cm",
                                 {"hybrid.goal_corridor": 0.0, "operator.lateral_sigma": 0.08}),
    "turn_wander_30cm": Variant("(a)", "operator turn wander σ 30 cm (the prior's upper end; shipped 15 cm)",
                                {"operator.turn_lateral_sigma": 0.30}),
    "handover_at_once": Variant("(b)", "hand over to GPS at the first frame without a path (vision timeout 0.2 s)",
                                {"hybrid.vision_timeout": 0.2}),
    "handover_2s": Variant("(b)", "later hand-over: DWA drives 2 s on the last boundaries seen (vision timeout 2 s)",
                           {"hybrid.vision_timeout": 2.0}),
    "handover_2.25s": Variant("(b)", "hand-over 2.25 s late (vision timeout 2.25 s)", {"hybrid.vision_timeout": 2.25}),
    "handover_late": Variant("(b)", "late hand-over: DWA drives 2.5 s on the last boundaries seen (vision timeout 2.5 s)",
                             {"hybrid.vision_timeout": 2.5}),
    "reentry_late": Variant("(b)", "late re-entry: 10 frames (2 s) with a path before DWA takes the row", {"hybrid.vision_confirm": 10}),
    "straight_wander5_handover2s": Variant("(a)+(b)", "goal corridor 0, wander σ 5 cm (the prior's end), vision timeout 2 s",
                                           {"hybrid.goal_corridor": 0.0, "operator.lateral_sigma": 0.05, "hybrid.vision_timeout": 2.0}),
    "straight_8cm_handover_2.25s": Variant("(a)+(b)", "goal corridor 0, wander σ 8 cm, vision timeout 2.25 s (both mechanisms beyond the prior)",
                                           {"hybrid.goal_corridor": 0.0, "operator.lateral_sigma": 0.08, "hybrid.vision_timeout": 2.25}),
    "camera_latency": Variant("(c)", "camera frame 0.4 s old at the planner (shipped 0.182 s inference)", {"camera.latency": 0.4}),
    "loose_headland": Variant("(c)", "half the ground loose soil (shipped 0.2; friction 0.5, more rolling resistance)",
                              {"terrain.loose_soil_fraction": 0.5}),
}


def sweep_config(trials: int) -> SweepConfig:
    """One run per variant, seed 0 (the recording; trials seeds 1 … ``trials``)."""
    return SweepConfig.model_validate({
        "name": "hybrid_mechanisms", "base": BASE, "seeds": [0], "one_trial_per_run": False, "keep_artifacts": True,
        "set": {"experiment.trials": trials, "sim.progress": False},
        "variants": {name: dict(v.set) for name, v in VARIANTS.items()},
    })


def trial_metrics(out: Path, run_id: str) -> list[dict]:
    """The per-trial metrics of one run (its ``metrics.json``'s ``trials``), [] if absent."""
    p = out / ARTIFACTS_DIR / run_id / "metrics.json"
    return json.loads(p.read_text()).get("trials", []) if p.exists() else []


def handover_past_row_end(run_dir: Path) -> float:
    """Mean distance [m] past the row's end (+: into the headland) at which the hybrid hands over
    from DWA to GPS pure pursuit, over every row end of every trial of the run in ``run_dir``.

    The simulator's rows run along x from 0 to ``field.row_length``; a switch counts when it is
    within 3 m of a row end, heading out of the row (|cos yaw| > 0.7). The route's turn arc starts
    ``route.row_entry`` past the row end."""
    past = []
    for trial in sorted(run_dir.glob("trial_*")):
        length = float(json.loads((trial / "scenario.json").read_text())["field"]["row_length"])
        log = pd.read_parquet(trial / "log.parquet", columns=["x", "yaw", "mode"])
        mode, x, c = log["mode"].astype(str).to_numpy(), log["x"].to_numpy(), np.cos(log["yaw"].to_numpy())
        i = np.flatnonzero((mode[:-1] == "dwa") & (mode[1:] == "gps")) + 1
        out_far = (x[i] > length - 3.0) & (c[i] > 0.7)
        out_near = (x[i] < 3.0) & (c[i] < -0.7)
        past += list(x[i][out_far] - length) + list(-x[i][out_near])
    return float(np.mean(past)) if past else float("nan")


def variant_rows(table: pd.DataFrame, out: Path) -> pd.DataFrame:
    """One row per variant: the paper's measure in rows / turns (mean and per trial), the recording's
    own error against the route, completion, and the change against the shipped medoid."""
    rows = []
    for name, v in VARIANTS.items():
        r = table[table["variant"] == name]
        if not len(r):
            rows.append({"variant": name, "mechanism": v.mechanism, "what": v.what, "status": "not run"})
            continue
        r = r.iloc[0]
        trials = trial_metrics(out, r["run_id"])
        from optnav.experiments.completion import completion_counts

        done = completion_counts({k[len(METRIC_PREFIX):]: r[k] for k in r.index if k.startswith(METRIC_PREFIX)})
        rows.append({
            "variant": name, "mechanism": v.mechanism, "what": v.what, "status": r["status"], "error": r.get("error"),
            "rows_cm": r.get(METRIC_PREFIX + "paper_measure_rows_mean_cm"),
            "turns_cm": r.get(METRIC_PREFIX + "paper_measure_turns_mean_cm"),
            "rows_per_trial": [t.get("paper_measure_rows_mean_cm") for t in trials],
            "turns_per_trial": [t.get("paper_measure_turns_mean_cm") for t in trials],
            "recording_rows_cm": r.get(METRIC_PREFIX + "recording.lateral_error_rows_mean_cm"),
            "recording_turns_cm": r.get(METRIC_PREFIX + "recording.lateral_error_turns_mean_cm"),
            "true_rows_cm": r.get(METRIC_PREFIX + "lateral_error_rows_mean_cm"),
            "true_turns_cm": r.get(METRIC_PREFIX + "lateral_error_turns_mean_cm"),
            "handover_m": handover_past_row_end(out / ARTIFACTS_DIR / r["run_id"]),
            "completed": done["trials_completed"], "n_trials": done["n_trials"],
            "plants_run_over": r.get(METRIC_PREFIX + "plants_run_over"),
            "code_version": r.get("code_version"),
        })
    df = pd.DataFrame(rows).set_index("variant")
    for c in ("rows_cm", "turns_cm"):
        df[c] = pd.to_numeric(df.get(c), errors="coerce")
        df[f"d_{c}"] = df[c] - df.loc[SHIPPED, c] if SHIPPED in df.index else np.nan
    return df


def _f(x: Any, spec: str = ".2f") -> str:
    try:
        return "–" if x is None or not np.isfinite(float(x)) else format(float(x), spec)
    except (TypeError, ValueError):
        return "–"


def report(df: pd.DataFrame, argv: list[str], started: datetime, wall_s: float, trials: int) -> str:
    head = [
        "# paper-hybrid: which mechanism is missing (what-if study, generated)", "",
        f"Made by `.venv/bin/python studies/hybrid_mechanisms.py {' '.join(argv)}`: `{BASE}` at the shipped medoid "
        f"(`optnav/scenarios/paper-field.toml`), full field, recording seed 0 and trials 1 … {trials}, one run per variant "
        "(each one mechanism moved; nothing shipped changes). Not a tuning: the variants are read against the paper, never chosen by it.", "",
        stamp_lines({BASE: scenario_stamp(BASE, {"experiment.trials": trials})}, started, wall_s), "",
        f"- runs made with code {', '.join(sorted({str(c) for c in df.get('code_version', pd.Series(dtype=str)).dropna()}))}", "",
        "The paper's measure (logged GPS track against the recorded path) [cm]; Δ against the shipped medoid; "
        "`recording`: the operator's recorded path against the route (true rear axle) [cm]; "
        "`hand-over`: where DWA hands over to GPS pure pursuit at a row end, metres past the row's end, mean over "
        "every row end (the route's turn arc starts 1 m past it: `route.row_entry`); "
        "`completed`: trials driven to the route's end.", "",
        "| variant | mechanism | change | rows | Δ rows | turns | Δ turns | rows per trial | turns per trial | recording rows / turns | hand-over [m] | completed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| **paper** (§3.2.3) | | | **{PAPER_ROWS_CM}** | | **{PAPER_TURNS_CM}** | | | | | | |",
    ]
    body = []
    for name, r in df.iterrows():
        per = lambda xs: " / ".join(_f(x) for x in xs) if isinstance(xs, list) and xs else "–"  # noqa: E731
        body.append(
            f"| {name} | {r['mechanism']} | {r['what']} | {_f(r.get('rows_cm'))} | {_f(r.get('d_rows_cm'), '+.2f')} | "
            f"{_f(r.get('turns_cm'))} | {_f(r.get('d_turns_cm'), '+.2f')} | {per(r.get('rows_per_trial'))} | "
            f"{per(r.get('turns_per_trial'))} | {_f(r.get('recording_rows_cm'))} / {_f(r.get('recording_turns_cm'))} | {_f(r.get('handover_m'), '+.2f')} | "
            f"{_f(r.get('completed'), '.0f')}/{_f(r.get('n_trials'), '.0f')} |")
    tail = ["", "Largest move per mechanism (the largest |Δ| of its single-mechanism variants, against the shipped medoid, cm):", ""]
    for mech in ("(a)", "(b)", "(c)"):
        sub = df[df["mechanism"] == mech]
        if not len(sub) or sub["d_rows_cm"].isna().all():
            continue
        r, t = sub["d_rows_cm"].abs().idxmax(), sub["d_turns_cm"].abs().idxmax()
        tail.append(f"- {mech}: rows {sub.loc[r, 'd_rows_cm']:+.2f} (`{r}`), turns {sub.loc[t, 'd_turns_cm']:+.2f} (`{t}`)")
    return "\n".join(head + body + tail) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", default="runs/hybrid_mechanisms")
    p.add_argument("--report", default=None, help="write the stamped Markdown page here (docs/results/hybrid_mechanisms.md)")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        if args.report:
            from optnav.files import check_out_file

            check_out_file(args.report, "--report")
        started, t0 = datetime.now(timezone.utc), time.perf_counter()
        table, summary = run_sweep(sweep_config(args.trials), out, workers=args.workers, progress=True)
        print(summary.line())
        df = variant_rows(table, out)
        df.to_csv(out / "hybrid_mechanisms.csv")
        text = report(df, argv, started, time.perf_counter() - t0, args.trials)
        print(text)
        if args.report:
            from optnav.files import write_text

            write_text(Path(args.report), text)
            print(f"report: {args.report}")
    except ConfigError as exc:
        print(f"hybrid_mechanisms: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
