"""What ``optnav run`` does for a scenario, selected by ``scenario.experiment.kind``.

``EXPERIMENTS[kind]`` is a ``"module:attr"`` string naming
``run(scenario, out_dir: Path, progress: bool) -> dict`` (the metrics dict it wrote to
``out_dir/metrics.json``). Imported lazily, so the table stays cheap to validate against.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

EXPERIMENTS: dict[str, str] = {
    "single": "optnav.experiments.single:run",
    "gps_trials": "optnav.experiments.gps_trials:run",
    "tracker_comparison": "optnav.experiments.tracker_comparison:run",
    "vision_runs": "optnav.experiments.vision_runs:run",
    "hybrid_trials": "optnav.experiments.hybrid_trials:run",
}


def get_experiment(kind: str):
    from optnav.navigators import resolve

    return resolve(EXPERIMENTS, kind, "experiment")


def run_experiment(scenario, out_dir: Path, progress: bool = False) -> dict[str, Any]:
    """Run ``scenario.experiment.kind`` for ``scenario``, writing into ``out_dir``."""
    return get_experiment(scenario.experiment.kind)(scenario, Path(out_dir), progress)
