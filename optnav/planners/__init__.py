"""Planners and trackers, importable without the simulator."""

from optnav.planners.pid import PID, PIDConfig
from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig, pure_pursuit_steer, speed_law

__all__ = ["PID", "PIDConfig", "PurePursuit", "PurePursuitConfig", "pure_pursuit_steer", "speed_law"]
