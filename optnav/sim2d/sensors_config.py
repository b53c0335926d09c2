"""Configuration of the simulated sensors: RTK-GPS, two IMUs, rear-wheel encoders."""

from __future__ import annotations

from pydantic import Field, model_validator

from optnav.config import Section


class Outage(Section):
    """A window with no GPS fix [s of simulated time]."""

    start: float = Field(ge=0.0)
    duration: float = Field(gt=0.0)


class GPSConfig(Section):
    rate_hz: float = Field(10.0, gt=0.0, le=100.0, description="fix rate [Hz]")
    sigma_fix: float = Field(0.015, ge=0.0, le=10.0, description="noise std per horizontal axis (east, north) with RTK fix [m]")
    sigma_float: float = Field(0.25, ge=0.0, le=50.0, description="noise std per horizontal axis with RTK float [m]")
    float_probability: float = Field(0.02, ge=0.0, le=1.0, description="chance per second of dropping to float")
    float_duration: float = Field(3.0, ge=0.0, le=600.0, description="mean float episode length [s]")
    multipath_rate: float = Field(0.0, ge=0.0, le=10.0, description="multipath jumps per minute")
    multipath_magnitude: float = Field(2.0, ge=0.0, le=100.0, description="jump size [m]")
    multipath_duration: float = Field(1.0, ge=0.0, le=60.0, description="jump length [s]")
    outages: tuple[Outage, ...] = Field((), description="scheduled outages")
    antenna_x: float = Field(0.0, ge=-5.0, le=5.0, description="antenna ahead of the rear axle [m]")
    nan_probability: float = Field(0.0, ge=0.0, le=1.0, description="chance that a fix is reported as NaN (receiver glitch; consumers must drop it)")
    correlated_sigma: float = Field(0.0, ge=0.0, le=10.0, description="std per axis of the slowly wandering (first-order Gauss-Markov) error added to every fix [m]; 0 = off")
    correlated_tau: float = Field(60.0, gt=0.0, le=86400.0, description="correlation time of the wandering error [s]")


class IMUConfig(Section):
    gyro_sigma: float = Field(0.005, ge=0.0, le=10.0, description="gyro white noise std [rad/s]")
    gyro_bias_sigma: float = Field(0.002, ge=0.0, le=10.0, description="std of the constant gyro bias [rad/s]")
    accel_sigma: float = Field(0.05, ge=0.0, le=100.0, description="accelerometer noise std [m/s^2]")
    accel_bias_sigma: float = Field(0.02, ge=0.0, le=100.0, description="accelerometer bias std [m/s^2]")
    heading_sigma_deg: float = Field(2.0, ge=0.0, le=180.0, description="compass heading noise std [deg]")
    heading_bias_deg: float = Field(0.0, ge=-180.0, le=180.0, description="compass heading offset [deg]")
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="output rate [Hz]")
    tilt_gravity: bool = Field(False, description="accelerometer also feels gravity through chassis roll/pitch")


class EncoderConfig(Section):
    ticks_per_rev: int = Field(2048, ge=1, le=1_000_000, description="quadrature counts per wheel revolution")
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="output rate [Hz]")


class SensorsConfig(Section):
    gps: GPSConfig = GPSConfig()
    imu1: IMUConfig = IMUConfig()
    imu2: IMUConfig = IMUConfig(gyro_sigma=0.008, heading_sigma_deg=3.0)
    imu2_enabled: bool = True
    encoders: EncoderConfig = EncoderConfig()
