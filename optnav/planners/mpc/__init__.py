"""Receding-horizon path tracking: a CasADi NMPC (IPOPT / FATROP / RTI) and an OSQP LTV-MPC.

:mod:`~optnav.planners.mpc.receding_horizon` the reference, bounds and solution types both
share; :mod:`~optnav.planners.mpc.nmpc` and :mod:`~optnav.planners.mpc.ltv` the two solvers;
:mod:`~optnav.planners.mpc.config` their settings.
"""

from optnav.planners.mpc.config import MPCConfig
from optnav.planners.mpc.ltv import LTVMPC
from optnav.planners.mpc.nmpc import NMPC
from optnav.planners.mpc.receding_horizon import MPCSolution, PathReference, RecedingHorizonTracker

__all__ = ["LTVMPC", "MPCConfig", "MPCSolution", "NMPC", "PathReference", "RecedingHorizonTracker"]
