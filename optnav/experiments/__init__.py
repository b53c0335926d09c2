"""The experiments ``optnav run`` runs, by ``scenario.experiment.kind`` (the table: :data:`optnav.scenario.EXPERIMENTS`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from optnav.scenario import EXPERIMENTS


def get_experiment(kind: str):
    from optnav.navigators import resolve

    return resolve(EXPERIMENTS, kind, "experiment")


def run_experiment(scenario, out_dir: Path, progress: bool = False) -> dict[str, Any]:
    """Run ``scenario.experiment.kind`` for ``scenario``, writing into ``out_dir``."""
    return get_experiment(scenario.experiment.kind)(scenario, Path(out_dir), progress)
