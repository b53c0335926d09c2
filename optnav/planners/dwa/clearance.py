"""Clearance of the rover's footprint to obstacle points, for the DWA (JAX, float32).

The chassis rectangle (exact) or a row of covering circles, in each pose's frame; obstacle
points as a fixed-size padded array reduced in blocks, or a distance field built once with
``scipy.ndimage.distance_transform_edt`` and read bilinearly. Robot frame at planning time:
x forward, y left, rear-axle midpoint at the origin [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa.config import DWAConfig


@dataclass(frozen=True)
class Footprint:
    """Chassis rectangle in the body frame: centre (cx, 0), half extents (hx, hy) [m]; circles cover it."""

    cx: float
    hx: float
    hy: float
    circle_x: tuple[float, ...]  # circle centres on the body x axis [m]
    circle_r: float  # radius of every circle [m]

    @staticmethod
    def from_vehicle(vehicle: VehicleParams, n_circles: int = 3) -> "Footprint":
        # tyres stick out past the chassis on narrow rovers: cover whichever is wider
        half_w = 0.5 * max(vehicle.width, vehicle.track_width + vehicle.wheel_width)
        hx = 0.5 * vehicle.length
        cx = hx - vehicle.rear_overhang
        seg = vehicle.length / n_circles
        xs = tuple(-vehicle.rear_overhang + (j + 0.5) * seg for j in range(n_circles))
        return Footprint(cx=cx, hx=hx, hy=half_w, circle_x=xs, circle_r=math.hypot(0.5 * seg, half_w))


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


def footprint_distance(pts: Any, fp: Footprint, shape: str, xp: Any = jnp) -> Any:
    """(M,) distance [m] of each robot-frame point (M, 2) to the footprint at the origin; 0 inside.

    ``shape`` 'rectangle' (the chassis) or 'circles' (the covering circles); ``xp`` jnp on the
    device, np on the host (the field mode's filtering before the distance transform).
    """
    if shape == "rectangle":
        qx = xp.maximum(xp.abs(pts[:, 0] - fp.cx) - fp.hx, 0.0)
        qy = xp.maximum(xp.abs(pts[:, 1]) - fp.hy, 0.0)
        return xp.sqrt(qx * qx + qy * qy)
    cx = xp.asarray(fp.circle_x, dtype=pts.dtype)
    return xp.maximum(xp.min(xp.hypot(pts[:, None, 0] - cx[None, :], pts[:, None, 1]), axis=1) - fp.circle_r, 0.0)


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


def field_shape(cfg: DWAConfig) -> tuple[int, int]:
    """(rows, cols) of the distance grid: nodes every ``field_resolution`` over ``field_extent``."""
    x0, x1, y0, y1 = cfg.field_extent
    r = cfg.field_resolution
    return int(math.floor((y1 - y0) / r + 1e-9)) + 1, int(math.floor((x1 - x0) / r + 1e-9)) + 1


def distance_field(points: np.ndarray, cfg: DWAConfig) -> np.ndarray:
    """Grid of distances [m] from each node to the nearest obstacle (robot frame), float32.

    Points snap to their nearest node; the Euclidean distance transform
    (``scipy.ndimage.distance_transform_edt``) then gives node-to-occupied-node distances,
    so the error is at most half a cell diagonal. Points outside the box are dropped; with
    no point inside, every node holds the box diagonal (free).
    """
    from scipy.ndimage import distance_transform_edt

    h, w = field_shape(cfg)
    x0, _, y0, _ = cfg.field_extent
    r = cfg.field_resolution
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ix = np.rint((pts[:, 0] - x0) / r).astype(np.int64)
    iy = np.rint((pts[:, 1] - y0) / r).astype(np.int64)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    free = np.ones((h, w), dtype=bool)
    free[iy[inside], ix[inside]] = False
    if free.all():
        return np.full((h, w), math.hypot(h, w) * r, dtype=np.float32)
    return (distance_transform_edt(free) * r).astype(np.float32)
