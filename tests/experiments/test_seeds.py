"""Every shipped scenario completes on 20 further seeds (issue 15). Slow: ``pytest -m slow tests/experiments/test_seeds.py``.

Each (scenario, seed) is one ``optnav run`` of ``optnav/scenarios/<name>.toml`` with
``seed = 101 … 120`` and one trial (``experiment.trials = 1``: the recording plus one trial
for the record-then-trials experiments, one run for the others), in-process. Every episode it
drives — the recording, each trial of each arm — must complete its route
(``route_completed``: driven to its end, however accurately); a visual-navigation run, which has no turn and stops where the camera
loses the path at the row's end, completes when it stopped for that reason with less than
:data:`VISION_END` of the row left (the camera's goal is 2 m ahead). The vision scenarios run with the
oracle perception (``perception.mode = "oracle"``): the U-Net makes 120 runs take hours on
two CPU cores; ``OPTNAV_SEEDS_PERCEPTION=unet`` runs them with the network.

``OPTNAV_SEEDS_REPORT=FILE`` appends one JSON line per (scenario, seed) with each episode's
outcome, for the README's table.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from optnav.experiments import run_experiment
from optnav.scenario import builtin_names, load_scenario

SEEDS = range(101, 121)
VISION = {"paper-vision", "paper-hybrid"}
VISION_END = 2.0  # [m] of row left when a visual-navigation run stops at the row's end


def episodes(out: Path) -> dict[str, dict]:
    """Every episode's metrics under ``out``: the recording, each trial (of each arm), or the single run."""
    found = {str(p.parent.relative_to(out)): json.loads(p.read_text()) for p in sorted(out.rglob("metrics.json"))}
    runs = {k: m for k, m in found.items() if k != "."}
    if not runs and "." in found:  # a single run writes its episode straight into out
        runs = {".": found["."]}
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", builtin_names())
def test_every_shipped_scenario_completes_on_a_further_seed(name, seed, tmp_path):
    sets = [f"seed={seed}", "experiment.trials=1", "experiment.plots=false", "sim.progress=false"]
    if name in VISION:
        sets.append(f"perception.mode={os.environ.get('OPTNAV_SEEDS_PERCEPTION', 'oracle')}")
    sc = load_scenario(name, sets)
    summary = run_experiment(sc, tmp_path)
    runs = episodes(tmp_path)
    outcome = {
        k: {"completed": m.get("route_completed"), "stop_reason": m.get("stop_reason"), "crop_contacts": m.get("crop_contacts"),
            "sim_time_s": m.get("sim_time_s")}
        for k, m in runs.items()
    }
    if sc.experiment.kind == "vision_runs":  # along one row: done where the path the camera sees ends
        for run in summary["runs"]:
            o = outcome[f"trial_{run['seed'] - sc.seed}"]
            left = (1.0 - run["row_fraction_driven"]) * sc.field.row_length
            o.update(row_left_m=left, completed=left <= VISION_END and o["stop_reason"].startswith("stopped: no path"))
    report = os.environ.get("OPTNAV_SEEDS_REPORT")
    if report:
        with open(report, "a") as fh:
            fh.write(json.dumps({"scenario": name, "seed": seed, "runs": outcome}) + "\n")
    assert runs, f"{name} seed {seed}: no episode metrics written"
    failed = {k: o for k, o in outcome.items() if not o["completed"]}
    assert not failed, f"{name} seed {seed}: not completed: {failed}"
