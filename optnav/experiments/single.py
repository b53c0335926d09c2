"""The "single" experiment: one episode with ``scenario.controller.kind``.

Writes into ``out_dir``:

- ``metrics.json``  the trajectory metrics (cm at the edge) and run facts; deterministic for
  the same scenario + seed except ``wall_time_s``;
- ``log.parquet``   one row per control tick (events and the scenario in its metadata);
- ``trajectory.png`` / ``trajectory.pdf``  field, desired route and driven path;
- ``waypoints.csv`` the GPS fixes the controller recorded (reference driver);
- ``scenario.json`` the fully resolved scenario, ``events.json`` the run's events.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from optnav.episode import run_episode
from optnav.episode_log import write_json, write_log_parquet
from optnav.plots import plot_run


def write_episode(result, out_dir: Path) -> dict[str, Any]:
    """Write an :class:`~optnav.episode.EpisodeResult`'s artefacts into ``out_dir``; returns metrics."""
    from optnav.reference_driver import write_waypoints_csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = result.scenario
    write_log_parquet(
        out_dir / "log.parquet",
        result.log,
        events=result.events,
        metadata={"scenario": scenario.model_dump(mode="json"), "seed": result.metrics.get("seed")},
    )
    write_json(out_dir / "events.json", {"events": [[t, e] for t, e in result.events]})
    write_json(out_dir / "scenario.json", scenario.model_dump(mode="json"))
    plot_run(result, out_dir / "trajectory.png")
    if result.waypoints:
        write_waypoints_csv(out_dir / "waypoints.csv", result.waypoints)
    write_json(out_dir / "metrics.json", result.metrics)  # last: its presence means the run finished
    return result.metrics


def run(scenario, out_dir: Path, progress: bool = False, waypoints=None) -> dict[str, Any]:
    """Run one episode of ``scenario`` and write its artefacts; returns the metrics dict."""
    result = run_episode(scenario, progress=progress, waypoints=waypoints)
    return write_episode(result, out_dir)
