"""The ``hybrid_trials`` experiment: the paper's Figure 13 — GPS + U-Net + DWA over the full route.

The record-then-N-trials loop of :mod:`optnav.experiments.trials`, as ``gps_trials``: the
reference driver records the route's GPS fixes once (seed ``scenario.seed``; RTK fixed
throughout unless ``navigation.record_rtk_fixed`` is off), then ``experiment.trials`` runs of
the hybrid navigator follow the recording (seeds seed+1 … seed+N). The paper's measure
(``paper_measure_*``: logged GPS track vs the recorded path) comes from ``trial_extras``;
metrics overall / rows / turns of the true track against the route, crop contacts and plants
touched come from the runner; added per trial: the time
share of each navigator mode and the number of mode switches (every switch is in
``events.json`` with its reason).

Writes ``metrics.json`` (means over trials + ``trials`` + ``paper_comparison`` beside the
paper's 12.1 / 9.5 / 14.6 cm), ``waypoints.csv``, ``recording/``, ``trial_<i>/`` and
``figure13_trajectories.{png,pdf}`` / ``figure13_lateral_error.{png,pdf}``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.experiments.completion import completion_text
from optnav.experiments.trials import Arm, fmt_cm, record_then_trials
from optnav.field_set import hybrid_interval
from optnav.files import write_json

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

log = logging.getLogger(__name__)

PAPER_CM = {"overall": 12.1, "rows": 9.5, "turns": 14.6}


def mode_shares(result) -> dict[str, Any]:
    """Fraction of control ticks in each navigator mode and the count of mode switches."""
    from optnav.navigators.hybrid import MODES

    out: dict[str, Any] = {}
    if "mode" in result.log.columns:
        m = result.log["mode"].to_numpy()
        for name in MODES:
            out[f"mode_share_{name}"] = float(np.mean(m == name))
    out["mode_switches"] = int(sum(1 for _, e in result.events if e.startswith("mode ")))
    return out


def paper_comparison(metrics: dict[str, Any]) -> dict[str, Any]:
    """The paper's 12.1 / 9.5 / 14.6 cm beside the paper's measure (the logged GPS antenna track
    against the recorded path; overall = (rows + turns) / 2 as the paper computes it)."""
    ours = {
        "overall": metrics.get("paper_measure_mean_cm"),
        "rows": metrics.get("paper_measure_rows_mean_cm"),
        "turns": metrics.get("paper_measure_turns_mean_cm"),
    }
    text = (
        f"the paper's measure (logged GPS track vs the recorded path) overall / rows / turns {fmt_cm(ours['overall'])} / "
        f"{fmt_cm(ours['rows'])} / {fmt_cm(ours['turns'])} cm vs the paper's {PAPER_CM['overall']} / {PAPER_CM['rows']} / "
        f"{PAPER_CM['turns']} cm (length-weighted {fmt_cm(metrics.get('paper_measure_weighted_mean_cm'))} cm; true track vs "
        f"the route {fmt_cm(metrics.get('lateral_error_rows_mean_cm'))} / {fmt_cm(metrics.get('lateral_error_turns_mean_cm'))} cm); "
        f"plants touched per trial {fmt_cm(metrics.get('plants_touched'))} (run over {fmt_cm(metrics.get('plants_run_over'))}); "
        f"crop contacts per trial {metrics.get('crop_contacts')} (all trials: rows {metrics.get('crop_contacts_rows_total')}, "
        f"turns {metrics.get('crop_contacts_turns_total')}); " + completion_text(metrics)
    )
    band = hybrid_interval()
    if band:
        (r0, r1), (t0, t1) = band["rows_cm"], band["turns_cm"]
        text += (
            f"; the calibrated field set predicts rows {r0:.1f}-{r1:.1f} cm, turns {t0:.1f}-{t1:.1f} cm "
            f"(5-95 % over {band['n']} candidate trials, untuned; optnav/scenarios/field_set.json)"
        )
    return {"paper_cm": PAPER_CM, "ours_cm": ours, "measure": "paper_measure_*_cm", "field_set_interval": band, "text": text}


def run(scenario: Scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    """Record (unless ``waypoints`` is given), run the hybrid's trials, write metrics and Figure 13."""

    out_dir = Path(out_dir)
    kind = scenario.controller.kind
    done = record_then_trials(scenario, out_dir, {kind: Arm(kind, extras=mode_shares)}, progress, waypoints)
    results, trials = done.arms[kind].results, done.arms[kind].metrics  # episodes, their metrics

    metrics = done.arms[kind].summary()
    metrics["experiment"] = "hybrid_trials"
    metrics["perception"] = scenario.perception.mode
    metrics["crop_contacts_total"] = int(sum(t.get("crop_contacts", 0) for t in trials))
    for k in ("plants_touched", "plants_run_over", "plants_brushed"):
        metrics[f"{k}_total"] = int(sum(t.get(k, 0) for t in trials))
    for part in ("rows", "turns"):  # a plant touched in a row is a failure; at a turn's edge a blemish
        metrics[f"crop_contacts_{part}_total"] = int(sum(t.get(f"crop_contacts_{part}", 0) for t in trials))
    metrics["recording"] = done.recording
    metrics["paper_comparison"] = paper_comparison(metrics)
    if scenario.experiment.plots:  # sweeps skip the figures (logs are kept)
        from optnav.figures import trial_figures
        from optnav.figures.background import draw

        from optnav.perception.config import PERCEPTION_MODES

        name = str(metrics.get("controller") or kind)
        who = f"GPS + {PERCEPTION_MODES[scenario.perception.mode].title} + DWA" if name == "hybrid" else name
        draw(trial_figures, results, done.path, out_dir / "figure13", who,
                      f"{PAPER_CM['overall']} cm; rows {PAPER_CM['rows']}, turns {PAPER_CM['turns']}")
    write_json(out_dir / "metrics.json", metrics)
    log.info(f"paper comparison: {metrics['paper_comparison']['text']}")
    return metrics
