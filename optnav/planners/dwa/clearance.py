"""Clearance of the rover's footprint to obstacle points, for the DWA (JAX, float32).

The chassis rectangle (exact) or a row of covering circles, in each pose's frame; obstacle
points as a fixed-size padded array reduced in blocks, or a distance field built once with
``scipy.ndimage.distance_transform_edt`` and read bilinearly. Robot frame at planning time:
x forward, y left, rear-axle midpoint at the origin [m].
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from optnav.planners.dwa.config import DWAConfig
from optnav.planners.dwa.footprint import Footprint, distance_field, field_shape, footprint_distance

__all__ = ["Footprint", "circles_clearance_field", "circles_clearance_points", "distance_field", "field_shape",
           "footprint_distance", "rect_clearance"]  # the footprint's JAX-free parts live in footprint.py


def _point_block(pts: Any, P: int) -> int:
    for b in (32, 16, 8, 4, 2):
        if P % b == 0:
            return b
    return 1


def _min_over_points(pts: Any, per_point: Any, init: Any) -> Any:
    """min over obstacle rows of ``per_point(px, py)`` (same shape as ``init``).

    Blocks of points are unrolled into one fused kernel and a scan walks the blocks, so the
    pose arrays stay in cache and no (poses × points) array is ever materialised.
    """
    P = pts.shape[0]
    b = _point_block(pts, P)

    def body(acc, blk):
        for j in range(b):
            acc = jnp.minimum(acc, per_point(blk[j, 0], blk[j, 1]))
        return acc, None

    acc, _ = jax.lax.scan(body, init, pts.reshape(P // b, b, 2))
    return acc


def rect_clearance(x: Any, y: Any, th: Any, pts: Any, fp: Footprint) -> Any:
    """Distance [m] from the chassis rectangle at poses (x, y, θ) to the nearest point; 0 inside."""
    c, s = jnp.cos(th), jnp.sin(th)
    # point p in the pose frame, shifted to the rectangle centre: l = Rᵀ(p − x) − (cx, 0)
    ox = c * x + s * y + fp.cx
    oy = c * y - s * x
    # materialise the per-pose terms once; otherwise XLA re-fuses sin/cos into the point loop
    c, s, ox, oy = jax.lax.optimization_barrier((c, s, ox, oy))
    hx, hy = fp.hx, fp.hy

    def sq_dist(px: Any, py: Any) -> Any:
        qx = jnp.maximum(jnp.abs(c * px + s * py - ox) - hx, 0.0)
        qy = jnp.maximum(jnp.abs(c * py - s * px - oy) - hy, 0.0)
        return qx * qx + qy * qy

    return jnp.sqrt(_min_over_points(pts, sq_dist, jnp.full_like(x, jnp.inf)))


def circle_centres(x: Any, y: Any, th: Any, fp: Footprint) -> tuple[Any, Any]:
    """Footprint circle centres at poses (…,) → arrays (…, n_circles) [m]."""
    a = jnp.asarray(fp.circle_x, dtype=x.dtype)
    cx = x[..., None] + jnp.cos(th)[..., None] * a
    cy = y[..., None] + jnp.sin(th)[..., None] * a
    return cx, cy


def circles_clearance_points(x: Any, y: Any, th: Any, pts: Any, fp: Footprint) -> Any:
    """max(0, min over circles and points of |p − centre| − r) at each pose [m]."""
    cx, cy = jax.lax.optimization_barrier(circle_centres(x, y, th, fp))

    def sq_dist(px: Any, py: Any) -> Any:
        return (cx - px) ** 2 + (cy - py) ** 2

    d = jnp.sqrt(_min_over_points(pts, sq_dist, jnp.full_like(cx, jnp.inf)))
    return jnp.maximum(jnp.min(d, axis=-1) - fp.circle_r, 0.0)


def bilinear(grid: Any, origin: tuple[float, float], res: float, x: Any, y: Any) -> Any:
    """Bilinear lookup of ``grid[iy, ix]`` (node (0, 0) at ``origin``) at (x, y); clamped to the box."""
    h, w = grid.shape
    u = jnp.clip((x - origin[0]) / res, 0.0, w - 1.0)
    v = jnp.clip((y - origin[1]) / res, 0.0, h - 1.0)
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, w - 2)
    j0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, h - 2)
    fu, fv = u - i0, v - j0
    g00 = grid[j0, i0]
    g01 = grid[j0, i0 + 1]
    g10 = grid[j0 + 1, i0]
    g11 = grid[j0 + 1, i0 + 1]
    return (1 - fv) * ((1 - fu) * g00 + fu * g01) + fv * ((1 - fu) * g10 + fu * g11)


def circles_clearance_field(x: Any, y: Any, th: Any, grid: Any, cfg: DWAConfig, fp: Footprint) -> Any:
    cx, cy = circle_centres(x, y, th, fp)
    x0, _, y0, _ = cfg.field_extent
    d = bilinear(grid, (x0, y0), cfg.field_resolution, cx, cy)
    return jnp.maximum(jnp.min(d, axis=-1) - fp.circle_r, 0.0)
