"""Wheel odometry: rear-wheel quadrature ticks → forward speed and yaw rate (the paper's /enc_odom).

Kinematics of the rear axle (no slip), wheel radius r, track W, tick count N per revolution:

    Δφ = 2π Δticks / N                    wheel rotation [rad]
    v  = r (Δφ_L + Δφ_R) / (2 Δt)         forward speed of the rear-axle midpoint
    ω  = r (Δφ_R − Δφ_L) / (W Δt)         yaw rate (differential of the rear wheels)

The bicycle model gives a second yaw-rate estimate ω = v tan δ / L from the steering angle;
:meth:`WheelOdometry.kinematic_yaw_rate` exposes it. Wheel slip on rough ground shows up as
odometry error, which is why the EKF fuses the IMUs as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from optnav.messages import EncoderReading, builder


@dataclass(frozen=True)
class OdometryReading:
    t: float  # [s]
    dt: float  # interval since the previous reading [s]
    speed: float  # rear-axle forward speed [m/s]
    yaw_rate: float  # [rad/s]
    distance: float  # distance travelled over the interval [m]


_ODOMETRY_READING = builder(OdometryReading)


class WheelOdometry:
    """Differences successive :class:`EncoderReading` s into :class:`OdometryReading` s."""

    def __init__(self, ticks_per_rev: int, wheel_radius: float, track_width: float, wheelbase: float | None = None) -> None:
        if ticks_per_rev <= 0 or wheel_radius <= 0 or track_width <= 0:
            raise ValueError(
                f"odometry: ticks_per_rev ({ticks_per_rev}), wheel_radius ({wheel_radius}) and "
                f"track_width ({track_width}) must be positive"
            )
        self.ticks_per_rev = int(ticks_per_rev)
        self.wheel_radius = float(wheel_radius)
        self.track_width = float(track_width)
        self.wheelbase = wheelbase
        self._prev: EncoderReading | None = None

    def reset(self) -> None:
        self._prev = None

    def update(self, enc: EncoderReading) -> OdometryReading | None:
        """Speed and yaw rate since the previous reading (None for the first or a non-advancing one)."""
        prev, self._prev = self._prev, enc
        if prev is None:
            return None
        dt = enc.t - prev.t
        if dt <= 0.0:
            return None
        k = 2.0 * math.pi * self.wheel_radius / self.ticks_per_rev  # metres per tick
        dl = (enc.ticks_left - prev.ticks_left) * k
        dr = (enc.ticks_right - prev.ticks_right) * k
        dist = 0.5 * (dl + dr)
        # OdometryReading(t, dt, speed, yaw_rate, distance), every field in order (optnav.messages.builder)
        return _ODOMETRY_READING(enc.t, dt, dist / dt, (dr - dl) / (self.track_width * dt), dist)

    def kinematic_yaw_rate(self, speed: float, steer: float) -> float:
        """ω = v tan δ / L [rad/s] (needs ``wheelbase``)."""
        if self.wheelbase is None:
            raise ValueError("odometry: kinematic yaw rate needs the wheelbase")
        return speed * math.tan(steer) / self.wheelbase
