"""The ``vision_runs`` experiment: the paper's Figure 12 — visual navigation (U-Net + DWA) along rows.

``experiment.trials`` runs (seeds seed, seed+1, …; the paper: 4), each along one row path.
The desired path is the row's centreline (the route's row samples, turns excluded), cut
where the robot stopped (visual navigation has no turning manoeuvre: it stops when the row
ends). Written into ``out_dir``:

- ``trial_i/``: each run's log, events, trajectory plot and metrics (as the ``single`` experiment);
- ``figure12.png|pdf``: (A) signed offset from the centreline along the row for every run,
  with the row lines; (B) lateral error along the row for every run;
- ``metrics.json``: per-run and mean row lateral error [cm], crop contacts, stop reasons,
  and the paper's 4.8 cm beside them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from optnav.geometry import Polyline

PAPER_ROWS_CM = 4.8


def row_reference(route) -> np.ndarray:
    """(K, 2) row samples of the route (its centrelines, turns and headland runs excluded)."""
    keep = ~np.asarray(route.is_turn, bool) & (np.asarray(route.path_index) >= 0)
    return np.asarray(route.xy, dtype=float)[keep]


def signed_offsets(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s along ``reference`` [m], signed lateral offset [m], + = left) of each point."""
    pr = Polyline(reference).project(np.asarray(points, dtype=float).reshape(-1, 2))
    return pr.s, pr.lateral


def row_lateral_errors(result, reference: np.ndarray | None = None):
    """:class:`optnav.metrics.LateralErrors` of the driven path against the row centreline,
    over the part of the row the robot reached (every 0.05 m)."""
    from optnav.metrics import lateral_errors, resample_path

    ref = row_reference(result.route) if reference is None else reference
    driven = result.driven_xy
    s_end, _ = signed_offsets(ref, driven[-1:])
    samples, s, _ = resample_path(ref)
    cut = samples[s <= max(float(s_end[0]), 0.05)]
    if len(cut) < 2:
        cut = samples[:2]
    return lateral_errors(cut, driven)


def run_summary(result, reference: np.ndarray | None = None) -> dict[str, Any]:
    ref = row_reference(result.route) if reference is None else reference
    le = row_lateral_errors(result, ref)
    s_end, _ = signed_offsets(ref, result.driven_xy[-1:])
    row_len = float(np.sum(np.hypot(*np.diff(ref, axis=0).T)))
    e = le.error
    return {
        "row_lateral_error_mean_cm": float(np.mean(e) * 100),
        "row_lateral_error_max_cm": float(np.max(e) * 100),
        "row_lateral_error_p95_cm": float(np.percentile(e, 95) * 100),
        "row_fraction_driven": float(np.clip(s_end[0] / max(row_len, 1e-9), 0.0, 1.0)),
        "crop_contacts": int(result.metrics.get("crop_contacts", 0)),
        "stop_reason": result.stop_reason,
        "seed": int(result.metrics.get("seed", 0)),
    }


def figure12(results: list, out_stem: Path) -> list[Path]:
    """Figure 12: (A) offsets from the centreline, (B) lateral errors, one line per run."""
    from optnav.figures import PALETTE, new_figure, paper_style, save

    fig, (ax_a, ax_b) = new_figure(width="page", aspect=0.55, nrows=2, ncols=1)
    with paper_style():
        half = None
        for i, res in enumerate(results):
            ref = row_reference(res.route)
            s, off = signed_offsets(ref, res.driven_xy)
            ax_a.plot(s, 100 * off, color=PALETTE[i % len(PALETTE)], lw=0.8, label=f"run {i + 1}")
            le = row_lateral_errors(res, ref)
            ax_b.plot(le.s, 100 * le.error, color=PALETTE[i % len(PALETTE)], lw=0.7,
                      label=f"run {i + 1} (mean {100 * np.mean(le.error):.1f} cm)")
            half = 50.0 * float(res.scenario.field.row_spacing)
        if half is not None:
            for sign in (1, -1):
                ax_a.axhline(sign * half, color="#6b8e23", lw=1.0, label="crop rows" if sign > 0 else None)
        ax_a.axhline(0.0, color="0.45", lw=0.6, ls="--", label="centre line")
        ax_a.set_ylabel("offset from centre line [cm]")
        mode = results[0].scenario.perception.mode if results else "unet"
        ax_a.set_title(f"(A) trajectories, {'U-Net' if mode == 'unet' else 'oracle perception'} + DWA", loc="left")
        ax_a.legend(loc="upper right", ncols=3)
        ax_b.set_xlabel("distance along the row [m]")
        ax_b.set_ylabel("lateral error [cm]")
        ax_b.set_ylim(bottom=0)
        ax_b.set_title(f"(B) lateral error (paper: mean {PAPER_ROWS_CM} cm)", loc="left")
        ax_b.legend(loc="upper right", ncols=2)
    return save(fig, out_stem)


def run(scenario, out_dir: Path, progress: bool = False) -> dict[str, Any]:
    from optnav.experiments.episode import run_episode
    from optnav.files import write_json
    from optnav.experiments.single import write_episode

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results, runs = [], []
    for i in range(scenario.experiment.trials):
        res = run_episode(scenario, seed=scenario.seed + i, progress=progress)
        write_episode(res, out_dir / f"trial_{i}")
        results.append(res)
        runs.append(run_summary(res))
    figs = figure12(results, out_dir / "figure12") if getattr(scenario.experiment, "plots", True) else []
    errs = [r["row_lateral_error_mean_cm"] for r in runs]
    metrics = {
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "perception": scenario.perception.mode,
        "n_runs": len(runs),
        "lateral_error_rows_mean_cm": float(np.mean(errs)),
        "lateral_error_rows_max_cm": float(max(r["row_lateral_error_max_cm"] for r in runs)),
        "paper_lateral_error_rows_cm": PAPER_ROWS_CM,
        "crop_contacts": int(sum(r["crop_contacts"] for r in runs)),
        "row_fraction_driven_min": float(min(r["row_fraction_driven"] for r in runs)),
        "stop_reasons": [r["stop_reason"] for r in runs],
        "runs": runs,
        "figures": [str(p) for p in figs],
        "seed": scenario.seed,
    }
    write_json(out_dir / "metrics.json", metrics)
    return metrics
