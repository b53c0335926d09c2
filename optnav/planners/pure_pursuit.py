"""Pure pursuit with the paper's speed law (§2.3.2, Coulter 1992).

    α = atan2(y_g, x_g)                     look-ahead point (x_g, y_g) in the robot frame
    δ = atan(2 L sin α / l_d)               steering, clipped to ±δ_max
    v = clip(k / |δ|, v_min, v_max)         "speed inversely proportional to steering"

Look-ahead: fixed ``lookahead`` [m], or ``lookahead + lookahead_gain · v`` when the gain is
set. The steering-rate limit is applied between successive calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from optnav.config import Section
from optnav.models.vehicle import VehicleParams


class PurePursuitConfig(Section):
    lookahead: float = Field(1.2, gt=0.05, le=50.0, description="look-ahead distance l_d [m]")
    lookahead_gain: float = Field(0.0, ge=0.0, le=20.0, description="extra look-ahead per m/s of speed [s]")
    lookahead_max: float = Field(5.0, gt=0.05, le=100.0, description="cap on the speed-scaled look-ahead [m]")
    speed_gain: float = Field(0.12, ge=0.0, le=100.0, description="k in v = k/|δ| [rad·m/s]")
    v_min: float = Field(0.3, ge=0.0, le=30.0, description="lowest target speed [m/s]")
    v_max: float = Field(0.8, gt=0.0, le=30.0, description="highest target speed [m/s]")

    @model_validator(mode="after")
    def _order(self) -> "PurePursuitConfig":
        if self.v_min > self.v_max:
            raise ValueError(f"pure_pursuit.v_min = {self.v_min} must not exceed v_max = {self.v_max}")
        return self


@dataclass(frozen=True)
class PurePursuitOutput:
    steer: float  # δ command [rad]
    speed: float  # target speed [m/s]
    alpha: float  # angle to the look-ahead point in the robot frame [rad]
    lookahead: float  # l_d used [m]


def pure_pursuit_steer(alpha: float, lookahead: float, wheelbase: float) -> float:
    """δ = atan(2 L sin α / l_d) [rad]."""
    return math.atan2(2.0 * wheelbase * math.sin(alpha), lookahead)


def speed_law(steer: float, gain: float, v_min: float, v_max: float) -> float:
    """v = clip(k / |δ|, v_min, v_max); straight ahead gives v_max."""
    if abs(steer) < 1e-9:
        return v_max
    return min(max(gain / abs(steer), v_min), v_max)


class PurePursuit:
    """Stateful pure-pursuit tracker (keeps the last steer for the rate limit)."""

    def __init__(self, cfg: PurePursuitConfig, vehicle: VehicleParams) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self._last_steer: float | None = None

    def reset(self) -> None:
        self._last_steer = None

    def lookahead_distance(self, speed: float) -> float:
        c = self.cfg
        return min(c.lookahead + c.lookahead_gain * max(speed, 0.0), max(c.lookahead_max, c.lookahead))

    def command(self, pose: np.ndarray, goal_xy: np.ndarray, dt: float | None = None) -> PurePursuitOutput:
        """Steer and speed toward ``goal_xy`` (world frame) from ``pose`` = (x, y, yaw)."""
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        dx, dy = float(goal_xy[0]) - x, float(goal_xy[1]) - y
        # goal in the robot frame (x forward, y left)
        gx = math.cos(yaw) * dx + math.sin(yaw) * dy
        gy = -math.sin(yaw) * dx + math.cos(yaw) * dy
        ld = max(math.hypot(gx, gy), 1e-6)
        alpha = math.atan2(gy, gx)
        steer = pure_pursuit_steer(alpha, ld, self.vehicle.wheelbase)
        d_max = self.vehicle.max_steer
        steer = min(max(steer, -d_max), d_max)
        if dt is not None and self._last_steer is not None:
            step = self.vehicle.max_steer_rate * dt
            steer = min(max(steer, self._last_steer - step), self._last_steer + step)
        self._last_steer = steer
        c = self.cfg
        v = speed_law(steer, c.speed_gain, c.v_min, min(c.v_max, self.vehicle.max_speed))
        return PurePursuitOutput(steer=steer, speed=v, alpha=alpha, lookahead=ld)
