"""Bird's-eye view of the ground ahead, with the homography computed from the camera model.

The view covers the robot-frame rectangle x ∈ [mount_x + x_min, mount_x + x_max],
y ∈ [-half_width, half_width] (x measured ahead of the camera foot). Its four corners are
projected into the image with :class:`CameraModel`; ``cv2.getPerspectiveTransform`` maps them
to the corners of the bird's-eye raster. Raster column grows to the robot's right (−y), raster
row grows toward the robot (−x): the image looks like the camera image seen from above.
"""

from __future__ import annotations

import functools

from dataclasses import dataclass, field

import cv2
import numpy as np

from optnav.models.camera import CameraModel
from optnav.perception.config import PerceptionConfig


@dataclass(frozen=True)
class BirdsEyeView:
    camera: CameraModel
    x_near: float  # robot-frame x of the bottom edge [m]
    x_far: float  # robot-frame x of the top edge [m]
    half_width: float  # [m]
    width: int  # [px]
    height: int  # [px]
    H: np.ndarray = field(init=False, repr=False)  # image → bird's-eye homography

    def __post_init__(self) -> None:
        corners = self.ground_corners()
        uv, inside = self.camera.project(corners)
        if not np.all(np.isfinite(uv)):
            raise ValueError("bird's-eye view: a corner of the ground rectangle is behind the camera")
        dst = np.array(
            [[-0.5, -0.5], [self.width - 0.5, -0.5], [self.width - 0.5, self.height - 0.5], [-0.5, self.height - 0.5]],
            dtype=np.float32,
        )
        H = cv2.getPerspectiveTransform(uv.astype(np.float32), dst)
        object.__setattr__(self, "H", H)

    @functools.cached_property
    def _H_inv(self) -> np.ndarray:
        """Bird's-eye → image homography (inverted once, not per call)."""
        return np.linalg.inv(self.H)

    @classmethod
    def from_config(cls, camera: CameraModel, cfg: PerceptionConfig) -> "BirdsEyeView":
        return cls(
            camera,
            camera.mount_x + cfg.bev_x_min,
            camera.mount_x + cfg.bev_x_max,
            cfg.bev_half_width,
            cfg.bev_width,
            cfg.bev_height,
        )

    def ground_corners(self) -> np.ndarray:
        """Robot-frame corners (far-left, far-right, near-right, near-left) matching raster TL, TR, BR, BL."""
        x0, x1, w = self.x_near, self.x_far, self.half_width
        return np.array([[x1, w], [x1, -w], [x0, -w], [x0, w]], dtype=float)

    @property
    def metres_per_px(self) -> tuple[float, float]:
        """(along x, along y) ground size of one raster pixel [m]."""
        return (self.x_far - self.x_near) / self.height, 2 * self.half_width / self.width

    def warp(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        """Camera image (at the model's resolution) → bird's-eye raster."""
        if image.shape[0] != self.camera.height or image.shape[1] != self.camera.width:
            raise ValueError(
                f"image is {image.shape[1]}x{image.shape[0]} px, the camera model expects "
                f"{self.camera.width}x{self.camera.height}"
            )
        flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.warpPerspective(image, self.H, (self.width, self.height), flags=flags, borderMode=cv2.BORDER_CONSTANT)

    def to_image(self, rc: np.ndarray) -> np.ndarray:
        """Bird's-eye pixels (..., 2) as (col, row) → camera-image pixels (u, v)."""
        pts = np.asarray(rc, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.perspectiveTransform(pts, self._H_inv)
        return out.reshape(np.shape(rc))

    def to_ground(self, rc: np.ndarray) -> np.ndarray:
        """Bird's-eye pixels (col, row) → robot-frame ground (x, y): back through the homography to
        the camera image, then ray–ground intersection with the camera model."""
        xy, _ = self.camera.unproject(self.to_image(rc))
        return xy

    @functools.cached_property
    def _G(self) -> np.ndarray:
        """Bird's-eye pixel → robot-frame ground homography (level chassis): the camera's ground
        homography inverted after the bird's-eye → image one."""
        return np.linalg.inv(self.camera.ground_homography()) @ self._H_inv

    def ground_of(self, rc: np.ndarray) -> np.ndarray:
        """:meth:`to_ground` as one homography (``cv2.perspectiveTransform``): the ray–ground
        intersection of a level camera is that plane-to-plane map, so the points agree to round-off
        (≈ 1e-15 m; ``tests/perception/test_perception_compiled.py``). For pixels whose rays meet the ground
        ahead, as every bird's-eye row does."""
        pts = np.asarray(rc, dtype=np.float64).reshape(-1, 1, 2)
        return cv2.perspectiveTransform(pts, self._G).reshape(np.shape(rc))

    def from_ground(self, xy: np.ndarray) -> np.ndarray:
        """Robot-frame ground (x, y) → bird's-eye (col, row) (linear by construction)."""
        xy = np.asarray(xy, dtype=float)
        dx, dy = self.metres_per_px
        col = (self.half_width - xy[..., 1]) / dy - 0.5
        row = (self.x_far - xy[..., 0]) / dx - 0.5
        return np.stack([col, row], axis=-1)
