"""Oracle perception: the pipeline run on the ground-truth mask (no network, no torch).

Optional faults, seeded: ``oracle_noise`` σ [m] shifts each boundary laterally (one offset per
side per frame, plus half that per point), ``oracle_dropout`` is the chance a frame reports
no path. For sweeps whose subject is planning, not segmentation.
"""

from __future__ import annotations

import numpy as np

from optnav.models.camera import CameraConfig

from optnav.perception.config import PerceptionConfig
from optnav.perception.runtime.pipeline import mask_255, N_CENTRE, MaskToPath, PerceptionResult, no_path


class OraclePerception:
    def __init__(self, camera: CameraConfig | None = None, cfg: PerceptionConfig | None = None, seed: int = 0):
        self.to_path = MaskToPath(camera, cfg)
        self.cfg = self.to_path.cfg
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        """Start the fault stream afresh from ``seed`` (one per episode)."""
        self.rng = np.random.default_rng(seed)

    def process_mask(self, mask: np.ndarray) -> PerceptionResult:
        """Camera-image ground-truth mask (H, W) bool → result."""
        m = np.asarray(mask)
        cam = self.to_path.model
        if m.shape != (cam.height, cam.width):
            raise ValueError(f"mask of shape {m.shape}: expected ({cam.height}, {cam.width}) (camera.height, camera.width)")
        # random draws happen every frame so the stream does not depend on dropout outcomes
        drop = self.rng.random() < self.cfg.oracle_dropout
        sigma = self.cfg.oracle_noise
        noise = (sigma * 0.5, self.rng.normal(0.0, sigma, 2), self.rng.normal(0.0, 1.0, (2, N_CENTRE)))
        bev = self.to_path.bev.warp(mask_255(m)) > 127
        if drop:
            return no_path("no path: oracle dropout", self.cfg.max_obstacles, mask=bev)
        return self.to_path(bev, lateral_noise=noise if sigma > 0 else None)

    def process(self, frame) -> PerceptionResult:
        """A :class:`CameraFrame` with its ground-truth mask → result."""
        if frame.mask is None:
            raise ValueError("oracle perception needs CameraFrame.mask (render the camera with ground truth)")
        return self.process_mask(frame.mask)
