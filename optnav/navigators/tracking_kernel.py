"""The GPS path tracking's tick as one compiled (numba) call: both EKFs, the GPS fix and the tracked projection.

:func:`tick` runs :func:`optnav.estimation.kernels.fused_fuse` (the local and the global filter's prediction
and direct observations, then the fix) and :func:`optnav.planners.path_kernels.track` (the global estimate's
foot point on the path) in one dispatch: the compiled functions
:meth:`optnav.navigators.path_tracking.GPSPathTracking.update` otherwise calls one by one, in that order, so
the same numbers bit for bit (``tests/navigators/test_tick_fast_paths.py``). The Python around it
(:meth:`Localizer.fused_begin` / :meth:`~Localizer.fused_end`: the fix's checks and its pyproj conversion,
the counters) stays Python. Why one call: each compiled call costs ≈ 0.2 µs an argument to dispatch, and
a tick of separate calls spent more in their dispatch and the Python between them than in the filters.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from optnav.estimation import kernels as estimation_kernels
from optnav.estimation.kernels import fused_fuse
from optnav.estimation.localizer import IO_CALLER
from optnav.planners import path_kernels
from optnav.planners.path_kernels import track
from optnav.provenance import cache_keyed_on

# the caller's slots of the localiser's io array, from IO_CALLER: in the hint (nearest sample), the search
# window behind and ahead [m]; out the global estimate x, y [m], yaw [rad], v [m/s], √(P_xx + P_yy) [m],
# then the nearest sample, the foot point's s [m], x, y [m], the lateral offset [m] and the path heading [rad]
T_HINT, T_BEHIND, T_AHEAD = IO_CALLER, IO_CALLER + 1, IO_CALLER + 2
T_OUT = IO_CALLER + 3


def _tick(state: np.ndarray, const: np.ndarray, io: np.ndarray, cols: np.ndarray) -> None:
    """One tick: the localiser (:data:`optnav.estimation.localizer.FUSED_LAYOUT`), then the global estimate's
    projection on the path ``cols`` (:func:`optnav.planners.path_kernels.columns`) from the hint; into ``io``."""
    fused_fuse(state, const, io)
    x = state[42]
    y = state[43]
    i, sf, fx, fy, lateral, heading = track(cols, x, y, int(io[T_HINT]), io[T_BEHIND], io[T_AHEAD])
    o = T_OUT
    io[o] = x
    io[o + 1] = y
    io[o + 2] = state[44]
    io[o + 3] = state[45]
    io[o + 4] = np.sqrt(max(state[48] + state[55], 0.0))  # EKF.position_sigma: P2[0, 0] + P2[1, 1]
    io[o + 5] = i
    io[o + 6] = sf
    io[o + 7] = fx
    io[o + 8] = fy
    io[o + 9] = lateral
    io[o + 10] = heading


# its callees live in estimation.kernels and planners.path_kernels: an edit there recompiles it
# (numba keys a cache on the function's own file only)
tick = cache_keyed_on(njit(cache=True)(_tick), estimation_kernels, path_kernels)
