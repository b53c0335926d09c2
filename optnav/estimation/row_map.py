"""A map of the field's path centrelines (between the crop rows) for the row-relative camera update.

The rows as planned — the planter's guidance lines, which an RTK-guided planter logs (A-B lines)
— not as planted: the planter's own wander is what the map does not know. Points along every
path centreline, in the EKF world frame, with their tangent heading; a query returns the nearest
centreline's local line (point, heading) when the robot is between the row ends, so the camera's
lane offset and heading can be fused against it (:meth:`optnav.estimation.localizer.Localizer.fuse_row`).
Nearest-point search by a k-d tree (scipy.spatial.cKDTree).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree


class RowMap:
    """Path centrelines ``lines`` (list of (M_i, 2) arrays, each from row start to row end) [m]."""

    def __init__(self, lines: list[np.ndarray]) -> None:
        pts, yaw, first, last = [], [], [], []
        for line in lines:
            p = np.asarray(line, dtype=float)
            d = np.gradient(p, axis=0)
            pts.append(p)
            yaw.append(np.arctan2(d[:, 1], d[:, 0]))
            f = np.zeros(len(p), bool)
            f[0] = True
            g = np.zeros(len(p), bool)
            g[-1] = True
            first.append(f)
            last.append(g)
        self.points = np.vstack(pts)
        self.yaw = np.concatenate(yaw)
        self._first = np.concatenate(first)
        self._last = np.concatenate(last)
        self.tree = cKDTree(self.points)

    def line_at(self, xy: np.ndarray, max_offset: float, beyond: float = 0.0) -> tuple[np.ndarray, float] | None:
        """(point, heading [rad]) of the centreline nearest ``xy`` [m], or None when ``xy`` is more than ``beyond``
        [m] past its row ends (the guidance line extended straight into the headland: a rover entering the row
        sees it ahead) or more than ``max_offset`` [m] from it (between two paths: no safe association)."""
        _, i = self.tree.query(np.asarray(xy, dtype=float)[:2])
        p, h = self.points[i], float(self.yaw[i])
        t = np.array([math.cos(h), math.sin(h)])
        d = np.asarray(xy, dtype=float)[:2] - p
        along, across = float(d @ t), float(-d[0] * t[1] + d[1] * t[0])
        if (self._first[i] and along < -beyond) or (self._last[i] and along > beyond) or abs(across) > max_offset:
            return None
        return p, h
