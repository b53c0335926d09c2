"""Compiled (numba) per-frame queries of the synthetic camera: :meth:`optnav.sim2d.camera.SyntheticCamera.centre_rows`.

The same arithmetic as the NumPy method it replaces (squared distances dx·dx + dy·dy, the first
minimum, the offset (q − p₀)·n as q_x n_x + q_y n_y), as one loop over the row centrelines' points
instead of a dozen array calls a frame (``tests/sim2d/test_camera_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def centre_rows(lines: np.ndarray, px: float, py: float, nx: float, ny: float) -> tuple[int, int]:
    """(left, right) indices of the rows nearest either side of the ground point (px, py) [m, world]:
    each row's point nearest it (``lines`` (R, M, 2) row centrelines), its offset along the unit
    normal (nx, ny) (left: > 0), the nearest positive and non-positive one; −1 where a side has none."""
    best_l, best_r = math.inf, math.inf
    il, ir = -1, -1
    for r in range(lines.shape[0]):
        j, dmin = 0, math.inf
        for m in range(lines.shape[1]):
            dx = lines[r, m, 0] - px
            dy = lines[r, m, 1] - py
            d = dx * dx + dy * dy
            if d < dmin:
                dmin, j = d, m
        off = (lines[r, j, 0] - px) * nx + (lines[r, j, 1] - py) * ny
        if off > 0:
            if off < best_l:
                best_l, il = off, r
        elif -off < best_r:
            best_r, ir = -off, r
    return il, ir
