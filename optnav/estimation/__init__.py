"""State estimation: EKF fusion (local and global) and the GPS (navsat) transform."""

from optnav.estimation.config import EKFConfig, GPSFusion, IMUFusion, OdometryFusion, ProcessNoiseConfig
from optnav.estimation.ekf import EKF
from optnav.estimation.localizer import Localizer, LocalizerCounters
from optnav.estimation.navsat import NavSatTransform
from optnav.estimation.odometry import OdometryReading, WheelOdometry

__all__ = [
    "EKF",
    "EKFConfig",
    "GPSFusion",
    "IMUFusion",
    "Localizer",
    "LocalizerCounters",
    "NavSatTransform",
    "OdometryFusion",
    "OdometryReading",
    "ProcessNoiseConfig",
    "WheelOdometry",
]
