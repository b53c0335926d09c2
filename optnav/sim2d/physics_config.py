"""Configuration of the pymunk physics step and the tyre/motor model."""

from __future__ import annotations

from pydantic import Field

from optnav.config import Section


class PhysicsConfig(Section):
    substeps: int = Field(2, ge=1, le=50, description="physics steps per control tick")
    motor_force: float = Field(400.0, gt=0.0, le=1e5, description="drive force at full command, at standstill [N]")
    motor_back_emf: float = Field(200.0, ge=0.0, le=1e5, description="back-EMF: drive force lost per m/s of wheel rim speed, F = motor_force*u - back_emf*v_wheel [N s/m]")
    cornering_stiffness: float = Field(3000.0, gt=0.0, le=1e7, description="lateral force per rad of slip, per axle [N/rad]")
    yaw_inertia_scale: float = Field(1.0, gt=0.0, le=10.0, description="multiplies the box inertia of the chassis")
    slip_stiffness: float = Field(3000.0, gt=0.0, le=1e7, description="longitudinal tyre force per unit slip ratio, per wheel [N]")
    min_slip_speed: float = Field(0.05, gt=0.0, le=5.0, description="speed floor in the slip-ratio / slip-angle denominators [m/s]")
    com_ahead_of_rear_axle: float = Field(0.5, ge=0.0, le=1.0, description="centre of mass position as a fraction of the wheelbase [-]")
    chassis_hits_plants: bool = Field(True, description="count chassis-plant overlaps as crop contacts (False = high-clearance frame)")
    steer_backlash_deg: float = Field(0.0, ge=0.0, le=10.0, description="play between the steering servo and the wheels (total width of the dead band) [deg]; 0 = rigid linkage")
    steer_offset_deg: float = Field(0.0, ge=-10.0, le=10.0, description="constant steering misalignment: wheel angle at a zero servo angle, + = left [deg]")
