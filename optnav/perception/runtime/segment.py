"""Segment whole images with a U-Net checkpoint: the path mask at the image's own resolution, and an overlay.

What ``optnav perception segment`` runs, through the same parts as the robot:

- a perspective-image checkpoint (``view = "image"``, e.g. the shipped ``unet_crdld.pt``):
  the image resized to the network input (OpenCV, area), :meth:`Segmenter.predict`, the
  probability resized back (bilinear) and thresholded — any image size; a checkpoint whose
  path comes from its row-line output (``path_from``) gives the band derived from its predicted
  lines where they give one (:mod:`optnav.perception.runtime.row_lines`, as ``perception eval`` scores it);
  the centre lane of that mask (:func:`optnav.perception.runtime.lane.lane_from_mask`, the measure
  ``perception eval`` reports: heading of the lower-half mid-line, offset at the bottom row),
  measured in the image's own pixels;
- a bird's-eye checkpoint (``view = "birdseye"``, the shipped synthetic ``unet_small.pt``):
  the paper's pipeline :class:`~optnav.perception.runtime.pipeline.PathPerception` (bird's-eye warp →
  U-Net → boundaries → centreline and goal, robot frame), and the bird's-eye mask warped back
  into the camera image with the same homography — camera images of ``camera.width × height``.

Images are RGB ``uint8`` (H, W, 3); masks ``bool`` (H, W).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from optnav.files import atomic_path
from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig
from optnav.perception.network.datasets import read_image
from optnav.perception.runtime.lane import Lane, lane_from_mask, lane_line
from optnav.perception.runtime.pipeline import PathPerception, PerceptionResult, cached_segmenter
from optnav.perception.runtime.row_lines import ROWS, path_from_row_prob

OVERLAY_RGB = (0, 114, 178)  # the figures' first colour (Okabe–Ito blue, optnav.figures.style.PALETTE)
log = logging.getLogger(__name__)

CENTRE_RGB = (230, 159, 0)  # Okabe–Ito orange: the fitted centreline and goal (bird's-eye pipeline)
OVERLAY_ALPHA = 0.45


@dataclass(frozen=True)
class Segmentation:
    """One image's result: ``mask`` (H, W) bool at the image's resolution; ``path`` the pipeline's
    :class:`PerceptionResult` for bird's-eye checkpoints (None for image-view ones); ``lane`` the
    mask's centre lane for image-view ones (None where the mask gives no two boundaries)."""

    mask: np.ndarray
    path: PerceptionResult | None = None
    centre_uv: np.ndarray | None = None  # (K, 2) image pixels: the fitted centreline, or the lane's line
    lane: Lane | None = None


class ImageSegmenter:
    """A checkpoint (loaded once per process) applied to images of any size (image view) or to
    camera images (bird's-eye view: ``camera`` and ``perception`` configure the pipeline)."""

    def __init__(self, weights: str | Path, camera: CameraConfig | None = None, perception: PerceptionConfig | None = None):
        self.weights = str(weights)
        self.net = cached_segmenter(self.weights, 1)  # the pipeline's own cache entry: loaded once
        self.view = self.net.view
        self.threshold = (perception or PerceptionConfig()).threshold
        self.pipeline = PathPerception(camera, perception, weights=self.weights) if self.view == "birdseye" else None

    def __call__(self, image: np.ndarray) -> Segmentation:
        a = np.asarray(image)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"image of shape {a.shape}, dtype {a.dtype}: expected (H, W, 3) uint8 RGB")
        if self.pipeline is None:
            w, h = self.net.input_size if self.net.input_size[0] else (a.shape[1], a.shape[0])
            rows = self.net.path_from == "row lines"
            out = self.net.predict(cv2.resize(a, (w, h), interpolation=cv2.INTER_AREA), None if rows else 0)
            prob = out[0] if rows else out
            if rows:
                derived = path_from_row_prob(out[ROWS], self.threshold)[0]
                if derived is not None:
                    prob = derived.astype(np.float32)
            mask = cv2.resize(prob, (a.shape[1], a.shape[0]), interpolation=cv2.INTER_LINEAR) > self.threshold
            lane = lane_from_mask(mask)
            return Segmentation(mask, None, None if lane is None else lane_line(lane, *mask.shape), lane)
        cam = self.pipeline.to_path.model
        if a.shape[:2] != (cam.height, cam.width):
            raise ValueError(
                f"image is {a.shape[1]}x{a.shape[0]} px; the bird's-eye checkpoint '{self.weights}' needs camera images of "
                f"camera.width x height = {cam.width}x{cam.height} (or use a perspective-image checkpoint, e.g. --dataset crdld)"
            )
        res = self.pipeline.process(a)
        bev = self.pipeline.to_path.bev
        back = cv2.warpPerspective(
            res.mask.astype(np.uint8), bev.H, (cam.width, cam.height), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
        )
        centre = None
        if res.ok:
            uv, valid = cam.project(res.centerline)
            centre = uv[valid]
        return Segmentation(back > 0, res, centre)


def overlay(image: np.ndarray, seg: Segmentation) -> np.ndarray:
    """``image`` (RGB) with the path mask tinted and outlined, and the fitted centreline where there is one."""
    out = image.copy()
    m = seg.mask.astype(bool)
    tint = np.empty_like(out)
    tint[:] = OVERLAY_RGB
    blended = cv2.addWeighted(out, 1.0 - OVERLAY_ALPHA, tint, OVERLAY_ALPHA, 0.0)
    out[m] = blended[m]
    contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    thick = max(1, round(min(out.shape[:2]) / 240))
    cv2.drawContours(out, contours, -1, OVERLAY_RGB, thick, lineType=cv2.LINE_AA)
    if seg.centre_uv is not None and len(seg.centre_uv) >= 2:
        pts = np.round(seg.centre_uv).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, CENTRE_RGB, 2 * thick, lineType=cv2.LINE_AA)
    return out


def _lane_row(result: Segmentation) -> tuple[dict[str, Any], str]:
    """The row's fit columns and the log line's lane text: the bird's-eye pipeline's fit (robot
    frame), else the image's centre lane (perspective pixels; ``perception eval``'s measure)."""
    if result.path is not None:
        p = result.path
        return dict(path_found=bool(p.ok), reason=p.reason, lateral_offset_m=p.lateral_offset,
                    heading_error_deg=float(np.degrees(p.heading_error)), path_width_m=p.width), ""
    ln = result.lane
    row = dict(path_found=ln is not None, lane_heading_deg=None if ln is None else ln.heading_deg,
               lane_offset_frac=None if ln is None else ln.offset_frac)
    return row, "; no lane (no two boundaries)" if ln is None else f"; lane {ln.heading_deg:+.1f} deg, offset {ln.offset_frac:+.3f} of the width"


def segment_files(seg: ImageSegmenter, images: list[Path], out: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """Each readable image's mask (0/255 PNG) and overlay into ``out`` (made if missing), each PNG
    written atomically: the rows of ``segment.json`` (``ms``: the segmentation's wall time) and the
    images skipped as unreadable, "PATH (why)". A ValueError names the image it came from."""
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    skipped: list[str] = []
    for path in images:
        bgr, why = read_image(path, cv2.IMREAD_COLOR)
        if bgr is None:
            skipped.append(f"{path} ({why})")
            continue
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        t0 = time.perf_counter()
        try:
            result = seg(rgb)
        except ValueError as exc:
            raise ValueError(f"'{path}': {exc}") from None
        ms = (time.perf_counter() - t0) * 1e3
        files = {"mask": out / f"{path.stem}_mask.png", "overlay": out / f"{path.stem}_overlay.png"}
        pictures = {"mask": result.mask.astype(np.uint8) * 255, "overlay": cv2.cvtColor(overlay(rgb, result), cv2.COLOR_RGB2BGR)}
        for key, f in files.items():
            _, buf = cv2.imencode(".png", pictures[key])
            with atomic_path(f) as tmp:
                tmp.write_bytes(buf.tobytes())
        row: dict[str, Any] = {"image": str(path), "mask": files["mask"].name, "overlay": files["overlay"].name,
               "width_px": int(rgb.shape[1]), "height_px": int(rgb.shape[0]),
               "path_fraction": float(result.mask.mean()), "ms": ms}
        fit, lane = _lane_row(result)
        row.update(fit)
        rows.append(row)
        log.info(f"{path}: path {100 * row['path_fraction']:.1f} % of the image{lane} → {files['mask'].name}, {files['overlay'].name}")
    return rows, skipped
