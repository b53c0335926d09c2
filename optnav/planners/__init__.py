"""Planners and trackers, importable without the simulator."""

from optnav.planners.global_path import GlobalPath, GlobalPathConfig
from optnav.planners.pid import PID, PIDConfig
from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig, PurePursuitOutput, pure_pursuit_steer, speed_law

__all__ = [
    "GlobalPath",
    "GlobalPathConfig",
    "PID",
    "PIDConfig",
    "PurePursuit",
    "PurePursuitConfig",
    "PurePursuitOutput",
    "pure_pursuit_steer",
    "speed_law",
]
