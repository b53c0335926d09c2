"""The ``hybrid_trials`` experiment: the paper's Figure 13 — GPS + U-Net + DWA over the full route.

As ``gps_trials``: the reference driver records the route's GPS fixes once (seed
``scenario.seed``; with RTK fixed throughout unless ``hybrid.record_rtk_fixed`` is off), then ``experiment.trials`` runs of the hybrid navigator follow the
recording (seeds seed+1 … seed+N). Metrics overall / rows / turns against the route and
crop contacts come from the runner; added per trial: the time share of each navigator mode
and the number of mode switches (every switch is in ``events.json`` with its reason).

Writes ``metrics.json`` (means over trials + ``trials`` + ``paper_comparison`` beside the
paper's 12.1 / 9.5 / 14.6 cm), ``waypoints.csv``, ``recording/``, ``trial_<i>/`` and
``figure13_trajectories.{png,pdf}`` / ``figure13_lateral_error.{png,pdf}``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

PAPER_CM = {"overall": 12.1, "rows": 9.5, "turns": 14.6}


def mode_shares(result) -> dict[str, Any]:
    """Fraction of control ticks in each navigator mode and the count of mode switches."""
    from optnav.navigators.hybrid import MODES

    out: dict[str, Any] = {}
    if "mode" in result.log.columns:
        m = result.log["mode"].to_numpy()
        for name, code in MODES.items():
            out[f"mode_share_{name}"] = float(np.mean(m == code))
    out["mode_switches"] = int(sum(1 for _, e in result.events if e.startswith("mode ")))
    return out


def recording_scenario(scenario):
    """The scenario the reference driver records the global path in (RTK fixed throughout if ``hybrid.record_rtk_fixed``)."""
    if not scenario.hybrid.record_rtk_fixed:
        return scenario
    gps = scenario.sensors.gps.model_copy(update={"float_probability": 0.0})
    return scenario.model_copy(update={"sensors": scenario.sensors.model_copy(update={"gps": gps})})


def paper_comparison(metrics: dict[str, Any]) -> dict[str, Any]:
    ours = {
        "overall": metrics.get("lateral_error_mean_cm"),
        "rows": metrics.get("lateral_error_rows_mean_cm"),
        "turns": metrics.get("lateral_error_turns_mean_cm"),
    }
    fmt = lambda v: "n/a" if v is None else f"{v:.1f}"  # noqa: E731
    text = (
        f"mean lateral deviation overall / rows / turns {fmt(ours['overall'])} / {fmt(ours['rows'])} / "
        f"{fmt(ours['turns'])} cm vs the paper's {PAPER_CM['overall']} / {PAPER_CM['rows']} / {PAPER_CM['turns']} cm; "
        f"crop contacts per trial {metrics.get('crop_contacts')} (all trials: rows {metrics.get('crop_contacts_rows_total')}, "
        f"turns {metrics.get('crop_contacts_turns_total')}); {metrics.get('trials_completed')} of {metrics.get('n_trials')} trials completed"
    )
    return {"paper_cm": PAPER_CM, "ours_cm": ours, "text": text}


def run(scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    from optnav.experiments.episode import run_episode
    from optnav.files import write_json
    from optnav.experiments.gps_trials import mean_metrics, trial_extras
    from optnav.experiments.single import write_episode
    from optnav.planners.global_path import GlobalPath
    from optnav.files import write_waypoints_csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recording_metrics = None
    if waypoints is None:
        rec = run_episode(recording_scenario(scenario), controller="reference", seed=scenario.seed, progress=progress)
        recording_metrics = write_episode(rec, out_dir / "recording")
        waypoints = rec.waypoints
    write_waypoints_csv(out_dir / "waypoints.csv", waypoints)

    results, trials, path = [], [], None
    for i in range(1, scenario.experiment.trials + 1):
        res = run_episode(scenario, seed=scenario.seed + i, progress=progress, waypoints=waypoints)
        if path is None:
            path = GlobalPath.from_waypoints(waypoints, res.field.geo, scenario.navigation.path)
        res.metrics.update(trial_extras(res, path))
        res.metrics.update(mode_shares(res))
        write_episode(res, out_dir / f"trial_{i}")
        results.append(res)
        trials.append(dict(res.metrics))

    metrics = mean_metrics(trials)
    metrics["experiment"] = "hybrid_trials"
    metrics["perception"] = scenario.perception.mode
    metrics["n_trials"] = len(trials)
    metrics["crop_contacts_total"] = int(sum(t.get("crop_contacts", 0) for t in trials))
    for part in ("rows", "turns"):  # a plant touched in a row is a failure; at a turn's edge a blemish
        metrics[f"crop_contacts_{part}_total"] = int(sum(t.get(f"crop_contacts_{part}", 0) for t in trials))
    metrics["trials_completed"] = int(sum(bool(t.get("route_completed")) for t in trials))
    metrics["trials"] = trials
    metrics["recording"] = recording_metrics
    metrics["paper_comparison"] = paper_comparison(metrics)
    if getattr(scenario.experiment, "plots", True):  # sweeps skip the figures (logs are kept)
        from optnav.figures import trial_figures

        who = "GPS + U-Net + DWA" if scenario.perception.mode == "unet" else "GPS + oracle perception + DWA"
        trial_figures(results, path, out_dir / "figure13", (
            f"(A) {who}: trajectories",
            f"(B) {who}: lateral error (paper: {PAPER_CM['rows']} cm rows, {PAPER_CM['turns']} cm turns)",
        ))
    write_json(out_dir / "metrics.json", metrics)
    print(f"paper comparison: {metrics['paper_comparison']['text']}", file=sys.stdout)
    return metrics
