"""The path from predicted crop-row lines: the labels' own derivation applied to the network's row-line output.

A CRDLD checkpoint trained with ``--row-lines`` (:class:`optnav.perception.network.unet.UNet` with two
outputs) predicts, beside the path, what the CRDLD labels draw: the crop-row centre lines. The
path is then derived from the predicted lines exactly as the label masks are derived from the
labelled ones (:func:`optnav.perception.network.datasets.path_mask_from_row_lines`: trace each line,
fit it, extend it to the bottom, fill the band between the two lines either side of the bottom
centre). Which band holds the bottom centre is thereby decided by where the fitted lines cross
the bottom row, as for the labels — not left to the path output, which must guess the side
when a row line runs under the camera (README, "Where the `val/` gap comes from").

The row-line probability is up-sampled (bilinear, an integer factor) to about ``TRACE_SIZE``
px before it is thresholded and traced, so the tracer's tolerances [px] mean what they mean on
the labels (512-px images; at the 128-px network input a label line is 2 px wide) and the
lines are placed to sub-pixel precision of the input. Pieces of one line broken by a gap are
joined first (:func:`optnav.perception.network.datasets.join_collinear`), and pieces shorter than
``MIN_LINE_EXTENT`` of the height are dropped (weed blobs). Where no band can be derived (fewer
than two lines, none on one side of the bottom centre), the path output is used instead.

Whether a checkpoint's path comes from its lines at all or from its path output is decided by
its model selection on the held-out ``train/`` blocks (:func:`optnav.perception.network.train.selection_scores`;
``path_from`` in the checkpoint's metadata), never by ``val/``.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from optnav.perception.network.datasets import crdld_lane, path_mask_from_row_lines
from optnav.perception.runtime.lane import Lane, lane_from_mask

ROWS = 1  # the row-line output channel of a two-output checkpoint (channel 0: the path)
TRACE_SIZE = 512  # px: the labels' size, which the tracer's tolerances were set on (a 128-px input is traced 4x up-sampled)
MIN_LINE_EXTENT = 0.1  # a predicted line spans at least this share of the image height (weed blobs do not)
JOIN_GAP, JOIN_TOL = 0.3, 0.015  # pieces of one predicted line are joined across gaps ≤ 0.3 of the height, ≤ 1.5 % of the width off
ROW_LINE_WIDTH = 0.025  # the row-line target's width [fraction of the input width]: 3 px at 128, the labels' 6-8 px at 512 widened


class PathEstimate(NamedTuple):
    """One image's path: ``mask`` (H, W) bool at the network input, its centre ``lane``
    (:mod:`optnav.perception.runtime.lane`; None: no path found), and ``source``: ``"row lines"``
    (derived from the predicted lines), ``"path output"`` (the path channel's mask) or ``"none"``
    (the path channel's mask, in which no lane was found)."""

    mask: np.ndarray
    lane: Lane | None
    source: str


def trace_scale(height: int, width: int) -> int:
    """The integer up-sampling that brings an input's larger side nearest to :data:`TRACE_SIZE`."""
    return max(1, round(TRACE_SIZE / max(height, width)))


def path_from_row_prob(prob: np.ndarray, threshold: float = 0.5, scale: int | None = None) -> tuple[np.ndarray | None, dict]:
    """The path mask (H, W) bool derived from a row-line probability map (H, W), or (None, info
    with ``reason``). ``info`` is :func:`path_mask_from_row_lines`'s at ``scale`` × the input
    (default :func:`trace_scale`; ``height`` and ``width`` added), so
    :func:`optnav.perception.network.datasets.crdld_lane` reads it."""
    H, W = prob.shape
    scale = trace_scale(H, W) if scale is None else int(scale)
    if scale < 1:
        raise ValueError(f"row-line trace scale = {scale}: must be ≥ 1")
    up = cv2.resize(np.asarray(prob, np.float32), (W * scale, H * scale), interpolation=cv2.INTER_LINEAR) > threshold
    mask, info = path_mask_from_row_lines(up, min_points=max(12, int(MIN_LINE_EXTENT * H * scale)),
                                          join=(JOIN_GAP * H * scale, JOIN_TOL))
    if mask is None:
        return None, info
    info.update(height=H * scale, width=W * scale)
    return cv2.resize(mask.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST) > 0, info


def path_estimates(path_prob: np.ndarray, rows_prob: np.ndarray | None, threshold: float = 0.5) -> list[PathEstimate]:
    """Per image (``path_prob``, ``rows_prob``: (N, H, W) probabilities; ``rows_prob`` None for a
    path-only checkpoint): the path from the predicted row lines where they give one, else from
    the path output (its boundaries by :func:`optnav.perception.runtime.lane.lane_from_mask`)."""
    out = []
    for k, p in enumerate(path_prob):
        if rows_prob is not None:
            mask, info = path_from_row_prob(rows_prob[k], threshold)
            if mask is not None:
                out.append(PathEstimate(mask, crdld_lane(info, info["height"], info["width"]), "row lines"))
                continue
        m = p > threshold
        lane = lane_from_mask(m)
        out.append(PathEstimate(m, lane, "path output" if lane is not None else "none"))
    return out


def predict_paths(seg, images: np.ndarray, batch: int = 32) -> list[PathEstimate]:
    """:func:`path_estimates` of a segmenter (:class:`optnav.perception.network.unet.Segmenter` or its
    OpenCV twin) on (N, H, W, 3) uint8 images, one network pass per batch, from its row lines
    where its model selection chose them (``seg.path_from``)."""
    use = seg.path_from == "row lines"
    prob = np.concatenate([seg.predict(images[i : i + batch], None if use else 0) for i in range(0, len(images), batch)])
    return path_estimates(prob[:, 0], prob[:, ROWS]) if use else path_estimates(prob, None)
