"""The paper's GPS experiment (§3, Figure 11): record a route, then follow it autonomously N times.

The record-then-N-trials loop of :mod:`optnav.experiments.trials`: the reference driver
records the route once (seed ``scenario.seed``; RTK fixed throughout unless
``navigation.record_rtk_fixed = false``; ``waypoints=`` skips it), then ``experiment.trials``
autonomous runs (paper: 4) with ``scenario.controller.kind`` (default ``gps``: EKF + pure
pursuit + PID) follow the recording, with seeds seed+1 … seed+N.

Writes into ``out_dir``: ``metrics.json`` (the single-run keys holding the mean over trials,
``trials`` with each trial's metrics, ``recording`` with the reference run's, and
``paper_comparison`` against the paper's 8.3 cm), ``waypoints.csv``, ``recording/`` and
``trial_<i>/`` (each a single-run folder), and the figures ``gps_trajectories.{png,pdf}`` and
``gps_lateral_error.{png,pdf}`` (Figure 11 a/b).

Extra per-trial keys (:func:`optnav.experiments.trials.trial_extras`):
``paper_measure_*_cm`` — the paper's own measure, the logged GPS antenna track against the
*recorded* path (rows, turns, (rows + turns) / 2 and length-weighted); ``true_vs_recording_*_cm``
— the true track against the recorded path; ``lateral_error_*_cm`` (the runner's) — the true
track against the route, the real row centres; ``crop_contacts_rows`` / ``crop_contacts_turns`` —
plant contacts by where the robot was; ``est_err_*_m`` — the EKF's position error against
ground truth; the localizer's GPS counters.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from optnav.experiments.completion import completion_text
from optnav.experiments.trials import Arm, fmt_cm, record_then_trials
from optnav.files import write_json

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

log = logging.getLogger(__name__)

PAPER_LATERAL_CM = 8.3  # Mwitta & Rains (2024): GPS + pure pursuit, mean lateral deviation


BUILTIN_TITLES = {"gps": "GPS + pure pursuit", "pure_pursuit": "GPS + pure pursuit", "stanley": "GPS + Stanley", "nmpc": "GPS + NMPC", "ltv_mpc": "GPS + LTV-MPC"}


def controller_title(metrics: dict[str, Any]) -> str:
    """A figure's name for the trials' controller: a built-in's description, else the
    controller's own ``name`` (``metrics['controller']``; a plug-in's, not its file path)."""
    name = str(metrics.get("controller") or "")
    return BUILTIN_TITLES.get(name, name or "controller")


def paper_comparison(metrics: dict[str, Any]) -> dict[str, Any]:
    """The paper's 8.3 cm beside the paper's measure (``paper_measure_mean_cm``: the logged GPS
    antenna track against the recorded path, (rows + turns) / 2), with the truth-based ones."""
    ours = metrics.get("paper_measure_mean_cm")
    n = metrics.get("n_trials")
    if ours is None:
        return {"paper_cm": PAPER_LATERAL_CM, "ours_cm": None, "text": "no lateral error measured"}
    ratio = ours / PAPER_LATERAL_CM
    text = (
        f"the paper's measure (logged GPS track vs the recorded path, (rows + turns) / 2) {ours:.1f} cm over {n} "
        f"trial(s) (rows {fmt_cm(metrics.get('paper_measure_rows_mean_cm'))}, turns "
        f"{fmt_cm(metrics.get('paper_measure_turns_mean_cm'))}) vs the paper's {PAPER_LATERAL_CM} cm: {ratio:.2f}x; "
        f"true track vs the recording {fmt_cm(metrics.get('true_vs_recording_mean_cm'))} cm, vs the route "
        f"{fmt_cm(metrics.get('lateral_error_mean_cm'))} cm; " + completion_text(metrics)
    )
    rows, turns = metrics.get("paper_measure_rows_mean_cm"), metrics.get("paper_measure_turns_mean_cm")
    shape = turns / rows if rows and turns is not None else None
    text += (
        f"; length-weighted {fmt_cm(metrics.get('paper_measure_weighted_mean_cm'))} cm; turns / rows "
        f"{'n/a' if shape is None else f'{shape:.2f}'} (the paper's errors 'peak around turning locations', §3.1); "
        f"plants run over per trial {fmt_cm(metrics.get('plants_run_over'))}"
    )
    return {
        "paper_cm": PAPER_LATERAL_CM,
        "ours_cm": ours,
        "measure": "paper_measure_mean_cm",
        "true_vs_recording_cm": metrics.get("true_vs_recording_mean_cm"),
        "true_vs_route_cm": metrics.get("lateral_error_mean_cm"),
        "ratio": ratio,
        "turns_over_rows": shape,
        "text": text,
    }


def run(scenario: Scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    """Record (unless ``waypoints`` is given), run the trials, write metrics and figures."""
    from optnav.figures import trial_figures
    from optnav.figures.background import draw

    out_dir = Path(out_dir)
    kind = scenario.controller.kind if scenario.controller.kind != "reference" else "gps"
    done = record_then_trials(scenario, out_dir, {kind: Arm(kind)}, progress, waypoints)
    trials = done.arms[kind]

    metrics = trials.summary()
    metrics["experiment"] = "gps_trials"
    metrics["recording"] = done.recording
    metrics["paper_comparison"] = paper_comparison(metrics)
    if scenario.experiment.plots:  # sweeps skip the figures (logs are kept)
        draw(trial_figures, trials.results, done.path, out_dir / "gps", controller_title(metrics), f"{PAPER_LATERAL_CM} cm")
    write_json(out_dir / "metrics.json", metrics)
    log.info(f"paper comparison: {metrics['paper_comparison']['text']}")
    return metrics
