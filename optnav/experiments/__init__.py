"""The experiments ``optnav run`` runs, by ``scenario.experiment.kind`` (the table: :data:`optnav.scenario.EXPERIMENTS`)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np

from optnav.config import ConfigError
from optnav.scenario import EXPERIMENTS

MAX_RECORDING_OFFSET = 100.0
"""How far [m] beyond the field's headlands a given recording may reach (multipath jumps are metres)."""


def get_experiment(kind: str):
    from optnav.navigators import resolve

    return resolve(EXPERIMENTS, kind, "experiment")


def run_experiment(scenario, out_dir: Path, progress: bool = False) -> dict[str, Any]:
    """Run ``scenario.experiment.kind`` for ``scenario``, writing into ``out_dir``."""
    return get_experiment(scenario.experiment.kind)(scenario, Path(out_dir), progress)


def check_waypoints(scenario, waypoints, source: str = "--waypoints") -> None:
    """Refuse (ConfigError naming ``source``) a recording that ``scenario`` would not follow — its
    experiment takes none, or (``single``) its controller follows none — or one that lies more
    than :data:`MAX_RECORDING_OFFSET` from its field (after the path builder's own checks).
    ``waypoints``: a table with lat, lon [deg]."""
    from optnav.navigators import CONTROLLERS, resolve
    from optnav.sim2d.field import field_geometry

    kind = scenario.experiment.kind
    if "waypoints" not in inspect.signature(get_experiment(kind)).parameters:
        raise ConfigError(f"{source}: scenario '{scenario.name}' runs experiment '{kind}', which follows no recorded path")
    if kind == "single":  # the experiment that hands the recording to scenario.controller
        ctrl = scenario.controller.kind
        if not getattr(resolve(CONTROLLERS, ctrl, "controller"), "follows_waypoints", False):
            raise ConfigError(
                f"{source}: controller '{ctrl}' of scenario '{scenario.name}' follows no recorded path "
                "(the GPS ones do: gps, hybrid, nmpc, ltv_mpc)"
            )
    from optnav.planners.global_path import GlobalPath

    field = field_geometry(scenario.field)
    GlobalPath.from_waypoints(waypoints, field.geo, scenario.navigation.path)  # the recording's own faults first
    latlon = np.column_stack([np.asarray(waypoints["lat"], float), np.asarray(waypoints["lon"], float)])
    off = field.distance_from(latlon)
    i = int(np.argmax(off))
    if off[i] > MAX_RECORDING_OFFSET:
        far = f"{off[i] / 1000:,.1f} km" if off[i] >= 1000 else f"{off[i]:.0f} m"
        raise ConfigError(
            f"{source}: fix {i + 1} ({latlon[i, 0]:.6f}, {latlon[i, 1]:.6f}) lies {far} outside the field at "
            f"({scenario.field.origin_lat:.6f}, {scenario.field.origin_lon:.6f}); a recording must stay within "
            f"{MAX_RECORDING_OFFSET:.0f} m of it (wrong file, or wrong field.origin_lat/lon?)"
        )
