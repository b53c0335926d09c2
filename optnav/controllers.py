"""The controller table: names → factories, imported lazily.

``CONTROLLERS[name]`` is a ``"module:attr"`` string; the attribute is a factory
``Factory(scenario) -> Controller`` (a class or a function). Later issues add their rows
here (e.g. ``"gps": "optnav.navigators.gps:GPSNavigator"``). The protocol a controller follows
is documented in :mod:`optnav.episode`.
"""

from __future__ import annotations

import importlib
from typing import Any

from optnav.config import ConfigError

CONTROLLERS: dict[str, str] = {
    "reference": "optnav.reference_driver:ReferenceDriver",
    "nmpc": "optnav.planners.mpc_tracker:NMPCNavigator",
    "ltv_mpc": "optnav.planners.mpc_tracker:LTVMPCNavigator",
    "gps": "optnav.planners.gps_navigator:GPSNavigator",
    "pure_pursuit": "optnav.planners.gps_navigator:GPSNavigator",
    "vision": "optnav.planners.visual_navigator:VisualNavigator",
    "dwa": "optnav.planners.visual_navigator:VisualNavigator",
    "hybrid": "optnav.planners.hybrid_navigator:HybridNavigator",
}


def controller_names() -> list[str]:
    return sorted(CONTROLLERS)


def resolve(table: dict[str, str], name: str, what: str) -> Any:
    """Import ``table[name]`` ("module:attr"); unknown names and missing modules are ConfigErrors."""
    if name not in table:
        raise ConfigError(f"unknown {what} '{name}'; valid: {', '.join(sorted(table))}")
    module, _, attr = table[name].partition(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"{what} '{name}' is not available: module {exc.name} is missing") from None
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise ConfigError(f"{what} '{name}': {module} has no attribute '{attr}'") from None


def make_controller(name: str, scenario) -> Any:
    """Build controller ``name`` for ``scenario``; an unknown name lists the valid ones."""
    return resolve(CONTROLLERS, name, "controller")(scenario)
