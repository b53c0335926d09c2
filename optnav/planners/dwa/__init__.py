"""The Dynamic Window Approach (Fox et al. 1997) for an Ackermann rover, JAX-vectorised.

:mod:`~optnav.planners.dwa.planner` the window, rollouts and admissibility; :mod:`~optnav.planners.dwa.clearance`
the footprint-to-obstacle distances; :mod:`~optnav.planners.dwa.critics`
the weighted cost terms; :mod:`~optnav.planners.dwa.config` its settings;
:mod:`~optnav.planners.dwa.reference` a float64 NumPy twin the tests check the JAX scores against.
"""

from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.planner import DWA, cached_dwa

__all__ = ["DWA", "DWAConfig", "cached_dwa"]
