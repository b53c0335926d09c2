"""What :class:`optnav.envs.RowFieldEnv` observes: its Gymnasium ``Dict`` space and how one
control tick's readings fill it.

Every entry is normalised and bounded (float32, [-1, 1] unless named; an RL library needs no
wrapper): each quantity is divided by the scale in :class:`Scales` and clipped. Frames: robot
= x forward, y left, at the rear-axle midpoint; world = local ENU at the field origin.

=============  ==========  ===============================================================
key            shape       content (divided by)
=============  ==========  ===============================================================
``path``       (2K,)       the next K route points, ``path_spacing`` m apart ahead of the
                           robot's foot point on the route, in the robot frame (horizon
                           K · ``path_spacing`` m): the look-ahead points, x₁ y₁ x₂ y₂ …
``track``      (5,)        lateral offset from the route (``max_lateral``), sin and cos of
                           the heading error (robot yaw − route heading), the route's
                           curvature at the foot point (1 / minimum turning radius), its
                           reference speed (``vehicle.max_speed``)
``motion``     (3,)        wheel-encoder speed (``vehicle.max_speed``) and yaw rate (the
                           largest at full speed and lock), the steering angle read back
                           from the actuator (``vehicle.max_steer``)
``timers``     (3,)        in [0, 1]: the stuck timer — seconds without route progress over
                           ``sim.stuck_time`` (the episode fails at 1) —, the time used of the
                           limit, the share of the route done
``gps``        (5,)        (``sensors=True``) last fix, x, y in the world frame (field
                           extent), reported σ (1 m), NMEA quality (9), age (5 s, clipped)
``imu``        (10,)       (``sensors=True``) per IMU, imu1 then imu2: yaw rate (as ``motion``), forward and
                           left acceleration (10 m/s²), cos and sin of the compass heading
``estimate``   (6,)        (``estimate=True``) the two-stage EKF: x, y (field extent), cos and
                           sin yaw, speed (max speed), ready (0/1; zeros until ready)
``camera``     (H, W, 3)   (``camera=True``) uint8 RGB, the latest synthetic camera frame
``perception`` (6,)        (``perception=True``) the scenario's perception on the latest
                           frame: ok (0/1), goal x, y in the robot frame (look-ahead horizon),
                           lateral offset (row spacing), heading error (π), path width (row
                           spacing); zeros when no path is seen
=============  ==========  ===============================================================

``path`` and ``track`` come from the true pose by default (the privileged observation of most
RL benchmarks), or from the EKF estimate with ``path_pose="estimate"`` (zeros until it is
ready). Sensors report at their own rates, so the sensor entries hold the latest finite
reading; every observation lies in the space. Entries are flat vectors (or the image), as
Stable-Baselines3's ``MultiInputPolicy`` expects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from optnav.estimation.odometry import WheelOdometry
from optnav.messages import FIX_NONE, Observation

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

GPS_SIGMA_SCALE = 1.0  # [m]
GPS_QUALITY_SCALE = 9.0  # NMEA codes 0 … 9
GPS_AGE_SCALE = 5.0  # [s]
ACCEL_SCALE = 10.0  # [m/s²]


@dataclass(frozen=True)
class Scales:
    """The divisors of :mod:`optnav.envs.observation` for one scenario (SI units)."""

    horizon: float  # look-ahead horizon [m]
    max_lateral: float  # [m]
    curvature: float  # 1 / minimum turning radius [1/m]
    speed: float  # [m/s]
    yaw_rate: float  # [rad/s]
    steer: float  # [rad]
    extent: float  # field extent [m]
    row_spacing: float  # [m]

    @classmethod
    def of(cls, scenario: Scenario, horizon: float, max_lateral: float) -> "Scales":
        v = scenario.vehicle
        k = math.tan(v.max_steer) / v.wheelbase
        f = scenario.field
        extent = max(f.row_length + 2.0 * f.headland_width, f.n_plots * f.rows_per_plot * f.row_spacing, 1.0) * 1.5
        return cls(horizon=float(horizon), max_lateral=float(max_lateral), curvature=k, speed=v.max_speed,
                   yaw_rate=v.max_speed * k, steer=v.max_steer, extent=extent, row_spacing=f.row_spacing)


def _box(shape: tuple[int, ...], low: float = -1.0) -> spaces.Box:
    return spaces.Box(low=np.float32(low), high=np.float32(1.0), shape=shape, dtype=np.float32)


def unit(values: Any) -> np.ndarray:
    """float32 clipped to [-1, 1] (±inf to ±1), NaN → 0."""
    a = np.array(values, dtype=np.float32)
    np.clip(a, -1.0, 1.0, out=a)
    a[a != a] = 0.0
    return a


def observation_space(
    scenario: Scenario, path_points: int, sensors: bool, estimate: bool, camera: bool, perception: bool
) -> spaces.Dict:
    """The ``Dict`` space of the module docstring for ``scenario``."""
    d: dict[str, spaces.Space] = {
        "path": _box((2 * path_points,)),
        "track": _box((5,)),
        "motion": _box((3,)),
        "timers": _box((3,), low=0.0),
    }
    if sensors:
        d["gps"] = _box((5,))
        d["imu"] = _box((10,))
    if estimate:
        d["estimate"] = _box((6,))
    if camera:
        cam = scenario.camera
        d["camera"] = spaces.Box(0, 255, shape=(cam.height, cam.width, 3), dtype=np.uint8)
    if perception:
        d["perception"] = _box((6,))
    return spaces.Dict(d)


class SensorHold:
    """Holds each sensor's latest reading between its reports (``reset`` per episode), normalised."""

    def __init__(self, scenario: Scenario, geo: Any, scales: Scales, sensors: bool = True) -> None:
        v = scenario.vehicle
        self.geo, self.k, self.full = geo, scales, bool(sensors)  # full: GPS and IMUs too, else odometry only
        self.odometry = WheelOdometry(v.encoder_ticks_per_rev, v.wheel_radius, v.track_width, v.wheelbase)
        self.reset()

    def reset(self) -> None:
        self.odometry.reset()
        self.gps = np.zeros(5, dtype=np.float32)
        self.gps_t: float | None = None
        self.imu = np.zeros((2, 5), dtype=np.float32)
        self.odo = np.zeros(2, dtype=np.float32)

    def update(self, obs: Observation) -> None:
        """Fold in the tick's readings."""
        if obs.encoders is not None:
            odo = self.odometry.update(obs.encoders)
            if odo is not None and math.isfinite(odo.speed) and math.isfinite(odo.yaw_rate):
                self.odo[:] = (odo.speed, odo.yaw_rate)
        if not self.full:
            return
        k = self.k
        fix = obs.gps
        if fix is not None and fix.quality != FIX_NONE and math.isfinite(fix.lat) and math.isfinite(fix.lon):
            x, y = self.geo.to_local(fix.lat, fix.lon)
            sigma = fix.sigma if math.isfinite(fix.sigma) else 0.0
            self.gps[:4] = unit([x / k.extent, y / k.extent, sigma / GPS_SIGMA_SCALE, fix.quality / GPS_QUALITY_SCALE])
            self.gps_t = fix.t
        self.gps[4] = min((obs.t - (self.gps_t if self.gps_t is not None else 0.0)) / GPS_AGE_SCALE, 1.0)
        for i, imu in enumerate((obs.imu1, obs.imu2)):
            if imu is not None:
                vals = np.array([imu.gyro_z / k.yaw_rate, imu.accel_x / ACCEL_SCALE, imu.accel_y / ACCEL_SCALE,
                                 math.cos(imu.heading), math.sin(imu.heading)], dtype=np.float32)
                ok = np.isfinite(vals)
                self.imu[i, ok] = np.clip(vals[ok], -1.0, 1.0)

    def sensor_entries(self) -> dict[str, np.ndarray]:
        return {"gps": self.gps.copy(), "imu": self.imu.reshape(-1).copy()}


def perception_vector(result, scales: Scales) -> np.ndarray:
    """A :class:`optnav.perception.runtime.pipeline.PerceptionResult` → the ``perception`` entry."""
    if result is None or not result.ok:
        return np.zeros(6, dtype=np.float32)
    k = scales
    return unit([1.0, result.goal_xy[0] / k.horizon, result.goal_xy[1] / k.horizon, result.lateral_offset / k.row_spacing,
                 result.heading_error / math.pi, result.width / k.row_spacing])
