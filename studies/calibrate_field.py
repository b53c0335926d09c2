"""Calibration as inference: history matching of the field over cited priors.

    .venv/bin/python studies/calibrate_field.py [--n 32] [--take K] [--trials 2] [--paths N] [--workers 2]
                                                [--out runs/calibrate_field] [--predict-hybrid] [--hybrid-trials 2]

    (the first wave: --n 20 --take 10 --paths 3 --trials 2, ≈ 19 min on 2 loaded cores)

1. **Design**: a Latin hypercube (``scipy.stats.qmc``, seed ``--design-seed``) of ``--n``
   candidates over every prior of ``studies/priors.toml`` (a choice is a column cut into equal
   parts; a prior's ``also`` keys take its value).
2. **Runs** on the sweep engine (:func:`optnav.sweep.engine.run_sweep`, an explicit ``[[point]]``
   design; finished runs in ``--out`` are reused): each candidate drives ``paper-gps`` (record +
   ``--trials`` trials, the first ``--paths`` paths), then ``paper-vision`` (``--trials`` runs) only if
   GPS's observations leave it standing (refocusing), the priors' ``[set]`` on top (the linear
   actuator, the fixed look-ahead).
3. **History matching** (Craig et al. 1997; Vernon et al. 2010): per observation an
   implausibility I = |z − y| / σ, with the paper's ±15 % as the 3σ band (σ = 0.05 y,
   Pukelsheim's 3σ rule, so I ≤ 3 ⇔ within ±15 %):
   GPS 8.3 cm under (rows + turns)/2 *and* length-weighted; vision 4.8 cm. Two hard
   observations rule a candidate out at any violation: GPS turns ≥ 1.3 × rows (§3.1: errors
   "peak around turning locations"), and every trial and run completes (a GPS trial: it completed
   the route, ``route_completed``, driven to its end, neither stopped nor stuck — the paper's robot
   "followed the pre-recorded GPS coordinates"; how closely is the means' job, so the
   98 %-within-0.4 m ``route_covered`` count is printed, not a rule). A candidate is kept when
   max I ≤ 3 and both hold. Plants run over are reported per candidate, never an observation
   (the paper reports none; the tyre-plant clearance rests on assumed sizes).
4. **Writes** ``docs/results/calibrate_field.{md,csv,png}`` (every candidate, the prior and
   posterior ranges; stamped with the commit and the base scenarios' hashes) and
   ``optnav/scenarios/field_set.json`` (the feasible set and its medoid, the candidate nearest
   all others in the priors' unit cube).
5. ``--predict-hybrid``: ``paper-hybrid`` from every feasible candidate, untuned, ``--hybrid-trials``
   trials each: rows and turns as 5–95 % intervals over candidates × trials beside 9.5 / 14.6 cm,
   into ``docs/results/calibrate_field_hybrid.md`` and the field set file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from optnav.experiments.completion import migrate_metrics
from optnav.provenance import code_version, scenario_hash
from optnav.scenario import load_scenario
from optnav.sweep.design import SweepConfig, run_id_for
from optnav.sweep.engine import ARTIFACTS_DIR, run_sweep
from optnav.sweep.priors import Prior, load_priors_and_set
from optnav.sweep.stamp import stamp_lines

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PRIORS = HERE / "priors.toml"
RESULTS = ROOT / "docs" / "results"
FIELD_SET = ROOT / "optnav" / "scenarios" / "field_set.json"

GPS_CM, VISION_CM, RATIO_MIN, TOL = 8.3, 4.8, 1.3, 0.15  # the paper's observations (Mwitta & Rains 2024 §3)
HYBRID_ROWS_CM, HYBRID_TURNS_CM = 9.5, 14.6
CUT = 3.0  # implausibility cut (3σ)
CAMERA_ONLY = "perception."  # priors only the vision and hybrid runs read: refocused for GPS survivors without new GPS runs
VISION_ROW_DONE = 0.95  # a vision run completes when it drives this share of its row (a full run stops at ≈ 0.98: the row end)


def load_priors(path: Path = PRIORS) -> tuple[dict[str, Prior], dict]:
    """(priors: key → :class:`~optnav.sweep.priors.Prior`, [set]) from the priors file, validated."""
    return load_priors_and_set(path)


def design(priors: dict[str, Prior], n: int, seed: int) -> tuple[np.ndarray, list[dict]]:
    """(u: (n, d) unit-cube design, points: the scenario values per candidate, ``also`` keys expanded)."""
    from scipy.stats import qmc

    u = qmc.LatinHypercube(d=len(priors), seed=seed).random(n)
    cols = [p.from_unit(u[:, j]) for j, p in enumerate(priors.values())]
    points = []
    for i in range(n):
        pt: dict = {}
        for (key, p), col in zip(priors.items(), cols):
            pt.update(p.overrides(key, col[i]))
        points.append(pt)
    return u, points


def prior_text(p: Prior, sep: str = " – ") -> str:
    """'{a, b}' or 'low – high unit'."""
    return f"{{{', '.join(map(str, p.values))}}}" if p.discrete else f"{p.low:g}{sep}{p.high:g} {p.unit}".rstrip()


def sweep_config(name: str, bases: dict[str, dict], points: list[dict], fixed: dict, trials: int) -> SweepConfig:
    """The sweep of ``points`` × variants (``bases``: variant → {"base": scenario, other keys of its own})."""
    return SweepConfig.model_validate({
        "name": name, "seeds": [0], "one_trial_per_run": False, "keep_artifacts": True,
        "set": {**fixed, "experiment.trials": trials, "sim.progress": False},
        "variants": bases,
        "point": points,
    })


def run_row(table: pd.DataFrame, variant: str, point: dict) -> dict:
    """The table row of ``point``'s run in ``variant`` (seed 0), {} if it is not there."""
    r = table[table["run_id"] == run_id_for(variant, point, 0)]
    return r.iloc[0].to_dict() if len(r) else {}


def trial_metrics(out: Path, run_id: str) -> list[dict]:
    p = out / ARTIFACTS_DIR / run_id / "metrics.json"
    return json.loads(p.read_text()).get("trials", []) if p.exists() else []


def candidate_table(table: pd.DataFrame, points: list[dict], gps_variant: str = "gps", gps_points: list[dict] | None = None) -> pd.DataFrame:
    """One row per candidate: the observations' simulated values, implausibilities, feasibility.

    The paper's "average lateral deviation" has two readings, (rows + turns)/2 and length-weighted;
    which one the paper used is itself unknown, so a candidate is consistent with the GPS mean when
    it lies within the band under *either* reading (``gps_readings`` names which). Completion:
    every GPS trial completed the route (``trials_completed``; ``gps_covered`` counts those
    also within 0.4 m of the route over 98 % of it, ``trials_covered``, printed only); every vision run drives at least
    ``VISION_ROW_DONE`` of its row (a run the DWA blocks in mid-row has not completed).
    ``gps_points``: where a candidate's GPS runs are those of another point (a refocused child that
    differs from its parent only in keys the GPS experiment does not read), that point.
    """
    def m(r: dict, k: str) -> float:
        v = r.get(f"metric.{k}")
        return math.nan if v is None else float(v)

    rows = []
    for i, pt in enumerate(points):
        row = {"candidate": i, **pt}
        gr, vr = run_row(table, gps_variant, (gps_points or points)[i]), run_row(table, "vision", pt)
        row.update({
            "gps_status": gr.get("status", "missing"), "vision_status": vr.get("status", "missing"),
            "gps_mean_cm": m(gr, "paper_measure_mean_cm"), "gps_weighted_cm": m(gr, "paper_measure_weighted_mean_cm"),
            "gps_rows_cm": m(gr, "paper_measure_rows_mean_cm"), "gps_turns_cm": m(gr, "paper_measure_turns_mean_cm"),
            "gps_completed": m(gr, "trials_completed"), "gps_covered": m(gr, "trials_covered"), "gps_trials": m(gr, "n_trials"),
            "gps_plants_run_over": m(gr, "plants_run_over"),
            "vision_cm": m(vr, "paper_measure_mean_cm"), "vision_row_fraction_min": m(vr, "row_fraction_driven_min"),
            "vision_trials": m(vr, "n_runs"), "vision_plants_run_over": m(vr, "plants_run_over"),
        })
        rows.append(row)
    df = pd.DataFrame(rows)
    sig = lambda y: 0.05 * y  # noqa: E731  ±15 % = 3σ
    df["I_gps_mean"] = (df.gps_mean_cm - GPS_CM).abs() / sig(GPS_CM)
    df["I_gps_weighted"] = (df.gps_weighted_cm - GPS_CM).abs() / sig(GPS_CM)
    df["I_gps"] = df[["I_gps_mean", "I_gps_weighted"]].min(axis=1).fillna(np.inf)  # either reading
    df["gps_readings"] = [
        "+".join(n for n, v in (("mean", a), ("weighted", b)) if v <= CUT) or "-" for a, b in zip(df.I_gps_mean, df.I_gps_weighted)
    ]
    df["I_vision"] = (df.vision_cm - VISION_CM).abs() / sig(VISION_CM)
    df["turns_over_rows"] = df.gps_turns_cm / df.gps_rows_cm
    df["I_max"] = df[["I_gps", "I_vision"]].max(axis=1).fillna(np.inf)
    df["shape_ok"] = df.turns_over_rows >= RATIO_MIN
    df["gps_completed_ok"] = (df.gps_completed == df.gps_trials) & (df.gps_trials > 0)
    df["vision_completed_ok"] = df.vision_row_fraction_min >= VISION_ROW_DONE
    df["completed_ok"] = df.gps_completed_ok & df.vision_completed_ok
    df["gps_ok"] = (df.I_gps <= CUT) & df.shape_ok & df.gps_completed_ok
    df["vision_run"] = df.vision_status != "missing"
    df["feasible"] = (df.I_max <= CUT) & df.shape_ok & df.completed_ok
    return df


def refocus(priors: dict[str, Prior], u: np.ndarray, points: list[dict], parents: list[int], k: int, seed: int
            ) -> tuple[np.ndarray, list[dict], list[dict], list[int]]:
    """Wave 3: each GPS survivor's camera unknowns (priors under ``perception.``, which no GPS run
    reads) re-drawn ``k`` times over their priors (a Latin hypercube per parent): children that
    share the parent's GPS runs and need only vision runs of their own.

    Returns (u, points, gps_points, parent) over parents and children (parent -1: a design candidate)."""
    from scipy.stats import qmc

    names = list(priors)
    cam = [j for j, key in enumerate(names) if key.startswith(CAMERA_ONLY)]
    gps_points, parent = list(points), [-1] * len(points)
    u, points = u.copy(), list(points)
    for i in parents:
        for row in qmc.LatinHypercube(d=len(cam), seed=seed + 1 + i).random(k):
            child, cu = dict(points[i]), u[i].copy()
            for x, j in zip(row, cam):
                p = priors[names[j]]
                child.update(p.overrides(names[j], p.from_unit([x])[0]))
                cu[j] = x
            u = np.vstack([u, cu])
            points.append(child)
            gps_points.append(points[i])
            parent.append(i)
    return u, points, gps_points, parent


def screened(df: pd.DataFrame, cut: float, ratio: float) -> list[int]:
    """Candidates the cheap screening wave leaves standing: a looser cut and shape bound (the
    reduced field's 2 turns and 2 trials are a noisy estimate of the full field's), every trial
    completed."""
    keep = (df.I_gps <= cut) & (df.turns_over_rows >= ratio) & df.gps_completed_ok
    return [int(i) for i in df.index[keep]]


def medoid(u: np.ndarray, feasible: np.ndarray) -> int | None:
    """Index of the feasible candidate with the least summed distance to the others (unit cube)."""
    idx = np.flatnonzero(feasible)
    if not len(idx):
        return None
    x = u[idx]
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)).sum(1)
    return int(idx[int(np.argmin(d))])


def paths(args) -> dict:
    """The GPS and hybrid field's overrides: its first ``--paths`` paths (all 7 of paper-gps's when unset)."""
    return {"route.n_paths": args.paths} if args.paths else {}


def stamp(bases: dict[str, dict], fixed: dict) -> dict:
    from optnav.field_set import as_overrides

    hashes = {}
    for over in bases.values():
        b = over["base"]
        sc = load_scenario(b, as_overrides({**fixed, **{k: x for k, x in over.items() if k != "base"}}))
        hashes[b] = scenario_hash(sc.to_json_dict())
    return {"code_version": code_version(), "scenario_hash": hashes}


def ranges_table(priors: dict, df: pd.DataFrame) -> list[str]:
    feas = df[df.feasible]
    lines = ["| unknown | prior | feasible (posterior) range | medoid |", "|---|---|---|---|"]
    med = df[df.get("medoid", False) == True] if "medoid" in df else feas.iloc[:0]  # noqa: E712
    for key, p in priors.items():
        unit, prior = p.unit, prior_text(p)
        if not len(feas):
            post = "none feasible"
        elif p.discrete:
            post = "{" + ", ".join(f"{c}: {int((feas[key] == c).sum())}" for c in p.values) + "}"
        else:
            post = f"{feas[key].min():.3g} – {feas[key].max():.3g} {unit}"
        mv = med[key].iloc[0] if len(med) else ""
        mv = mv.item() if hasattr(mv, "item") else mv  # numpy scalars: a bool prints as a bool
        lines.append(f"| `{key}` | {prior} | {post} | {mv if isinstance(mv, (bool, str)) else f'{mv:.3g}'} |")
    return lines


def figure(priors: dict, df: pd.DataFrame, path: Path) -> None:
    from optnav.figures.style import new_figure, paper_style, save

    keys = list(priors)
    with paper_style():
        fig, ax = new_figure("page", aspect=0.6)
        for j, key in enumerate(keys):
            p = priors[key]
            if p.discrete:
                cols = df[key].map(lambda v: p.values.index(v) / max(1, len(p.values) - 1))  # noqa: B023 - mapped at once
            else:
                cols = (df[key] - p.low) / (p.high - p.low)
            ax.plot([0, 1], [j, j], color="0.85", lw=6, solid_capstyle="butt", zorder=0)
            ax.scatter(cols[~df.feasible], np.full((~df.feasible).sum(), j), s=8, color="0.6", marker="x", label="ruled out" if j == 0 else None)
            ax.scatter(cols[df.feasible], np.full(df.feasible.sum(), j), s=16, color="C0", label="feasible" if j == 0 else None)
            if df.feasible.any():
                ax.plot([cols[df.feasible].min(), cols[df.feasible].max()], [j, j], color="C0", lw=2)
            if "medoid" in df and df.medoid.any():
                ax.scatter(cols[df.medoid], [j], s=40, facecolor="none", edgecolor="C3", label="medoid" if j == 0 else None)
        ax.set_yticks(range(len(keys)), [k.split(".", 1)[-1] for k in keys], fontsize=6)
        ax.set_xlabel("position in the prior range (0 = low, 1 = high)")
        ax.set_title(f"history matching: {int(df.feasible.sum())} of {len(df)} candidates feasible")
        ax.legend(fontsize=6, loc="lower right")
        save(fig, path, formats=("png",))


def _ruled_out(df: pd.DataFrame, i_col: str, ratio_col: str, ratio: float, done: pd.Series, cut: float) -> str:
    """'k by a mean, k by the shape, k by completion' over the rows of ``df``."""
    return (f"{int((df[i_col].fillna(np.inf) > cut).sum())} by the mean, {int((df[ratio_col].fillna(0) < ratio).sum())} by the shape, "
            f"{int((~done).sum())} by completion")


def write_report(priors, df, meta, wall_s, args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    df.to_csv(RESULTS / "calibrate_field.csv", index=False)
    figure(priors, df, RESULTS / "calibrate_field")
    n_f = int(df.feasible.sum())
    df = df.assign(steer_rate_deg_s=np.degrees(df["vehicle.steer_stroke_speed"] / df["vehicle.steer_arm"]),
                   gps_completed_of=[f"{a:.0f}/{b:.0f}" if b == b else "" for a, b in zip(df.gps_completed, df.gps_trials)],
                   gps_covered_of=[f"{a:.0f}/{b:.0f}" if b == b else "" for a, b in zip(df.gps_covered, df.gps_trials)])
    cols = ["candidate", "parent", "perception.error_model_scale", "steer_rate_deg_s", "pure_pursuit.lookahead", "sensors.imu1.declination_deg", "sensors.gps.latency",
            "vehicle.antenna_x"]
    if "screen_passed" in df:
        df = df.assign(screen=[f"{m:.1f} ({t / r if r else math.nan:.2f}) {c:.0f}/{n:.0f}" if n == n else "failed"
                               for m, t, r, c, n in zip(df.screen_gps_mean_cm, df.screen_gps_turns_cm, df.screen_gps_rows_cm,
                                                        df.screen_gps_completed, df.screen_gps_trials)])
        cols.append("screen")
    cols += ["gps_mean_cm", "gps_weighted_cm", "gps_rows_cm", "gps_turns_cm", "turns_over_rows", "gps_completed_of", "gps_covered_of", "gps_readings",
             "gps_plants_run_over", "vision_cm", "vision_row_fraction_min", "I_max", "feasible"]
    full = df[(df.gps_status != "missing") & (df.parent < 0)]
    stages = []
    design_df = df[df.parent < 0]
    if "screen_passed" in df:
        stages.append(
            f"**Wave 1, screening** ({len(design_df)} candidates; paper-gps on the first {args.screen_paths} of its 7 paths, "
            f"record + {args.screen_trials} trials; kept at I ≤ {args.screen_cut:g} under either reading, turns/rows ≥ "
            f"{args.screen_ratio:g}, every trial completed): {int(design_df.screen_passed.sum())} go on; ruled out "
            + _ruled_out(design_df, "screen_I_gps", "screen_turns_over_rows", args.screen_ratio,
                         design_df.screen_gps_completed == design_df.screen_gps_trials, args.screen_cut) + " (a candidate can fail several).")
    stages.append(
        f"**Wave 2, the full field** ({len(full)} candidates; paper-gps as shipped: all 7 paths, record + {args.trials} trials; "
        f"then paper-vision, {args.trials} runs, where GPS left the candidate standing): GPS ruled out "
        + _ruled_out(full, "I_gps", "turns_over_rows", RATIO_MIN, full.gps_completed_ok, CUT)
        + ".")
    vis = df[df.vision_run]
    if (df.parent >= 0).any():
        stages.append(
            f"**Wave 3, refocusing the camera** (the priors under `{CAMERA_ONLY}`, which no GPS run reads, re-drawn "
            f"{args.refocus_camera} times for each of the {int(full.gps_ok.sum())} GPS survivors: children that share "
            f"their parent's GPS runs; `parent` in the table).")
    stages.append(
        f"**Vision** ({args.trials} paper-vision runs per candidate) ran for {len(vis)} and ruled out "
        f"{int((~((vis.I_vision <= CUT) & vis.vision_completed_ok)).sum())} ({int((~vis.vision_completed_ok).sum())} with a run "
        f"blocked before {VISION_ROW_DONE:.0%} of its row, {int((vis.I_vision > CUT).sum())} by the mean).")
    load = os.getloadavg()
    readings = df[df.feasible].gps_readings.value_counts().to_dict()
    lines = [
        "# Field calibration by history matching (generated)",
        "",
        f"Made by `{' '.join(['python', 'studies/calibrate_field.py', *sys.argv[1:]])}` (scenario hashes with the priors' [set]):",
        "",
        stamp_lines(meta["scenario_hash"], wall_s=wall_s),
        "",
        f"Design: Latin hypercube, {len(design_df)} candidates, seed {args.design_seed}, over {len(priors)} priors (`studies/priors.toml`). "
        f"Time: {meta['run_time']['runs']} runs, {meta['run_time']['worker_s'] / 60:.1f} min of worker time, "
        f"{meta['run_time']['span_s'] / 60:.1f} min from the first run's start to the last one's end "
        f"({args.workers} workers, {os.cpu_count()} cores; load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}); "
        f"this invocation {wall_s / 60:.1f} min (finished runs are reused).",
        "",
        f"Observations: GPS {GPS_CM} cm ±{TOL:.0%} under (rows+turns)/2 *or* length-weighted (the paper's reading of "
        f"'average' is unknown, so either is allowed; the table names which hold); vision {VISION_CM} cm ±{TOL:.0%} "
        f"(implausibility I = |z−y|/(0.05 y), kept at I ≤ {CUT:g}); GPS turns ≥ {RATIO_MIN} × rows; every GPS trial completes the "
        f"route, driven to its end (`gps_completed_of`; `gps_covered_of`: of those, ≥ 98 % of the route within 0.4 m, printed, not a rule) "
        f"and every vision run drives ≥ {VISION_ROW_DONE:.0%} of its row. Plants run over: reported, not an observation.",
        "",
        *[f"- {x}" for x in stages],
        "",
        f"**{n_f} of {len(df)} candidates feasible**" + (f" ({len(design_df)} of the design, {len(df) - len(design_df)} wave-3 children)" if len(df) > len(design_df) else "") + (f" (GPS mean within the band under: {readings})." if n_f else "."),
        "",
        "## Prior and posterior ranges",
        "",
        *ranges_table(priors, df),
        "",
        "## Every candidate",
        "",
        "Every candidate that reached the full field (all of them, screening included: `docs/results/calibrate_field.csv`). "
        "`screen`: the screening wave's P [cm] (turns/rows) completed; `parent` ≥ 0: a wave-3 child (its GPS columns are its "
        "parent's runs); the other columns: the full field.",
        "",
        df[df.gps_status != "missing"][cols].to_markdown(index=False, floatfmt=".2f"),
        "",
    ]
    (RESULTS / "calibrate_field.md").write_text("\n".join(lines))


def write_field_set(priors, fixed, df, u, meta, args) -> dict:
    feas = df[df.feasible]
    keys = [k for key, p in priors.items() for k in [key, *p.also]]
    cands = []
    for _, r in feas.iterrows():
        cands.append({"candidate": int(r.candidate), "values": {k: (r[k].item() if hasattr(r[k], "item") else r[k]) for k in keys},
                      **{c: float(r[c]) for c in ("gps_mean_cm", "gps_weighted_cm", "gps_rows_cm", "gps_turns_cm", "vision_cm", "gps_plants_run_over")}})
    med = df.loc[df.medoid, "candidate"]
    ran = df[df.gps_status == "ok"]
    closest = None
    if len(ran):  # what came nearest: the least implausible of the candidates whose GPS runs ran
        r = ran.loc[ran.I_max.idxmin()]
        closest = {"candidate": int(r.candidate), "I_max": float(r.I_max), "values": {k: (r[k].item() if hasattr(r[k], "item") else r[k]) for k in keys},
                   **{c: float(r[c]) for c in ("gps_mean_cm", "gps_rows_cm", "gps_turns_cm", "gps_completed", "gps_trials", "gps_plants_run_over")}}
    data = {
        "about": "the calibrated field set: every candidate of studies/calibrate_field.py the paper's observations do not rule out; "
                 "'set' holds what every candidate shares, 'medoid' the representative the paper-* scenarios take",
        **meta, "design": {"sampler": "lhs", "n": len(df), "seed": args.design_seed, "trials": args.trials, "gps_paths": args.paths or 7},
        "set": fixed, "medoid": int(med.iloc[0]) if len(med) else None, "candidates": cands,
        "n_run": int(len(ran)), "least_implausible": closest,
    }
    FIELD_SET.write_text(json.dumps(data, indent=1, default=float) + "\n")
    return data


PAPER_FIELD = ROOT / "optnav" / "scenarios" / "paper-field.toml"


def write_paper_field(priors: dict, data: dict) -> None:
    """``optnav/scenarios/paper-field.toml``: the base of the paper-* scenarios, the field set's
    medoid (every prior's value and the set's shared keys), each key with its prior range."""
    from optnav.field_set import as_overrides, candidate_values

    med = next(c for c in data["candidates"] if c["candidate"] == data["medoid"])
    values = candidate_values(data, med)
    tables: dict[str, list[str]] = {}
    for key, v in values.items():
        table, _, leaf = key.rpartition(".")
        p = priors.get(key) or next((q for q in priors.values() if key in q.also), None)
        note = "shared by every candidate (studies/priors.toml [set])"
        if p is not None:
            note = f"prior {prior_text(p, '-')}"
        tables.setdefault(table, []).append(f"{as_overrides({leaf: v})[0].replace('=', ' = ', 1):40s}  # {note}")
    lines = [
        "# GENERATED by `python studies/calibrate_field.py` (do not edit by hand): the calibrated field the",
        "# paper-* scenarios take as their base: the medoid of the field set (optnav/scenarios/field_set.json,",
        f"# candidate {data['medoid']} of {data['design']['n']}; docs/results/calibrate_field.md), code {data['code_version']}.",
        "# Each value lies in its prior (studies/priors.toml, with the sources); the whole feasible set:",
        "#     optnav run paper-gps --field-set",
        'name = "paper-field"',
        'description = "The calibrated field of the paper-* scenarios: the medoid of the history-matched field set."',
    ]
    for table, rows in tables.items():
        lines += ["", f"[{table}]", *rows]
    PAPER_FIELD.write_text("\n".join(lines) + "\n")


def predict_hybrid(data: dict, args) -> None:
    """paper-hybrid from every feasible candidate, untuned: rows / turns 5–95 % over candidates × trials."""
    pts = [c["values"] for c in data["candidates"]]
    if not pts:
        print("no feasible candidate: nothing to predict")
        return
    out = Path(args.out) / "hybrid"
    cfg_bases = {"hybrid": {"base": "paper-hybrid", **paths(args)}}
    cfg = sweep_config("predict_hybrid", cfg_bases, pts, data["set"], args.hybrid_trials)
    t0 = time.time()
    table, summary = run_sweep(cfg, out, workers=args.workers, progress=True)
    wall = time.time() - t0
    rows, turns, per = [], [], []
    for c, pt in zip(data["candidates"], pts):
        trials = trial_metrics(out, run_id_for("hybrid", pt, 0))
        trials = [migrate_metrics(t) for t in trials]  # a cached run's trials in the one meaning
        done = [t for t in trials if t.get("route_completed")]
        covered = [t for t in done if t.get("route_covered")]
        tr = [t["paper_measure_rows_mean_cm"] for t in trials]
        tt = [t["paper_measure_turns_mean_cm"] for t in trials]
        rows += tr
        turns += tt
        c["hybrid"] = {"rows_cm": float(np.mean(tr)) if tr else None, "turns_cm": float(np.mean(tt)) if tt else None,
                       "completed": len(done), "covered": len(covered), "trials": len(trials),
                       "plants_run_over": float(np.mean([t.get("plants_run_over", math.nan) for t in trials])) if trials else None}
        per.append((c["candidate"], c["hybrid"]))
    q = lambda a: (float(np.percentile(a, 5)), float(np.percentile(a, 95))) if a else (math.nan, math.nan)  # noqa: E731
    data["hybrid_interval"] = {"rows_cm": q(rows), "turns_cm": q(turns), "n": len(rows), "trials_per_candidate": args.hybrid_trials}
    FIELD_SET.write_text(json.dumps(data, indent=1, default=float) + "\n")
    lines = [
        "# paper-hybrid predicted from the feasible field set, untuned (generated)",
        "",
        f"Made by `python studies/calibrate_field.py {' '.join(sys.argv[1:])}`: "
        f"{len(pts)} feasible candidates × {args.hybrid_trials} trials"
        f"{f' on the first {args.paths} of its 7 paths' if args.paths else ''} (every candidate's values over the scenario).",
        "",
        stamp_lines({"paper-hybrid": stamp(cfg_bases, data["set"])["scenario_hash"]["paper-hybrid"]}, wall_s=wall),
        "",
        "| | paper | 5–95 % over candidates × trials |",
        "|---|---|---|",
        f"| rows [cm] | {HYBRID_ROWS_CM} | {q(rows)[0]:.1f} – {q(rows)[1]:.1f} |",
        f"| turns [cm] | {HYBRID_TURNS_CM} | {q(turns)[0]:.1f} – {q(turns)[1]:.1f} |",
        "",
        "| candidate | rows [cm] | turns [cm] | completed | of those covered (≥ 98 % within 0.4 m) | plants run over |",
        "|---|---|---|---|---|---|",
        *[f"| {c}{' (medoid)' if c == data['medoid'] else ''} | {h['rows_cm']:.2f} | {h['turns_cm']:.2f} | {h['completed']}/{h['trials']} | {h.get('covered', '—')} | {h['plants_run_over']:.0f} |"
          for c, h in per if h["rows_cm"] is not None],
        "",
    ]
    (RESULTS / "calibrate_field_hybrid.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=32, help="candidates in the design")
    ap.add_argument("--design-seed", type=int, default=0)
    ap.add_argument("--take", type=int, default=None, help="run only the first K candidates of the n-point design")
    ap.add_argument("--trials", type=int, default=2, help="trials (GPS) and runs (vision) per candidate")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/calibrate_field")
    ap.add_argument("--predict-hybrid", action="store_true", help="then paper-hybrid from every feasible candidate")
    ap.add_argument("--hybrid-only", action="store_true", help="only the hybrid prediction, from the shipped field set")
    ap.add_argument("--hybrid-trials", type=int, default=2)
    ap.add_argument("--paths", type=int, default=None, help="GPS and hybrid runs cover the first N paths of the field (default: all 7)")
    ap.add_argument("--screen-paths", type=int, default=None,
                    help="first a screening wave of every candidate on the first N paths (then only its survivors on the full field)")
    ap.add_argument("--screen-trials", type=int, default=2, help="trials per candidate in the screening wave")
    ap.add_argument("--screen-cut", type=float, default=6.0, help="screening: keep candidates with GPS implausibility <= this (6 = ±30 %%)")
    ap.add_argument("--refocus-camera", type=int, default=0, metavar="K",
                    help="wave 3: re-draw the camera's unknowns (perception.*, read by no GPS run) K times for each GPS survivor")
    ap.add_argument("--screen-ratio", type=float, default=1.0, help="screening: keep candidates with turns/rows >= this")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra override for every run (TOML value), e.g. a smaller field for a smoke test")
    args = ap.parse_args(argv)
    if args.n < 2 or args.trials < 1 or args.workers < 1:
        print("calibrate_field: --n >= 2, --trials >= 1, --workers >= 1", file=sys.stderr)
        return 2
    priors, fixed = load_priors()
    for kv in args.set:
        key, _, val = kv.partition("=")
        fixed[key] = tomllib.loads(f"v = {val}")["v"] if val else None
    if args.hybrid_only:
        predict_hybrid(json.loads(FIELD_SET.read_text()), args)
        return 0
    u, points = design(priors, args.n, args.design_seed)
    if args.take:  # the first K candidates of the n-point design (a smaller wave on a busy machine)
        u, points = u[: args.take], points[: args.take]
    bases = {"gps": {"base": "paper-gps", **paths(args)}, "vision": {"base": "paper-vision"}}
    meta = stamp(bases, fixed)
    out = Path(args.out) / "design"
    t0 = time.time()
    tables = []
    alive = list(range(len(points)))
    if args.screen_paths:
        # wave 1, screening: every candidate on the first --screen-paths paths, --screen-trials
        # trials; history matching refocuses: what it rules out needs no full-field run
        screen = {"gps_screen": {"base": "paper-gps", "route.n_paths": args.screen_paths}}
        tab, s0 = run_sweep(sweep_config("calibrate_field", screen, points, fixed, args.screen_trials), out,
                            workers=args.workers, progress=True, force=True)
        print(s0.line())
        tables.append(tab)
        alive = screened(candidate_table(tab, points, "gps_screen"), args.screen_cut, args.screen_ratio)
        print(f"screening: {len(alive)} of {len(points)} candidates go on to the full field")
    # wave 2: GPS on the field of paper-gps; then vision only where GPS leaves the candidate standing
    gps, s1 = run_sweep(sweep_config("calibrate_field", {"gps": bases["gps"]}, [points[i] for i in alive], fixed, args.trials),
                        out, workers=args.workers, progress=True, force=True) if alive else (pd.DataFrame(columns=["run_id", "status"]), None)
    if s1 is not None:
        print(s1.line())
    tables.append(gps)
    df = candidate_table(gps, points)
    alive = [i for i in alive if df.gps_ok[i]]
    gps_points, parent = list(points), [-1] * len(points)
    if args.refocus_camera and alive:
        n0 = len(points)
        u, points, gps_points, parent = refocus(priors, u, points, alive, args.refocus_camera, args.design_seed)
        alive = alive + list(range(n0, len(points)))
        print(f"refocusing: the camera's unknowns re-drawn {args.refocus_camera} times for each GPS survivor: {len(alive)} vision candidates")
    if alive:
        vis, s2 = run_sweep(sweep_config("calibrate_field", {"vision": bases["vision"]}, [points[i] for i in alive], fixed, args.trials),
                            out, workers=args.workers, progress=True, force=True)
        print(s2.line())
        tables.append(vis)
    table = pd.concat(tables, ignore_index=True).drop_duplicates("run_id", keep="last")  # each sweep returns its folder's whole table
    wall = time.time() - t0
    df = candidate_table(table, points, gps_points=gps_points)
    df["parent"] = parent
    if args.screen_paths:
        sc = candidate_table(table, points, "gps_screen", gps_points)
        df = df.join(sc[["gps_mean_cm", "gps_rows_cm", "gps_turns_cm", "turns_over_rows", "I_gps", "gps_completed", "gps_trials"]]
                     .add_prefix("screen_"))
        df["screen_passed"] = df.index.isin(screened(sc, args.screen_cut, args.screen_ratio))
    ids = {run_id_for(v, pt, 0) for v in ("gps_screen", "gps", "vision") for pt in [*points, *gps_points]}
    ok = table[table.status.isin(["ok", "failed"]) & table.run_id.isin(ids)]
    meta["run_time"] = {"runs": int(len(ok)), "worker_s": float(ok.wall_s.sum()),
                        "span_s": float(ok.finished_at.max() - (ok.finished_at - ok.wall_s).min()) if len(ok) else 0.0}
    df["medoid"] = False
    k = medoid(u, df.feasible.to_numpy())
    if k is not None:
        df.loc[k, "medoid"] = True
    write_report(priors, df, meta, wall, args)
    data = write_field_set(priors, fixed, df, u, meta, args)
    if data["medoid"] is not None:
        write_paper_field(priors, data)
    print(f"{int(df.feasible.sum())} of {len(df)} feasible; medoid {k}; {wall / 60:.1f} min; docs/results/calibrate_field.md")
    if args.predict_hybrid:
        predict_hybrid(data, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
