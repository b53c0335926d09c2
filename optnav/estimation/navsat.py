"""GPS (navsat) transform: lat/lon ↔ the EKF's world frame, as robot_localization's navsat_transform.

At the first fix (the *datum*) the transform between the UTM grid and the world (odometry)
frame is fixed from three things at that instant: the fix's UTM position, the robot's
absolute heading from the IMU compass, and the robot's pose in the world frame (from the
local EKF). With ψ_w the world yaw and ψ_g the grid yaw of the robot at the datum,

    θ = ψ_w − ψ_g,        p_w = R(θ) (p_utm − p_utm,0) / k + p_w,0

where ψ_g = ψ_true + γ (γ: meridian convergence from pyproj, grid yaw of true north minus
90°; −1.32° at Tifton), k the UTM point scale factor at the datum (1.0003 there: 3 mm per
10 m if ignored) and p_w,0 the antenna's world position at the datum. The UTM zone is the one
containing the datum fix and is kept for the whole run. Any later fix maps into the world
frame by the same rigid transform (:meth:`to_world`); :meth:`to_local` is an alias so a
:class:`~optnav.planners.global_path.GlobalPath` can be built directly in this frame.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pyproj import Proj, Transformer
from pyproj.enums import TransformDirection

from optnav.geo import utm_crs_for
from optnav.geometry import wrap_angle


_FORWARD = TransformDirection.FORWARD


def _public_point(tf: Transformer) -> Any:
    """``tf.transform`` of one (x, y) with the point path's keyword arguments."""
    def point(inx: float, iny: float, inz: None, intime: None, direction: Any, radians: bool, errcheck: bool) -> Any:
        return tf.transform(inx, iny, direction=direction, radians=radians, errcheck=errcheck)

    return point


class NavSatTransform:
    """Rigid UTM ↔ world transform anchored at the datum fix (see module doc)."""

    def __init__(self) -> None:
        self.crs = None
        self.theta = 0.0  # world yaw − grid yaw [rad]
        self.convergence = 0.0  # γ at the datum [rad]
        self.scale = 1.0  # UTM point scale factor k at the datum
        self._utm0 = np.zeros(2)
        self._world0 = np.zeros(2)
        self._fwd: Transformer | None = None
        self._fwd_point: Any = None  # the forward transform of one point (see set_datum)
        self._inv: Transformer | None = None

    @property
    def ready(self) -> bool:
        return self._fwd is not None

    def set_datum(self, lat: float, lon: float, heading_true: float, world_pose: Any, antenna_x: float = 0.0) -> None:
        """Anchor the transform: fix at (lat, lon) [deg], IMU heading (CCW from east, true) [rad],
        robot world pose (x, y, yaw) from the local estimate, GPS antenna ``antenna_x`` ahead [m]."""
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(heading_true)):
            raise ValueError(f"navsat datum needs finite lat/lon/heading, got {lat}, {lon}, {heading_true}")
        self.crs = utm_crs_for(lat, lon)
        self._fwd = Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)
        self._inv = Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
        # the point path Transformer.transform itself takes for two floats (pyproj ≥ 3.1), called without
        # that Python wrapper: ≈ 0.5 µs of a GPS tick's ≈ 3; the public call where a pyproj lacks it
        # (tests/navigators/test_tick_fast_paths.py holds the two equal)
        self._fwd_point = getattr(getattr(self._fwd, "_transformer", None), "_transform_point", None) or _public_point(self._fwd)
        factors = Proj(self.crs).get_factors(lon, lat)
        self.convergence = math.radians(factors.meridian_convergence)
        self.scale = float(factors.meridional_scale)
        e, n = self._fwd.transform(lon, lat)
        self._utm0 = np.array([e, n], dtype=float)
        xw, yw, yaw_w = (float(v) for v in np.asarray(world_pose, dtype=float)[:3])
        grid_yaw = heading_true + self.convergence
        self.theta = wrap_angle(yaw_w - grid_yaw)
        self._world0 = np.array([xw + antenna_x * math.cos(yaw_w), yw + antenna_x * math.sin(yaw_w)])
        c, s = math.cos(self.theta), math.sin(self.theta)
        self._R = np.array([[c, -s], [s, c]])
        # the same numbers as Python floats, for the per-tick scalar paths
        self._c, self._s = float(self._R[0, 0]), float(self._R[1, 0])
        self._e0, self._n0 = float(self._utm0[0]), float(self._utm0[1])
        self._x0, self._y0 = float(self._world0[0]), float(self._world0[1])
        self._scalars = (self._c, self._s, self.scale, self._e0, self._n0, self._x0, self._y0)  # to_world's, one read

    def _need(self) -> None:
        if not self.ready:
            raise RuntimeError("navsat transform has no datum yet (call set_datum with the first fix)")

    def to_world(self, lat: Any, lon: Any) -> tuple[Any, Any]:
        """lat/lon [deg] → world (x, y) [m]; scalars or arrays."""
        point = self._fwd_point
        if point is not None and isinstance(lat, float) and isinstance(lon, float):  # one fix a tick: float arithmetic, the same operations
            e, n = point(inx=lon, iny=lat, inz=None, intime=None, direction=_FORWARD, radians=False, errcheck=False)
            c, s, k, e0, n0, x0, y0 = self._scalars
            de, dn = e - e0, n - n0
            return (c * de - s * dn) / k + x0, (s * de + c * dn) / k + y0
        self._need()
        e, n = self._fwd.transform(lon, lat)
        c, s, k = self._R[0, 0], self._R[1, 0], self.scale
        de, dn = np.asarray(e, dtype=float) - self._utm0[0], np.asarray(n, dtype=float) - self._utm0[1]
        x = (c * de - s * dn) / k + self._world0[0]
        y = (s * de + c * dn) / k + self._world0[1]
        if np.ndim(x) == 0:
            return float(x), float(y)
        return x, y

    to_local = to_world  # the LocalFrame protocol used by GlobalPath

    def to_latlon(self, x: Any, y: Any) -> tuple[Any, Any]:
        """world (x, y) [m] → lat/lon [deg]."""
        self._need()
        c, s, k = self._R[0, 0], self._R[1, 0], self.scale
        dx, dy = np.asarray(x, dtype=float) - self._world0[0], np.asarray(y, dtype=float) - self._world0[1]
        u0 = (c * dx + s * dy) * k + self._utm0[0]
        u1 = (-s * dx + c * dy) * k + self._utm0[1]
        lon, lat = self._inv.transform(u0, u1)
        if np.ndim(lat) == 0:
            return float(lat), float(lon)
        return lat, lon

    def pose_to(self, frame: Any, pose: Any) -> np.ndarray:
        """World pose (x, y, yaw) → the same pose in another lat/lon-anchored ``frame``
        (anything with ``to_local(lat, lon)``, e.g. the field's GeoReference). The yaw is
        carried by a second point 1 m ahead, so frame rotations need no special case."""
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        # point by point with floats: pyproj's scalar path gives the array path's numbers at a
        # fifth of the cost (this runs every tick for the log)
        fx0, fy0 = self._to_frame(frame, x, y)
        fx1, fy1 = self._to_frame(frame, x + math.cos(yaw), y + math.sin(yaw))
        return np.array([fx0, fy0, math.atan2(fy1 - fy0, fx1 - fx0)])

    def poses_to(self, frame: Any, poses: np.ndarray) -> np.ndarray:
        """:meth:`pose_to` of (N, 3) world poses at once (the same PROJ pipeline on arrays: the
        same numbers as point by point, at a fraction of the cost): (N, 3) in ``frame``."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        x, y, yaw = p[:, 0], p[:, 1], p[:, 2]
        fx0, fy0 = self._to_frame(frame, x, y)
        fx1, fy1 = self._to_frame(frame, x + np.cos(yaw), y + np.sin(yaw))
        return np.column_stack([fx0, fy0, np.arctan2(fy1 - fy0, fx1 - fx0)])

    def _to_frame(self, frame: Any, x: Any, y: Any) -> tuple[Any, Any]:
        """World (x, y) [m] → ``frame``'s local (x, y) [m], one point: UTM → the frame in one
        PROJ pipeline when the frame names its CRS (a GeoReference), else through lat/lon."""
        self._need()
        c, s, k = self._c, self._s, self.scale
        dx, dy = x - self._x0, y - self._y0
        e, n = (c * dx + s * dy) * k + self._e0, (-s * dx + c * dy) * k + self._n0
        cache = getattr(self, "_frame_tf", None)
        if cache is None or cache[0] is not frame:
            crs = getattr(frame, "crs", None)
            cache = self._frame_tf = (frame, Transformer.from_crs(self.crs, crs, always_xy=True) if isinstance(crs, str) else None)
        if cache[1] is not None:
            fx, fy = cache[1].transform(e, n)
        else:
            lon, lat = self._inv.transform(e, n)
            fx, fy = frame.to_local(lat, lon)
        if np.ndim(fx):  # the arrays of poses_to
            return np.asarray(fx, dtype=float), np.asarray(fy, dtype=float)
        return float(fx), float(fy)
