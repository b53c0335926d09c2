"""optnav: navigation of Ackermann-steered robots between crop rows.

Reproduces and extends Mwitta & Rains (2024): GPS + pure pursuit, U-Net + DWA, and their
hybrid, with NMPC / LTV-MPC trackers and a pymunk field simulator.

The public API, for a study script (each name loads its module on first use, so that
``import optnav`` stays light)::

    import optnav

    sc = optnav.load_scenario("paper-gps", ["field.row_length=30"])
    res = optnav.run_episode(sc)          # one episode in memory: log, events, metrics
    metrics = optnav.run(sc, "runs/gps")  # the experiment `optnav run` runs, written to a folder

- :func:`load_scenario` and :class:`Scenario`: a scenario by name, file or ``--set`` overrides;
- :func:`run` (the experiment of ``optnav run``) and :func:`run_episode` (one episode);
- :class:`Controller`, :class:`Action` and :class:`Observation`: the plug-in interface
  (``controller.kind = "file.py:Class"``);
- :func:`trajectory_metrics`: the lateral-deviation measures of arrays.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# name -> (module, attribute): imported at first use (PEP 562), not by `import optnav`. Strings,
# not import statements: the root package is imported by the vocabulary layer (provenance), and
# the layer contract must not see it reach up to the experiments.
_LAZY = {
    "load_scenario": ("optnav.scenario", "load_scenario"),
    "Scenario": ("optnav.scenario", "Scenario"),
    "run": ("optnav.experiments", "run_experiment"),
    "run_episode": ("optnav.experiments.episode", "run_episode"),
    "Controller": ("optnav.messages", "Controller"),
    "Action": ("optnav.messages", "Action"),
    "Observation": ("optnav.messages", "Observation"),
    "trajectory_metrics": ("optnav.metrics", "trajectory_metrics"),
}
__all__ = ["Action", "Controller", "Observation", "Scenario", "__version__", "load_scenario", "run", "run_episode",
           "trajectory_metrics"]  # the names of _LAZY (a test keeps the two the same)

if TYPE_CHECKING:  # for type checkers and the API reference; the layer contract ignores these
    from optnav.experiments import run_experiment as run
    from optnav.experiments.episode import run_episode
    from optnav.messages import Action, Controller, Observation
    from optnav.metrics import trajectory_metrics
    from optnav.scenario import Scenario, load_scenario


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'optnav' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
