"""The paper's GPS experiment (§3, Figure 11): record a route, then follow it autonomously N times.

1. The reference driver covers the route once (seed ``scenario.seed``) and records every GPS
   fix as a waypoint — the paper's manually driven recording run, with RTK fix throughout
   unless ``navigation.record_rtk_only = false`` (see :func:`record`). ``waypoints=`` skips it.
2. ``experiment.trials`` autonomous runs (paper: 4) with ``scenario.controller.kind``
   (default ``gps``: EKF + pure pursuit + PID) follow the recording, with seeds seed+1 … seed+N:
   new rough-ground, sensor-noise and plant-scatter draws on the same field layout.

Writes into ``out_dir``: ``metrics.json`` (the single-run keys holding the mean over trials,
``trials`` with each trial's metrics, ``recording`` with the reference run's, and
``paper_comparison`` against the paper's 8.3 cm), ``waypoints.csv``, ``recording/`` and
``trial_<i>/`` (each a single-run folder), and the figures ``gps_trajectories.{png,pdf}`` and
``gps_lateral_error.{png,pdf}`` (Figure 11 a/b).

Extra per-trial keys: ``lateral_error_recorded_*_cm`` — the paper's own measure, lateral
distance from the *recorded* path (not the row centreline); ``crop_contacts_rows`` /
``crop_contacts_turns`` — plant contacts by where the robot was; ``est_err_*_m`` — the EKF's
position error against ground truth; the localizer's GPS counters.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from optnav.experiments.episode import run_episode
from optnav.files import write_json
from optnav.experiments.single import write_episode
from optnav.metrics import lateral_errors
from optnav.metrics import mean_over_trials as mean_metrics  # noqa: F401  (used by the other trial experiments)
from optnav.planners.global_path import GlobalPath

PAPER_LATERAL_CM = 8.3  # Mwitta & Rains (2024): GPS + pure pursuit, mean lateral deviation


def _route_labels(route, xy: np.ndarray) -> np.ndarray:
    """is_turn of the route point nearest each of (K, 2) points."""
    return np.asarray(route.is_turn, bool)[route.project(xy).index]


def trial_extras(result, path: GlobalPath) -> dict[str, Any]:
    """Metrics a GPS trial adds to the runner's: vs the recorded path, contacts by place, EKF error."""
    out: dict[str, Any] = {}
    driven = result.driven_xy
    driven = driven[np.isfinite(driven).all(axis=1)]
    le = lateral_errors(path.xy, driven)
    turn = _route_labels(result.route, le.xy)
    e = le.error * 100.0
    out["lateral_error_recorded_mean_cm"] = float(e.mean())
    out["lateral_error_recorded_rows_mean_cm"] = float(e[~turn].mean()) if (~turn).any() else None
    out["lateral_error_recorded_turns_mean_cm"] = float(e[turn].mean()) if turn.any() else None
    log = result.log
    cc = log["crop_contacts"].to_numpy()
    inc = np.diff(np.concatenate([[0.0], cc]))
    k = np.flatnonzero(inc > 0)
    if len(k):
        where = _route_labels(result.route, log[["x", "y"]].to_numpy()[k])
        out["crop_contacts_rows"] = int(inc[k][~where].sum())
        out["crop_contacts_turns"] = int(inc[k][where].sum())
    else:
        out["crop_contacts_rows"] = out["crop_contacts_turns"] = 0
    if "est_err_m" in log.columns and np.isfinite(log["est_err_m"]).any():
        out["est_err_mean_m"] = float(np.nanmean(log["est_err_m"]))
        out["est_err_max_m"] = float(np.nanmax(log["est_err_m"]))
        out["est_yaw_err_mean_deg"] = float(np.degrees(np.nanmean(log["est_yaw_err"])))
        for c in ("gps_fused", "gps_rejected", "gps_dropped"):
            out[f"ekf_{c}"] = int(log[c].iloc[-1])
    return out


def paper_comparison(mean_cm: float | None, recorded_cm: float | None, n: int) -> dict[str, Any]:
    if mean_cm is None:
        return {"paper_cm": PAPER_LATERAL_CM, "ours_cm": None, "text": "no lateral error measured"}
    ratio = mean_cm / PAPER_LATERAL_CM
    text = (
        f"mean lateral deviation {mean_cm:.1f} cm from the route over {n} trial(s) "
        f"({recorded_cm:.1f} cm from the recorded path, the paper's measure) vs the paper's "
        f"{PAPER_LATERAL_CM} cm: {ratio:.2f}x"
    )
    return {
        "paper_cm": PAPER_LATERAL_CM,
        "ours_cm": mean_cm,
        "ours_vs_recorded_cm": recorded_cm,
        "ratio": ratio,
        "text": text,
    }


def record(scenario, progress: bool = False):
    """The recording run: the reference driver over the route with seed ``scenario.seed``.

    With ``navigation.record_rtk_only`` the receiver keeps RTK fix for this run (no float
    episodes): a float stretch in a recording is a path offset of tens of centimetres that
    every trial would then faithfully follow into the crop.
    """
    rec_sc = scenario
    if scenario.navigation.record_rtk_only:
        gps = scenario.sensors.gps.model_copy(update={"float_probability": 0.0})
        rec_sc = scenario.model_copy(update={"sensors": scenario.sensors.model_copy(update={"gps": gps})})
    return run_episode(rec_sc, controller="reference", seed=scenario.seed, progress=progress)


def run(scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    """Record (unless ``waypoints`` is given), run the trials, write metrics and figures."""
    from optnav.figures.paper import plot_lateral_error, plot_trajectories
    from optnav.navigators.reference import write_waypoints_csv

    out_dir = Path(out_dir)
    kind = scenario.controller.kind if scenario.controller.kind != "reference" else "gps"
    recording_metrics = None
    if waypoints is not None:  # refuse a bad recording before anything is written
        GlobalPath.from_waypoints(waypoints, None, scenario.navigation.path)
    out_dir.mkdir(parents=True, exist_ok=True)
    if waypoints is None:
        rec = record(scenario, progress)
        recording_metrics = write_episode(rec, out_dir / "recording")
        waypoints = rec.waypoints
    write_waypoints_csv(out_dir / "waypoints.csv", waypoints)

    results, trials = [], []
    path = None
    for i in range(1, scenario.experiment.trials + 1):
        seed = scenario.seed + i
        res = run_episode(scenario, controller=kind, seed=seed, progress=progress, waypoints=waypoints)
        if path is None:  # the recording in the field frame, for the paper's measure and the plots
            path = GlobalPath.from_waypoints(waypoints, res.field.geo, scenario.navigation.path)
        res.metrics.update(trial_extras(res, path))
        write_episode(res, out_dir / f"trial_{i}")
        results.append(res)
        trials.append(dict(res.metrics))

    metrics = mean_metrics(trials)
    metrics["experiment"] = "gps_trials"
    metrics["n_trials"] = len(trials)
    metrics["trials"] = trials
    metrics["recording"] = recording_metrics
    metrics["paper_comparison"] = paper_comparison(
        metrics.get("lateral_error_mean_cm"), metrics.get("lateral_error_recorded_mean_cm"), len(trials)
    )
    if getattr(scenario.experiment, "plots", True):  # sweeps skip the figures (logs are kept)
        plot_trajectories(results, path, out_dir / "gps_trajectories")
        plot_lateral_error(results, out_dir / "gps_lateral_error")
    write_json(out_dir / "metrics.json", metrics)
    print(f"paper comparison: {metrics['paper_comparison']['text']}", file=sys.stdout)
    return metrics
