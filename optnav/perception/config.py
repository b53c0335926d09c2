"""Configuration of the camera (ZED2 left sensor) and the visual path-perception pipeline."""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from optnav.config import Section


class CameraConfig(Section):
    """ZED2 left sensor as in the paper: 1280 × 720, FOV 110° × 70°, 1.5 m high, 25° from vertical.

    ``width``/``height`` are the rendered resolution (lower than the sensor for speed); the
    field of view, and so the geometry, is the same at every resolution.
    """

    sensor_width: int = Field(1280, ge=16, le=8192, description="native sensor width [px]")
    sensor_height: int = Field(720, ge=16, le=8192, description="native sensor height [px]")
    width: int = Field(320, ge=16, le=8192, description="rendered image width [px]")
    height: int = Field(180, ge=16, le=8192, description="rendered image height [px]")
    hfov_deg: float = Field(110.0, gt=10.0, lt=170.0, description="horizontal field of view [deg]")
    vfov_deg: float = Field(70.0, gt=10.0, lt=170.0, description="vertical field of view [deg]")
    mount_height: float = Field(1.5, gt=0.05, le=10.0, description="optical centre above ground [m]")
    tilt_deg: float = Field(25.0, ge=0.0, lt=80.0, description="optical axis angle from the vertical (down) [deg]")
    mount_x: float = Field(0.5, ge=-5.0, le=5.0, description="camera ahead of the rear-axle midpoint [m]")
    rate_hz: float = Field(10.0, gt=0.0, le=120.0, description="frame rate when a controller needs the camera [Hz]")

    @model_validator(mode="after")
    def _sees_ground(self) -> "CameraConfig":
        if self.tilt_deg + self.vfov_deg / 2 >= 89.0:
            raise ValueError(
                f"camera.tilt_deg + camera.vfov_deg/2 = {self.tilt_deg + self.vfov_deg / 2:.1f} deg: the image "
                "would contain the horizon; keep it below 89 deg"
            )
        return self

    @property
    def hfov(self) -> float:
        return math.radians(self.hfov_deg)

    @property
    def vfov(self) -> float:
        return math.radians(self.vfov_deg)

    @property
    def tilt(self) -> float:
        return math.radians(self.tilt_deg)


class PerceptionConfig(Section):
    """Mask → ground pipeline (bird's-eye view, Canny, 2nd-order boundaries, goal, obstacles)."""

    mode: str = Field("unet", pattern="^(unet|oracle)$", description="'unet' (network) or 'oracle' (ground-truth mask)")
    weights: str = Field("", description="U-Net checkpoint path ('' = the shipped synthetic checkpoint)")
    bev_x_min: float = Field(-0.1, ge=-2.0, le=5.0, description="bird's-eye view near edge, ahead of the camera foot [m]")
    bev_x_max: float = Field(2.46, gt=0.0, le=20.0, description="bird's-eye view far edge, ahead of the camera foot [m]")
    bev_half_width: float = Field(1.2, gt=0.1, le=10.0, description="bird's-eye view half width [m]")
    bev_width: int = Field(96, ge=16, le=2048, description="bird's-eye view width [px] (network input)")
    bev_height: int = Field(128, ge=16, le=2048, description="bird's-eye view height [px] (network input)")
    goal_distance: float = Field(2.0, gt=0.0, le=20.0, description="goal on the centreline this far ahead of the robot [m] (paper: 2.0)")
    n_obstacles: int = Field(16, ge=2, le=512, description="obstacle points sampled along each boundary")
    max_obstacles: int = Field(64, ge=2, le=2048, description="fixed size of the padded obstacle array")
    min_edge_pixels: int = Field(20, ge=3, le=100000, description="fewer edge pixels on a side → no path")
    min_path_width: float = Field(0.45, gt=0.0, le=10.0, description="narrower mean path → no path [m]")
    max_path_width: float = Field(1.6, gt=0.0, le=20.0, description="wider mean path → no path [m]")
    canny_low: int = Field(50, ge=0, le=255, description="Canny lower hysteresis threshold")
    canny_high: int = Field(150, ge=0, le=255, description="Canny upper hysteresis threshold")
    threshold: float = Field(0.5, gt=0.0, lt=1.0, description="path probability threshold")
    oracle_noise: float = Field(0.0, ge=0.0, le=1.0, description="oracle: lateral jitter of the mask boundaries [m]")
    oracle_dropout: float = Field(0.0, ge=0.0, le=1.0, description="oracle: probability a frame reports no path")

    @model_validator(mode="after")
    def _ranges(self) -> "PerceptionConfig":
        if self.bev_x_max <= self.bev_x_min:
            raise ValueError(f"perception.bev_x_max = {self.bev_x_max} must exceed bev_x_min = {self.bev_x_min}")
        if self.max_path_width <= self.min_path_width:
            raise ValueError("perception.max_path_width must exceed min_path_width")
        if 2 * self.n_obstacles > self.max_obstacles:
            raise ValueError(
                f"perception.max_obstacles = {self.max_obstacles} must hold 2 × n_obstacles = {2 * self.n_obstacles}"
            )
        if self.canny_low > self.canny_high:
            raise ValueError("perception.canny_low must not exceed canny_high")
        return self
