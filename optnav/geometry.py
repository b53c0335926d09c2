"""Plane geometry every layer shares: angle wrapping (world frame, radians).

Frames and units as everywhere in optnav: world = local ENU (x east, y north) [m], yaw
counter-clockwise from x [rad], lateral offsets positive to the left of the direction of
travel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a: Any) -> Any:
    """Angle(s) ``a`` [rad] wrapped to (−π, π]; a float in gives a float out, an array an array.

    Exact: an angle already inside comes back bit for bit, one outside loses a whole number
    of 2π and nothing else (``fmod`` is exact, and the one correction after it is exact by
    Sterbenz's lemma), so wrapping adds no round-off to a filter state that is wrapped every
    tick.
    """
    if isinstance(a, (float, int)):  # np.float64 is a float
        r = math.fmod(a, TWO_PI)
        if r > math.pi:
            return r - TWO_PI
        if r <= -math.pi:
            return r + TWO_PI
        return r
    r = np.fmod(np.asarray(a, dtype=float), TWO_PI)
    return np.where(r > math.pi, r - TWO_PI, np.where(r <= -math.pi, r + TWO_PI, r))
