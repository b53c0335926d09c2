"""The rover's footprint for the DWA, without JAX: the chassis rectangle and its covering circles,
a point's distance to it, and the distance field of the ``'field'`` obstacle mode.

Shared by the JAX planner (:mod:`optnav.planners.dwa.clearance`), the compiled one
(:mod:`optnav.planners.dwa.compiled`) and the NumPy reference. Robot frame: x forward, y left,
rear-axle midpoint at the origin [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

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


def footprint_distance(pts: Any, fp: Footprint, shape: str, xp: Any = np) -> Any:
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
