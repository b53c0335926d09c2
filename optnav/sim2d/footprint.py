"""The ground under a few body-frame points, written once: bilinear lookups in the terrain's grid.

Plain Python on flat buffers, so that it runs as is in :meth:`Terrain.footprint
<optnav.sim2d.terrain.Terrain.footprint>` / :meth:`~optnav.sim2d.terrain.Terrain.friction_footprint`
and the reference world (``physics.backend = "python"``, on ``memoryview``\\ s of the grid) and
compiled in :mod:`optnav.sim2d.world_kernels` (``physics.backend = "numba"``, on NumPy arrays):
the same IEEE operations in the same order, so the same numbers to the last bit. A leaf (it
calls nothing of its own), which is what lets numba jit it unchanged.

Points outside the grid take the value of the nearest edge node.
"""

from __future__ import annotations

import math
from typing import Any


def sample(grid: Any, loose: Any, geom: Any, offsets: Any, x: float, y: float, c: float, s: float,
           mu0: float, d_mu: float, has_loose: bool, G: Any, MU: Any) -> None:
    """At the body-frame points ``offsets`` = (dx₀, dy₀, dx₁, dy₁, …) [m] of a body at (x, y) [m,
    world] heading (cos, sin) = (c, s): the ground (crr, ∂h/∂x, ∂h/∂y, h) of point k into
    ``G[4k:4k + 4]`` and, with ``has_loose``, the tyre–ground friction μ₀ + Δμ · (loose share) into
    ``MU[k]``. ``grid``: the terrain's (ny, nx, 4) grid, flat; ``loose``: its (ny, nx) loose-soil
    mask, flat; ``geom`` = (x₀, y₀, 1/h, nx, largest x index, largest y index) of the grid."""
    x0, y0, inv_h = geom[0], geom[1], geom[2]
    nx = int(geom[3])
    xmax, ymax = geom[4], geom[5]
    row = nx * 4
    for p in range(len(offsets) // 2):
        dx, dy = offsets[2 * p], offsets[2 * p + 1]
        fx = (x + dx * c - dy * s - x0) * inv_h
        fy = (y + dx * s + dy * c - y0) * inv_h
        fx = 0.0 if fx < 0.0 else (xmax if fx > xmax else fx)
        fy = 0.0 if fy < 0.0 else (ymax if fy > ymax else fy)
        i = int(fx)
        j = int(fy)
        tx = fx - i
        ty = fy - j
        k00 = (j * nx + i) * 4
        k01 = k00 + row
        w10 = tx * (1.0 - ty)
        w00 = (1.0 - ty) - w10
        w11 = tx * ty
        w01 = ty - w11
        for ch in range(4):
            G[4 * p + ch] = w00 * grid[k00 + ch] + w10 * grid[k00 + 4 + ch] + w01 * grid[k01 + ch] + w11 * grid[k01 + 4 + ch]
        if has_loose:
            k = j * nx + i
            share = (1.0 - ty) * ((1.0 - tx) * loose[k] + tx * loose[k + 1]) + ty * ((1.0 - tx) * loose[k + nx] + tx * loose[k + nx + 1])
            MU[p] = mu0 + d_mu * share


def attitude(G: Any, inv_2w: float, inv_2l: float) -> tuple[float, float]:
    """The chassis (roll, pitch) [rad] from the heights under the wheels RL, RR, FL, FR in ``G``
    (as :func:`sample` writes them): roll > 0 left side up, pitch > 0 nose down;
    ``inv_2w`` = 1 / (2 track), ``inv_2l`` = 1 / (2 wheelbase) [1/m]."""
    h_rl, h_rr, h_fl, h_fr = G[3], G[7], G[11], G[15]
    return math.atan((h_rl + h_fl - h_rr - h_fr) * inv_2w), -math.atan((h_fl + h_fr - h_rl - h_rr) * inv_2l)
