"""Reproduce Mwitta & Rains (2024): the three navigation solutions, 4 trials each, and the
U-Net segmentation metrics, each beside the paper's numbers.

    .venv/bin/python studies/reproduce_paper.py [--out results/studies/reproduce_paper] [--workers 2]

Writes into --out: ``lateral_deviation.md/.csv`` (overall / rows / turns, cm, mean ± std over
the trials, next to the paper's 8.3 / 4.8 / 12.1 / 9.5 / 14.6 cm), ``segmentation.md/.csv``
(next to its Table 1: 93.5 % PA, 87.8 % F1, 79.5 % IoU), ``report.md`` (both tables and what
differs from the paper), the sweep table ``results.parquet`` and figures in ``figures/``; and the
stamped results page ``docs/results/reproduce_paper.md`` (``--results-dir``) that the docs include.
"camera" is the scenario's own camera: the calibrated real-image error model unless
``--set perception.mode=unet``.
A solution whose pieces are missing is listed as not run, with the reason — never a number.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from optnav.config import ConfigError, validate
from optnav.sweep.report import _results_dir, fmt_mean_std, markdown, plot_dir, publish, results_stamp, study_parser, write_table
from optnav.sweep.engine import run_sweep
from optnav.sweep.design import SweepConfig

# solution → (built-in scenario, name in the paper)
SOLUTIONS = {
    "gps": ("paper-gps", "GPS + pure pursuit (§2.3)"),
    "vision": ("paper-vision", "camera + DWA, within rows (§2.4)"),
    "hybrid": ("paper-hybrid", "GPS + camera + DWA (§2.6)"),
}
# (solution, part) → the paper's mean lateral deviation [cm]; part = metric name
PAPER_CM = {
    ("gps", "overall"): 8.3,
    ("vision", "rows"): 4.8,
    ("hybrid", "overall"): 12.1,
    ("hybrid", "rows"): 9.5,
    ("hybrid", "turns"): 14.6,
}
# the paper's measure: the logged GPS track against the recorded path (vision: the ideal centre
# line); overall = (rows + turns) / 2 as the paper computes it (optnav.metrics.rows_turns_means)
PARTS = {"overall": "paper_measure_mean_cm", "rows": "paper_measure_rows_mean_cm", "turns": "paper_measure_turns_mean_cm"}
PAPER_SEG = {"pixel_accuracy": 93.5, "precision": None, "recall": None, "iou": 79.5, "f1": 87.8, "ms_per_image": 182.0, "fps": 5.0}
TRIALS = 4

DIFFERENCES = """\
What differs from the paper (read the numbers with this in mind):

- The field, the robot and the sensors are simulated (optnav.sim2d: pymunk rigid body with tyre
  slip, seeded rough ground with gullies, RTK-GPS / two IMUs / encoders with modelled noise),
  not the cotton field at Tifton, GA; the layout follows the paper (4-row plots, 0.97 m rows)
  but each scenario's default field is smaller than the 48 plots unless set otherwise.
- The camera of the vision and hybrid solutions is the calibrated real-image error model
  (``perception.mode = "error-model"``: the CRDLD network's lane residuals, scaled), not a
  network on the robot; ``--set perception.mode=unet`` runs the shipped U-Net on the synthetic
  camera instead. The paper's U-Net ran on a Jetson AGX Xavier on real images; inference times
  here are this machine's.
- The segmentation metrics on real images use CRDLD (sugar beet, Lincoln UK) with path masks
  derived from its labelled row lines, not the paper's cotton images.
- A trial here is one seed of the sweep: its own field (``field.seed`` follows the scenario's
  seed), and for the GPS and hybrid solutions its own recording run first (the paper recorded
  once and followed it four times), so trials run in parallel.
- The lateral deviation is the paper's measure: the logged GPS antenna track against the
  recorded path (vision: against the ideal centre line) sampled every 0.05 m; a trial that
  stops safely before the end (hybrid: GPS lost with no path in view) counts its uncovered
  part with its full distance, so one stopped trial dominates the mean: read per_trial_cm.
"""


def sweep_for(available: dict[str, str], seeds: list[int]) -> SweepConfig:
    return validate(
        SweepConfig,
        {
            "name": "reproduce_paper",
            "description": "the paper's three solutions, 4 trials each",
            "seeds": seeds,
            "set": {"sim.progress": False},
            "variants": {sol: {"base": base} for sol, base in available.items()},
        },
    )


def check_solutions() -> tuple[dict[str, str], dict[str, str]]:
    """Which solutions can run: (solution → scenario) and (solution → why not)."""
    from optnav.scenario import load_scenario

    ok, missing = {}, {}
    for sol, (scen, _) in SOLUTIONS.items():
        try:
            load_scenario(scen)
        except ConfigError as exc:
            missing[sol] = str(exc)
            continue
        except Exception as exc:  # a piece that is not importable yet
            missing[sol] = f"{type(exc).__name__}: {exc}"
            continue
        ok[sol] = scen
    return ok, missing


def lateral_table(table: pd.DataFrame | None, missing: dict[str, str]) -> pd.DataFrame:
    """One row per (solution, part) that the paper reports or we measured: paper vs ours, with
    each trial's value, how many trials completed the route (driven to its end: ``route_completed``;
    and of them how many covered it, ≥ 98 % within 0.4 m: ``route_covered``) and why the others stopped."""
    rows = []
    for sol, (_scen, title) in SOLUTIONS.items():
        for part, metric in PARTS.items():
            paper = PAPER_CM.get((sol, part))
            entry = {"solution": title, "part": part, "paper_cm": "—" if paper is None else f"{paper:.1f}"}
            if sol in missing:
                if paper is not None:
                    rows.append({**entry, "ours_cm": "not run", "per_trial_cm": "", "completed": "", "note": missing[sol]})
                continue
            runs = table[table["variant"] == sol].sort_values("seed")
            ok = runs[runs["status"] == "ok"]
            col = f"metric.{metric}"
            vals = ok[col].dropna() if col in ok else pd.Series(dtype=float)
            if not len(vals) and paper is None:
                continue  # e.g. turns of the within-row vision runs
            covered = ok["metric.route_covered"] if "metric.route_covered" in ok else pd.Series(dtype=object)
            ran = ok["metric.trials_completed"] if "metric.trials_completed" in ok else pd.Series(dtype=object)
            ran_all = pd.to_numeric(ran, errors="coerce").fillna(0).ge(1)  # each run is one trial
            notes = []
            if len(ok) < len(runs):
                notes.append(f"{len(runs) - len(ok)} failed: {runs.loc[runs['status'] != 'ok', 'error'].iloc[0]}")
            if "metric.stop_reason" in ok and ran.notna().any():  # why a trial did not complete the route
                stops = ok.loc[~ran_all, "metric.stop_reason"].dropna().unique().tolist()
                notes += [r if r.startswith("stopped") else f"stopped: {r}" for r in stops]
            entry.update(
                ours_cm=fmt_mean_std(vals.mean() if len(vals) else None, vals.std() if len(vals) > 1 else None),
                per_trial_cm=", ".join(f"{v:.1f}" for v in vals),
                completed=(f"{int(ran_all.sum())}/{len(runs)} completed, "
                           f"{int(covered.astype(object).eq(True).sum())} covered (≥ 98 % within 0.4 m)") if ran.notna().any() else f"{len(ok)}/{len(runs)} ran",
                note="; ".join(notes),
            )
            rows.append(entry)
    return pd.DataFrame(rows)


def segmentation_table(out: Path, n_images: int) -> pd.DataFrame:
    """Table-1 metrics of the shipped checkpoints: synthetic held-out renders and CRDLD val."""
    rows = []
    try:
        from optnav.perception.config import CRDLD_ROOT, DEFAULT_WEIGHTS
        from optnav.sim2d.datasets import write_synthetic
        from optnav.perception.network.evaluate import evaluate_crdld, evaluate_synthetic
    except Exception as exc:
        return pd.DataFrame([{"data": "—", "note": f"not run: perception evaluation unavailable ({type(exc).__name__}: {exc})"}])

    def run(name: str, fn, *args) -> None:
        try:
            res = fn(*args)
        except Exception as exc:
            rows.append({"data": name, "note": f"not run: {type(exc).__name__}: {exc}"})
            return
        row = {"data": name}
        for k in ("pixel_accuracy", "precision", "recall", "iou", "f1"):
            row[f"{k}_pct"] = 100.0 * res[k] if res.get(k) is not None else None
        row["ms_per_image"] = res.get("ms_per_image", res.get("inference_ms"))
        row["fps"] = res.get("fps")
        row["images"] = res.get("images")
        row["note"] = "this CPU"
        rows.append(row)

    synth = DEFAULT_WEIGHTS["synthetic"]
    if synth.exists():
        heldout = out / "segmentation_heldout"
        if not heldout.is_dir() or not any(heldout.iterdir()):
            write_synthetic(heldout, n_images, seed=12345, split="heldout", progress=False)
        run("synthetic renders, held-out conditions", evaluate_synthetic, heldout, synth)
    else:
        rows.append({"data": "synthetic renders", "note": f"not run: no checkpoint at {synth}"})
    real = DEFAULT_WEIGHTS["crdld"]
    if real.exists() and (CRDLD_ROOT / "val").is_dir():
        run("CRDLD val (real, derived path masks)", evaluate_crdld, CRDLD_ROOT / "val", real, n_images)
    else:
        why = f"no checkpoint at {real}" if not real.exists() else f"no CRDLD images at {CRDLD_ROOT / 'val'}"
        rows.append({"data": "CRDLD val (real)", "note": f"not run: {why}"})
    paper = {"data": "paper, Table 1 (cotton, Jetson AGX Xavier)", "note": "published"}
    paper.update({f"{k}_pct": v for k, v in PAPER_SEG.items() if k not in ("ms_per_image", "fps")})
    paper.update(ms_per_image=PAPER_SEG["ms_per_image"], fps=PAPER_SEG["fps"])
    return pd.DataFrame([paper] + rows)


def main(argv: list[str] | None = None) -> int:
    p = study_parser("reproduce_paper", __doc__.splitlines()[0])
    p.add_argument("--seg-images", type=int, default=200, help="images per segmentation evaluation")
    p.add_argument("--skip-segmentation", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.seeds or TRIALS))

    available, missing = check_solutions()
    for sol, why in missing.items():
        print(f"reproduce_paper: solution '{SOLUTIONS[sol][1]}' ({SOLUTIONS[sol][0]}) could not run: {why}", file=sys.stderr)
    table = None
    if available:
        try:
            table, summary = run_sweep(sweep_for(available, seeds), out, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress)
        except ConfigError as exc:
            print(f"reproduce_paper: {exc}", file=sys.stderr)
            return 2
        print(summary.line())
    lat = lateral_table(table, missing)
    written = write_table(lat, out / "lateral_deviation", floatfmt=".1f")
    seg = pd.DataFrame([{"data": "—", "note": "skipped (--skip-segmentation)"}]) if args.skip_segmentation else segmentation_table(out, args.seg_images)
    written += write_table(seg, out / "segmentation", floatfmt=".1f")
    if table is not None and (table["status"] == "ok").any():
        written += plot_dir(out, metrics=list(PARTS.values()))
    report = [
        "# Reproduction of Mwitta & Rains (2024)",
        "",
        f"Lateral deviation [cm], mean ± std over {len(seeds)} trials (seeds {seeds[0]}..{seeds[-1]}):",
        "",
        markdown(lat, ".1f"),
        "",
        "Path segmentation (Table 1 of the paper):",
        "",
        markdown(seg, ".1f"),
        "",
        DIFFERENCES,
    ]
    if missing:
        report += ["Not run:", ""] + [f"- {SOLUTIONS[s][1]} (`{SOLUTIONS[s][0]}`): {why}" for s, why in missing.items()] + [""]
    (out / "report.md").write_text("\n".join(report))
    note = f"{len(seeds)} trial(s) per solution" + ("" if len(seeds) == TRIALS else f" (the paper ran {TRIALS}; `--seeds {TRIALS}` for as many)")
    if not args.skip_segmentation:
        note += f"; segmentation on {args.seg_images} images per data set"
    page = publish(
        "reproduce_paper", "Reproduction of Mwitta & Rains (2024)",
        [(f"Lateral deviation [cm], the paper's measure (`{PARTS['overall']}`, `{PARTS['rows']}`, `{PARTS['turns']}`), mean ± std over trials", lat),
         ("Path segmentation beside the paper's Table 1", seg if not args.skip_segmentation else "skipped (`--skip-segmentation`)"),
         ("What differs from the paper", DIFFERENCES.split("\n", 2)[2])],
        results_stamp(table, "studies/reproduce_paper.py", note, out), _results_dir(args),
    )
    if page is not None:
        print(f"results page: {page}")
    print("\n".join(report))
    print(f"{len(written) + 1} files in {out}")
    (out / "reproduce.json").write_text(json.dumps({"available": available, "missing": missing, "seeds": seeds}, indent=2))
    return 0 if not missing else 1


if __name__ == "__main__":
    sys.exit(main())
