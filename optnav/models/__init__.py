"""The vehicle: Ackermann parameters and the kinematic bicycle model (NumPy / JAX / CasADi)."""

from optnav.models.bicycle import extended_rhs, kinematic_rhs, ops_for, rk4_step, rollout
from optnav.models.vehicle import VehicleParams, ackermann_wheel_angles, turning_radius

__all__ = [
    "VehicleParams",
    "ackermann_wheel_angles",
    "turning_radius",
    "kinematic_rhs",
    "extended_rhs",
    "rk4_step",
    "rollout",
    "ops_for",
]
