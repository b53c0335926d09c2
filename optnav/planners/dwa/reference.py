"""A slow, obviously-correct NumPy (float64) DWA with the same scoring as ``optnav.planners.dwa.planner``.

Written as plain loops over candidates and sample times, with the equations in the open,
so the JAX and the compiled planners can be checked against it (tests/planners/test_dwa.py, tests/planners/test_dwa_numba.py). Do not use it to drive.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optnav.geometry import wrap_angle
from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa.footprint import Footprint, distance_field
from optnav.planners.dwa.window import grid_fractions, window_bounds
from optnav.planners.dwa.config import DWAConfig


def arc_pose(s: float, kappa: float) -> tuple[float, float, float]:
    """Pose after arc length s [m] on curvature κ [1/m] from the origin (robot frame)."""
    th = kappa * s
    if abs(kappa) < 1e-12:
        return s, 0.0, th
    return math.sin(th) / kappa, (1.0 - math.cos(th)) / kappa, th


def rect_distance(pose: tuple[float, float, float], points: np.ndarray, fp: Footprint) -> float:
    """Distance from the chassis rectangle at ``pose`` to the nearest point (0 if one is inside)."""
    if len(points) == 0:
        return math.inf
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    bx = c * dx + s * dy  # point in the pose frame
    by = -s * dx + c * dy
    qx = np.maximum(np.abs(bx - fp.cx) - fp.hx, 0.0)
    qy = np.maximum(np.abs(by) - fp.hy, 0.0)
    return float(np.sqrt(qx**2 + qy**2).min())


def circle_centres(pose: tuple[float, float, float], fp: Footprint) -> list[tuple[float, float]]:
    x, y, th = pose
    return [(x + math.cos(th) * a, y + math.sin(th) * a) for a in fp.circle_x]


def circles_distance_points(pose: tuple[float, float, float], points: np.ndarray, fp: Footprint) -> float:
    if len(points) == 0:
        return math.inf
    best = math.inf
    for cx, cy in circle_centres(pose, fp):
        d = float(np.hypot(points[:, 0] - cx, points[:, 1] - cy).min()) - fp.circle_r
        best = min(best, d)
    return max(best, 0.0)


def bilinear(grid: np.ndarray, x0: float, y0: float, res: float, x: float, y: float) -> float:
    h, w = grid.shape
    u = min(max((x - x0) / res, 0.0), w - 1.0)
    v = min(max((y - y0) / res, 0.0), h - 1.0)
    i = min(int(math.floor(u)), w - 2)
    j = min(int(math.floor(v)), h - 2)
    fu, fv = u - i, v - j
    g = grid.astype(np.float64)
    return (1 - fv) * ((1 - fu) * g[j, i] + fu * g[j, i + 1]) + fv * ((1 - fu) * g[j + 1, i] + fu * g[j + 1, i + 1])


def circles_distance_field(pose: tuple[float, float, float], grid: np.ndarray, cfg: DWAConfig, fp: Footprint) -> float:
    x0, _, y0, _ = cfg.field_extent
    best = min(bilinear(grid, x0, y0, cfg.field_resolution, cx, cy) - fp.circle_r for cx, cy in circle_centres(pose, fp))
    return max(best, 0.0)


def _normalize(raw: np.ndarray, admissible: np.ndarray) -> np.ndarray:
    if not admissible.any():
        return np.zeros_like(raw)
    lo, hi = raw[admissible].min(), raw[admissible].max()
    if not hi > lo:
        return np.zeros_like(raw)
    return (raw - lo) / (hi - lo)


def reference_evaluate(
    cfg: DWAConfig, vehicle: VehicleParams, v0: float, steer0: float, goal_xy: Any, obstacles: np.ndarray | None
) -> dict[str, np.ndarray]:
    """Every candidate's terms, as :meth:`optnav.planners.dwa.planner.DWA.evaluate` returns them."""
    fp = Footprint.from_vehicle(vehicle, cfg.footprint_circles)
    pts = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(-1, 2)
    if cfg.ignore_inside:  # obstacles already touching the footprint at the start are dropped
        shape = "circles" if cfg.obstacle_mode == "field" else cfg.footprint
        keep = [rect_distance((0.0, 0.0, 0.0), pts[i : i + 1], fp) if shape == "rectangle"
                else circles_distance_points((0.0, 0.0, 0.0), pts[i : i + 1], fp) for i in range(len(pts))]
        pts = pts[np.array(keep, dtype=float) > cfg.safety_margin] if len(pts) else pts
    grid = distance_field(pts, cfg) if cfg.obstacle_mode == "field" else None
    gx, gy = float(goal_xy[0]), float(goal_xy[1])
    v_lo, v_hi, d_lo, d_hi = (float(b) for b in window_bounds(cfg, vehicle, v0, steer0, xp=np))
    ds = cfg.clearance_ds
    n_samples = cfg.n_arc_samples(vehicle.max_speed)

    rows = []
    for fv in grid_fractions(cfg.v_samples, 1.0):
        for fd in grid_fractions(cfg.steer_samples, 0.5):
            v = v_lo + (v_hi - v_lo) * fv
            steer = d_lo + (d_hi - d_lo) * fd
            kappa = math.tan(steer) / vehicle.wheelbase
            # samples s_j = j·ds from the current pose to the first one at or past the arc's end v·T
            last = min(max(math.ceil(v * cfg.horizon / ds - 1e-3), 0), n_samples - 1)
            clear, free_dist = math.inf, math.inf
            for j in range(last + 1):
                pose = arc_pose(j * ds, kappa)
                if grid is not None:
                    d = circles_distance_field(pose, grid, cfg, fp)
                elif cfg.footprint == "rectangle":
                    d = rect_distance(pose, pts, fp)
                else:
                    d = circles_distance_points(pose, pts, fp)
                clear = min(clear, d)
                if d <= cfg.safety_margin and math.isinf(free_dist):
                    free_dist = max(j - 1, 0) * ds  # arc length to the last sample known to be free
            ex, ey, eth = arc_pose(v * cfg.horizon, kappa)
            err = math.atan2(gy - ey, gx - ex) - eth
            err = abs(wrap_angle(err))
            rows.append(dict(
                v=v, steer=steer, omega=v * kappa, clearance=clear, free_dist=free_dist,
                admissible=v * v <= 2.0 * vehicle.max_decel * free_dist,
                heading_raw=math.pi - err, clearance_raw=min(clear, cfg.critics.clearance.cap), velocity_raw=v,
            ))
    out = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    adm = out["admissible"]
    total = np.zeros(len(rows))
    for name, critic in cfg.critics:  # [dwa.critics.<name>], in the planner's order
        out[f"raw_{name}"] = out.pop(f"{name}_raw")
        out[f"term_{name}"] = _normalize(out[f"raw_{name}"], adm)
        total += critic.weight * out[f"term_{name}"]
    out["total"] = np.where(adm, total, -np.inf)
    out["best"] = np.array(int(np.argmax(out["total"])))
    out["n_admissible"] = np.array(int(adm.sum()))
    return out
