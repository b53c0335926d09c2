"""EKF configuration, per sensor and per state variable (in the spirit of robot_localization).

Scenario key: ``[ekf]`` with sub-sections ``process_noise``, ``odometry``, ``imu1``, ``imu2``
and ``gps``. Standard deviations are given (not variances); angles in degrees at the edge.
Gates are Mahalanobis distances (robot_localization's ``*_rejection_threshold``): a
measurement whose innovation lies more than ``gate`` standard deviations away is rejected.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from optnav.config import Section


class ProcessNoiseConfig(Section):
    """Random-walk strength of each state: std added per √s of prediction."""

    x: float = Field(0.02, ge=0.0, le=100.0, description="[m/√s]")
    y: float = Field(0.02, ge=0.0, le=100.0, description="[m/√s]")
    yaw_deg: float = Field(0.5, ge=0.0, le=360.0, description="[deg/√s]")
    v: float = Field(0.5, ge=0.0, le=100.0, description="forward speed [m/s/√s]")
    yaw_rate: float = Field(0.5, ge=0.0, le=100.0, description="[rad/s/√s]")
    accel: float = Field(1.0, ge=0.0, le=100.0, description="forward acceleration [m/s²/√s]")


class OdometryFusion(Section):
    """Wheel odometry (rear encoders → v, ω): which variables are fused and how much trusted."""

    enabled: bool = True
    fuse_speed: bool = True
    fuse_yaw_rate: bool = True
    speed_sigma: float = Field(0.03, gt=0.0, le=10.0, description="[m/s]")
    yaw_rate_sigma: float = Field(0.06, gt=0.0, le=10.0, description="[rad/s]")
    gate: float = Field(math.inf, gt=0.0, description="Mahalanobis rejection threshold [σ]")


class IMUFusion(Section):
    enabled: bool = True
    fuse_yaw_rate: bool = True
    fuse_heading: bool = True
    fuse_accel: bool = False
    yaw_rate_sigma: float = Field(0.01, gt=0.0, le=10.0, description="gyro z [rad/s]")
    heading_sigma_deg: float = Field(3.0, gt=0.0, le=180.0, description="compass heading [deg]")
    accel_sigma: float = Field(0.3, gt=0.0, le=100.0, description="forward accelerometer [m/s²]")
    gate: float = Field(6.0, gt=0.0, description="Mahalanobis rejection threshold [σ]")

    @property
    def heading_sigma(self) -> float:
        return math.radians(self.heading_sigma_deg)


class GPSFusion(Section):
    enabled: bool = True
    use_reported_sigma: bool = Field(True, description="use each fix's reported std (RTK fix vs float)")
    sigma: float = Field(0.02, gt=0.0, le=100.0, description="position std when not using the reported one [m]")
    sigma_floor: float = Field(0.01, gt=0.0, le=100.0, description="lower bound on the position std [m]")
    sigma_scale: float = Field(1.0, gt=0.0, le=100.0, description="multiplies the std")
    gate: float = Field(5.0, gt=0.0, description="Mahalanobis rejection threshold [σ] (a 2 m jump on RTK is ~80 σ)")
    gate_reset_after: float = Field(
        3.0, gt=0.0, le=600.0, description="after this long of consecutive rejected fixes, accept the next one and re-anchor [s]"
    )
    fix_qualities: tuple[int, ...] = Field(
        (1, 2, 4),
        description="NMEA fix qualities fused (1 single, 2 DGPS, 4 RTK fixed); others (0 none, 5 RTK float) are "
        "dropped like an outage, since a float episode's offset is not white noise",
    )
    lever_arm_compensation: bool = Field(
        False,
        description="antenna lever arm and tilt: the fix is of the mast top at body (antenna_x, 0, vehicle.antenna_z), "
        "tilted by the IMUs' roll and pitch (so a steady roll phi no longer moves the estimate h sin phi sideways); "
        "off: the paper's navsat set-up, antenna on the ground plane (robot_localization's navsat_transform has no tilt)",
    )
    latency_compensation: float = Field(
        0.0, ge=0.0, le=2.0,
        description="fix age at delivery [s] (the receiver's datasheet latency): each fix is propagated forward by its age "
        "with the local (odometry) filter's motion over that time before it is fused; 0 = off (the paper's set-up)",
    )
    bias_state: bool = Field(
        False,
        description="carry the fixes' slowly wandering error (RTK: residual atmosphere, multipath, base position) as two "
        "states of the global EKF, a Gauss-Markov error of std bias_sigma and correlation time bias_tau (Groves 2013, "
        "§14.2.7); the camera's row measurement (hybrid.row_measurement) makes it observable across the rows. Off: "
        "the paper's EKF, which takes each fix's error as white and so gates out a camera that disagrees with a drifted fix",
    )
    bias_sigma: float = Field(0.03, gt=0.0, le=10.0, description="std of that error [m] (RTK datasheets and logs: 1-3 cm wandering over minutes)")
    bias_tau: float = Field(120.0, gt=0.0, le=1e5, description="its correlation time [s]")
    bias_float_sigma: float = Field(
        0.25, ge=0.0, le=50.0,
        description="with bias_state, while the receiver reports RTK float (quality 5, when fused): the error wanders as a "
        "Gauss-Markov offset of this std [m] (the float solution's, from the datasheet) and bias_float_tau, so the fixes "
        "move the error state, not the position, which odometry carries; 0 = as with a fix")
    bias_float_tau: float = Field(30.0, gt=0.0, le=1e5, description="correlation time of the float solution's offset [s]")


class HeadingBiasConfig(Section):
    """Online compass-bias state b in the global EKF, observed by GPS course over ground while the robot
    drives straight (GNSS-aided heading: Groves 2013, §16.2). Off: the paper's EKF, which suffers an
    unconfigured declination or hard-iron offset."""

    enabled: bool = False
    initial_sigma_deg: float = Field(10.0, gt=0.0, le=180.0, description="prior std of b [deg] (declination up to ~10 deg in the US)")
    random_walk_deg: float = Field(0.01, ge=0.0, le=10.0, description="random walk of b [deg/√s] (lets heading-dependent deviation be tracked slowly)")
    course_baseline: float = Field(1.0, gt=0.05, le=100.0, description="distance between the two fixes that give one course measurement [m]")
    course_min_speed: float = Field(0.2, ge=0.0, le=10.0, description="course only while the estimated speed exceeds this [m/s]")
    course_max_yaw_rate: float = Field(0.05, gt=0.0, le=10.0, description="course only while |yaw rate| stayed below this since the last one [rad/s]")
    course_sigma_floor_deg: float = Field(0.3, gt=0.0, le=90.0, description="lower bound on one course measurement's std [deg]")
    course_gate: float = Field(5.0, gt=0.0, description="Mahalanobis rejection threshold of a course measurement [σ]")
    deviation_deg: float = Field(
        0.0, ge=0.0, le=45.0,
        description="the compass's heading-dependent deviation (one-cycle hard-iron term, B sin psi + C cos psi) up to this "
        "amplitude [deg]: b is let wander with the heading, variance (2 dev)^2 / pi per radian turned, so a 180-deg headland "
        "turn may move it by 2 dev and GPS course and the camera's row heading re-learn it after the turn instead of being "
        "gated out; 0 = b wanders with time only (random_walk_deg)")


class EKFConfig(Section):
    """Two-stage EKF: local (odometry + IMUs) and global (+ GPS), robot_localization style."""

    process_noise: ProcessNoiseConfig = ProcessNoiseConfig()
    odometry: OdometryFusion = OdometryFusion()
    imu1: IMUFusion = IMUFusion(yaw_rate_sigma=0.01, heading_sigma_deg=3.0)
    imu2: IMUFusion = IMUFusion(yaw_rate_sigma=0.015, heading_sigma_deg=4.0)
    gps: GPSFusion = GPSFusion()
    heading_bias: HeadingBiasConfig = HeadingBiasConfig()
    init_time: float = Field(1.0, ge=0.0, le=60.0, description="standstill at start to average the compass heading [s]")
    initial_sigma_xy: float = Field(0.05, gt=0.0, le=1e4, description="[m]")
    initial_sigma_yaw_deg: float = Field(3.0, gt=0.0, le=180.0, description="[deg]")
    initial_sigma_v: float = Field(0.05, gt=0.0, le=100.0, description="[m/s]")
    backend: Literal["numba", "numpy"] = Field(
        "numba",
        description="the 20 Hz predict/update path and the recorded-path projection: 'numba' (compiled kernels, "
        "optnav.estimation.kernels) or 'numpy' (the reference EKF and Path.project, the tests' oracle; same "
        "equations, equal to round-off)",
    )
