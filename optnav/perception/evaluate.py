"""Evaluation of a checkpoint: Table-1 metrics on synthetic sets, and on CRDLD real images
with the centre-lane heading / offset errors against the labelled row lines."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from optnav.perception.boundaries import fit_boundaries
from optnav.perception.metrics import confusion, scores, timing


def _timed_predict(seg, images: np.ndarray, time_images: int = 50) -> tuple[np.ndarray, float]:
    import time

    prob = np.concatenate([seg.predict(images[i : i + 32]) for i in range(0, len(images), 32)])
    k = min(time_images, len(images))
    seg.predict(images[0])
    t0 = time.perf_counter()
    for i in range(k):
        seg.predict(images[i])
    return prob, (time.perf_counter() - t0) / k * 1e3


def evaluate_synthetic(root: Path, weights: Path, limit: int | None = None) -> dict:
    """Metrics on the bird's-eye (or image) view the checkpoint was trained on."""
    from optnav.perception.datasets import load_synthetic
    from optnav.perception.unet import Segmenter

    seg = Segmenter(weights)
    data = load_synthetic(root, view=seg.view)
    if limit:
        data.images, data.masks = data.images[:limit], data.masks[:limit]
    if (data.images.shape[2], data.images.shape[1]) != tuple(seg.input_size):
        raise ValueError(f"dataset images are {data.images.shape[2]}x{data.images.shape[1]}, the weights expect "
                         f"{seg.input_size[0]}x{seg.input_size[1]}")
    prob, ms = _timed_predict(seg, data.images)
    res = scores(confusion(prob > 0.5, data.masks))
    res.update(timing(ms))
    res["images"] = int(len(data.images))
    res["no_path_frames"] = int(sum(not fit_boundaries(p > 0.5).ok for p in prob))
    return res


def centre_lane(mask: np.ndarray) -> tuple[float, float] | None:
    """(heading [deg] from the image vertical, + = leans right going up; bottom offset [fraction of
    width]) of the mid-line between the fitted path boundaries of a perspective mask, or None."""
    b = fit_boundaries(mask)
    if not b.ok:
        return None
    H, W = mask.shape
    mid = 0.5 * (b.left + b.right)
    y = H - 1
    slope = np.polyval(np.polyder(mid), y)
    return math.degrees(math.atan(-slope)), (np.polyval(mid, y) - (W - 1) / 2) / W


def evaluate_crdld(split_dir: Path, weights: Path, limit: int | None = None) -> dict:
    """Metrics on masks derived from the labelled row lines (see datasets.path_mask_from_row_lines)."""
    from optnav.perception.datasets import crdld_centreline, load_crdld
    from optnav.perception.unet import Segmenter

    seg = Segmenter(weights)
    if seg.view != "image":
        raise ValueError(f"weights '{weights}' were trained on bird's-eye views; CRDLD needs a perspective-image checkpoint")
    data, infos = load_crdld(split_dir, size=tuple(seg.input_size), limit=limit, with_info=True)
    prob, ms = _timed_predict(seg, data.images)
    pred = prob > 0.5
    res = scores(confusion(pred, data.masks))
    res.update(timing(ms))
    head, off, no_path = [], [], 0
    for p, info in zip(pred, infos):
        got = centre_lane(p)
        if got is None:
            no_path += 1
            continue
        th, to = crdld_centreline(info, info["height"], info["width"])
        head.append(abs(got[0] - th))
        off.append(abs(got[1] - to))
    res.update(
        heading_error_deg=float(np.mean(head)) if head else math.nan,
        offset_error_frac=float(np.mean(off)) if off else math.nan,
        heading_error_deg_median=float(np.median(head)) if head else math.nan,
        offset_error_frac_median=float(np.median(off)) if off else math.nan,
        images=int(len(data.images)),
        no_path_frames=int(no_path),
        skipped_no_label_mask=int(data.skipped),
        skipped_unreadable=len(data.unreadable),
        unreadable_files=list(data.unreadable),
        masks="derived from labelled row centre lines",
    )
    return res
