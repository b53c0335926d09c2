"""Mask → ground: the paper's visual pipeline from camera image to goal point and obstacles.

image ─► bird's-eye view (homography from the camera model) ─► U-Net mask ─► Canny ─►
left/right 2nd-order boundaries ─► ground coordinates (ray–ground intersection) ─►
centreline, goal 2.0 m ahead, boundary points as obstacles.

All outputs are in the robot frame (x forward, y left, origin at the rear-axle midpoint on
the ground). torch is imported only when a U-Net is used (oracle runs never import it).
"""

from __future__ import annotations

from collections.abc import Callable
import functools

import math
import time
from dataclasses import dataclass, field

import numpy as np

from optnav.perception.runtime.birdseye import BirdsEyeView
from optnav.perception.runtime.boundaries import Boundaries, fit_boundaries, polyfit2
from optnav.models.camera import CameraModel
from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig

OBSTACLE_PAD = 1.0e3  # padding rows of the fixed-size obstacle array sit this far away [m]
N_CENTRE = 32  # centreline samples


@dataclass(frozen=True)
class PerceptionResult:
    """What the local planner gets from one frame (robot frame, SI units)."""

    ok: bool
    reason: str  # why no path was found ('' when ok)
    goal_xy: np.ndarray  # (2,) centreline point goal_distance ahead (NaN when not ok)
    centerline: np.ndarray  # (K, 2) (empty when not ok)
    obstacles: np.ndarray  # (max_obstacles, 2), rows ≥ n_obstacles are OBSTACLE_PAD
    n_obstacles: int
    lateral_offset: float  # centreline's y at the robot origin [m], + = path centre to the left
    heading_error: float  # centreline direction at the robot origin [rad], + = path turns left
    width: float = math.nan  # mean path width [m]
    timings: dict[str, float] = field(default_factory=dict)  # per-stage [ms]
    mask: np.ndarray | None = None  # bird's-eye mask used (for plots / debugging)


def mask_255(mask: np.ndarray) -> np.ndarray:
    """A boolean mask as uint8 0 / 255 (what the bird's-eye warp interpolates): ``astype(uint8) * 255``
    in one pass, the bool bytes read as uint8 (the same values)."""
    m = np.asarray(mask)
    return (m.view(np.uint8) if m.dtype == bool else m.astype(np.uint8)) * np.uint8(255)


def no_path(reason: str, max_obstacles: int, timings: dict | None = None, mask: np.ndarray | None = None) -> PerceptionResult:
    return PerceptionResult(
        ok=False, reason=reason, goal_xy=np.full(2, np.nan), centerline=np.zeros((0, 2)),
        obstacles=np.full((max_obstacles, 2), OBSTACLE_PAD), n_obstacles=0,
        lateral_offset=math.nan, heading_error=math.nan, timings=timings or {}, mask=mask,
    )


class MaskToPath:
    """Bird's-eye mask → :class:`PerceptionResult` (the part shared by the U-Net and oracle modes)."""

    def __init__(self, camera: CameraConfig | None = None, cfg: PerceptionConfig | None = None):
        self.camera_cfg = camera or CameraConfig()
        self.cfg = cfg or PerceptionConfig()
        self.model = CameraModel.from_config(self.camera_cfg)
        self.bev = BirdsEyeView.from_config(self.model, self.cfg)

    def __call__(self, bev_mask: np.ndarray, timings: dict | None = None,
                 lateral_noise: tuple[float, np.ndarray, np.ndarray] | None = None) -> PerceptionResult:
        cfg = self.cfg
        timings = dict(timings or {})
        m = np.asarray(bev_mask)
        if m.shape != (self.bev.height, self.bev.width):
            raise ValueError(f"bird's-eye mask of shape {m.shape}: expected ({self.bev.height}, {self.bev.width})")
        t0 = time.perf_counter()
        compiled = cfg.fit_backend == "compiled"
        b: Boundaries = fit_boundaries(m, cfg.canny_low, cfg.canny_high, cfg.min_edge_pixels, min_width_ratio=0.5, compiled=compiled)
        timings["edges_fit_ms"] = (time.perf_counter() - t0) * 1e3
        if not b.ok:
            return no_path(b.reason, cfg.max_obstacles, timings, m)
        t0 = time.perf_counter()
        rows = np.linspace(b.row_range[0], b.row_range[1], N_CENTRE)
        cl, cr = b.cols(rows)
        px = np.empty((2 * N_CENTRE, 2))
        px[:N_CENTRE, 0], px[N_CENTRE:, 0], px[:N_CENTRE, 1], px[N_CENTRE:, 1] = cl, cr, rows, rows
        both = self.bev.ground_of(px) if compiled else self.bev.to_ground(px)  # one pass, point by point
        left, right = both[:N_CENTRE], both[N_CENTRE:]
        if lateral_noise is not None:  # oracle: (σ per point, per-side offsets (2,), unit normals (2, K))
            sigma, side, pts = lateral_noise
            left[:, 1] += side[0] + sigma * pts[0]
            right[:, 1] += side[1] + sigma * pts[1]
        width = float(np.mean(np.linalg.norm(left - right, axis=1)))
        timings["mapping_ms"] = (time.perf_counter() - t0) * 1e3
        if not (cfg.min_path_width <= width <= cfg.max_path_width):
            return no_path(
                f"no path: implausible width {width:.2f} m (allowed {cfg.min_path_width}–{cfg.max_path_width} m)",
                cfg.max_obstacles, timings, m,
            )
        centre = 0.5 * (left + right)
        fit: Callable[[np.ndarray, np.ndarray], np.ndarray] = polyfit2
        if compiled:
            from optnav.perception.runtime.boundary_kernels import polyfit2 as compiled_fit
            fit = compiled_fit
        c = fit(centre[:, 0], centre[:, 1])  # np.polyfit(…, 2), bit for bit
        c0, c1, c2 = (float(a) for a in c)
        # np.polyval's Horner steps on floats (the same operations): at 0 the value is c₂, the slope c₁
        offset = (0.0 * c0 + c1) * 0.0 + c2
        heading = math.atan(2.0 * c0 * 0.0 + c1)
        g = cfg.goal_distance
        goal = np.array([g, (c0 * g + c1) * g + c2])
        k = cfg.n_obstacles
        idx = np.linspace(0, N_CENTRE - 1, k).round().astype(int)
        obs = np.full((cfg.max_obstacles, 2), OBSTACLE_PAD)
        obs[:k] = left[idx]
        obs[k : 2 * k] = right[idx]
        return PerceptionResult(True, "", goal, centre, obs, 2 * k, offset, heading, width, timings, m)


@functools.lru_cache(maxsize=8)
def cached_segmenter(weights: str, threads: int | None = None, backend: str = "opencv"):
    """The process's one U-Net segmenter per checkpoint and backend (``perception.backend``:
    ``opencv``, :class:`~optnav.perception.runtime.opencv_segmenter.OpenCVSegmenter` on cv2.dnn; ``onnx``
    (ONNX Runtime), ``torch`` or ``auto``, :class:`~optnav.perception.network.unet.Segmenter`): sweep
    workers and repeated episodes reuse the loaded model (torch is imported only here)."""
    if backend == "opencv":
        from optnav.perception.runtime.opencv_segmenter import OpenCVSegmenter

        return OpenCVSegmenter(weights, threads)
    from optnav.perception.network.unet import Segmenter

    return Segmenter(weights, threads, backend)


class PathPerception:
    """Camera image → :class:`PerceptionResult` with the U-Net (paper pipeline)."""

    def __init__(self, camera: CameraConfig | None = None, cfg: PerceptionConfig | None = None, weights: str | None = None,
                 threads: int | None = 1, backend: str | None = None):
        self.to_path = MaskToPath(camera, cfg)
        cfg = self.to_path.cfg
        if weights is None:
            from optnav.perception.config import DEFAULT_WEIGHTS

            weights = cfg.weights or str(DEFAULT_WEIGHTS["synthetic"])
        self.segmenter_weights = str(weights)
        self.segmenter = cached_segmenter(self.segmenter_weights, threads, backend or cfg.backend)  # loaded once per process
        bev = self.to_path.bev
        if self.segmenter.input_size and tuple(self.segmenter.input_size) != (bev.width, bev.height):
            raise ValueError(
                f"weights '{weights}' expect {self.segmenter.input_size[0]}x{self.segmenter.input_size[1]} input; "
                f"perception.bev_width x bev_height is {bev.width}x{bev.height}"
            )
        if self.segmenter.view != "birdseye":
            raise ValueError(f"weights '{weights}' were trained on '{self.segmenter.view}' images, not bird's-eye views")

    def process(self, image: np.ndarray) -> PerceptionResult:
        a = np.asarray(image)
        cam = self.to_path.model
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"camera image of shape {a.shape}, dtype {a.dtype}: expected (H, W, 3) uint8 RGB")
        if a.shape[:2] != (cam.height, cam.width):
            raise ValueError(f"camera image is {a.shape[1]}x{a.shape[0]} px; camera.width x height is {cam.width}x{cam.height}")
        t0 = time.perf_counter()
        bev = self.to_path.bev.warp(a)
        t1 = time.perf_counter()
        prob = self.segmenter.predict(bev)
        t2 = time.perf_counter()
        mask = prob > self.to_path.cfg.threshold
        return self.to_path(mask, {"warp_ms": (t1 - t0) * 1e3, "unet_ms": (t2 - t1) * 1e3})
