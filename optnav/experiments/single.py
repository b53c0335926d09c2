"""The "single" experiment: one episode with ``scenario.controller.kind``.

Writes into ``out_dir``:

- ``metrics.json``  the trajectory metrics (cm at the edge) and run facts; deterministic for
  the same scenario + seed except ``wall_time_s``;
- ``log.parquet``   one row per control tick (events and the scenario in its metadata);
- ``trajectory.png`` / ``trajectory.pdf``  field, desired route and driven path;
- ``waypoints.csv`` the GPS fixes the controller recorded (reference driver);
- ``scenario.json`` the fully resolved scenario, ``events.json`` the run's events.

With ``experiment.trials`` = n > 1, trial i runs with seed ``seed + i`` into ``trial_i/``
(the files above each); the top-level ``metrics.json`` holds the mean of every numeric
metric over the trials (booleans: true only if true in all), with ``trials`` listing each
trial's metrics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from optnav.experiments.episode import run_episode
from optnav.files import write_json, write_log_parquet
from optnav.figures.runs import plot_run


def write_episode(result, out_dir: Path) -> dict[str, Any]:
    """Write an :class:`~optnav.experiments.episode.EpisodeResult`'s artefacts into ``out_dir``; returns metrics."""
    from optnav.files import write_waypoints_csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = result.scenario
    write_log_parquet(
        out_dir / "log.parquet",
        result.log,
        events=result.events,
        metadata={"scenario": scenario.to_json_dict(), "seed": result.metrics.get("seed")},
    )
    write_json(out_dir / "events.json", {"events": [[t, e] for t, e in result.events]})
    write_json(out_dir / "scenario.json", scenario.to_json_dict())
    if getattr(scenario.experiment, "plots", True):
        plot_run(result, out_dir / "trajectory.png")
    if result.waypoints:
        write_waypoints_csv(out_dir / "waypoints.csv", result.waypoints)
    write_json(out_dir / "metrics.json", result.metrics)  # last: its presence means the run finished
    return result.metrics


def aggregate_trials(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """The trials' mean metrics (:func:`optnav.metrics.mean_over_trials`) with ``trials`` appended."""
    from optnav.metrics import mean_over_trials

    out = mean_over_trials(trials)
    out["seed"] = trials[0].get("seed")
    out["n_trials"] = len(trials)
    out["trials"] = trials
    return out


def run(scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    """Run ``scenario`` (``experiment.trials`` episodes) and write its artefacts; returns the metrics."""
    out_dir = Path(out_dir)
    n = scenario.experiment.trials
    if n == 1:
        return write_episode(run_episode(scenario, progress=progress, waypoints=waypoints), out_dir)
    from optnav.files import write_json

    trials = []
    for i in range(n):
        res = run_episode(scenario, seed=scenario.seed + i, progress=progress, waypoints=waypoints)
        trials.append(write_episode(res, out_dir / f"trial_{i}"))
    metrics = aggregate_trials(trials)
    write_json(out_dir / "metrics.json", metrics)
    return metrics
