"""Evaluation of a checkpoint: Table-1 metrics on synthetic sets, and on CRDLD real images
with the centre-lane heading / offset errors against the labelled row lines."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from optnav.files import atomic_path
from optnav.perception.runtime.boundaries import fit_boundaries
from optnav.perception.network.metrics import confusion, scores, timing


def _network_ms(seg, images: np.ndarray, time_images: int = 50) -> float:
    """The network's time per image [ms], one image at a time over the first ``time_images``."""
    k = min(time_images, len(images))
    seg.predict(images[0])
    t0 = time.perf_counter()
    for i in range(k):
        seg.predict(images[i])
    return (time.perf_counter() - t0) / k * 1e3


def evaluate_synthetic(root: Path, weights: Path, limit: int | None = None, backend: str = "auto") -> dict:
    """Metrics on the bird's-eye (or image) view the checkpoint was trained on."""
    from optnav.perception.network.datasets import load_synthetic
    from optnav.perception.network.unet import Segmenter

    seg = Segmenter(weights, backend=backend)
    data = load_synthetic(root, view=seg.view)
    if limit:
        data.images, data.masks = data.images[:limit], data.masks[:limit]
    if (data.images.shape[2], data.images.shape[1]) != tuple(seg.input_size):
        raise ValueError(f"dataset images are {data.images.shape[2]}x{data.images.shape[1]}, the weights expect "
                         f"{seg.input_size[0]}x{seg.input_size[1]}")
    prob = np.concatenate([seg.predict(data.images[i : i + 32]) for i in range(0, len(data.images), 32)])
    ms = _network_ms(seg, data.images)
    res = scores(confusion(prob > 0.5, data.masks))
    res.update(timing(ms))
    res["images"] = int(len(data.images))
    res["no_path_frames"] = int(sum(not fit_boundaries(p > 0.5).ok for p in prob))
    res["backend"] = seg.backend
    return res


def lane_errors(heading: np.ndarray, offset: np.ndarray, n_frames: int, no_path: int) -> dict:
    """Mean, median and p90 of |heading error| [deg] and |offset error| [fraction of width], and
    the no-path count and rate (frames where the prediction gave no lane)."""
    out: dict = {}
    for key, err in (("heading_error_deg", np.abs(heading)), ("offset_error_frac", np.abs(offset))):
        stats = (np.mean(err), np.median(err), np.percentile(err, 90)) if err.size else (math.nan,) * 3
        out.update({key: float(stats[0]), f"{key}_median": float(stats[1]), f"{key}_p90": float(stats[2])})
    out.update(no_path_frames=int(no_path), no_path_rate=no_path / n_frames if n_frames else math.nan)
    return out


SIDE_MARGIN = 0.03  # [fraction of the width] a labelled line this near the bottom centre leaves the band's side to a few pixels


def other_side_band(info: dict, size: tuple[int, int]) -> tuple[np.ndarray, dict] | None:
    """Where the labelled row line nearest the bottom centre lies within :data:`SIDE_MARGIN` of it:
    the band on that line's other side (mask at ``size`` = (width, height), and its band info at
    the label's resolution); else None. ``info``: :func:`~optnav.perception.network.datasets.load_crdld`'s."""
    import cv2

    from optnav.perception.network.datasets import band_between_lines

    H, W = info["height"], info["width"]
    fits = [np.poly1d(c) for c, _, _ in info["lines"]]
    xb = np.array([f(H - 1) for f in fits])
    c = (W - 1) / 2.0
    j = int(np.argmin(np.abs(xb - c)))
    if abs(xb[j] - c) > SIDE_MARGIN * W:
        return None
    mask, band = band_between_lines(fits, [t for _, t, _ in info["lines"]], H, W, centre=xb[j] + (1.0 if xb[j] >= c else -1.0))
    if mask is None:
        return None
    return cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0, band


def tolerant_truth(est: list, masks: np.ndarray, infos: list[dict], size: tuple[int, int]) -> tuple[list, list, np.ndarray, np.ndarray]:
    """The band each frame is scored on, side-tolerant: in a *tie* frame (the labelled line nearest
    the bottom centre within :data:`SIDE_MARGIN` of it, so the side of the band turns on a few
    pixels) whichever of the two bands beside that line the prediction overlaps more (frame IoU);
    elsewhere the label's band. Returns (truth masks at ``size``, truth lanes in the image's own
    pixels, tie flags, scored-on-the-other-band flags)."""
    from optnav.perception.network.datasets import crdld_lane
    from optnav.perception.runtime.lane import lane_from_boundaries

    truth, lanes, tie, other = [], [], np.zeros(len(est), bool), np.zeros(len(est), bool)
    for i, (e, m, info) in enumerate(zip(est, masks, infos)):
        lane = crdld_lane(info, info["height"], info["width"])
        alt = other_side_band(info, size)
        if alt is not None:
            tie[i] = True
            iou = lambda t: (e.mask & t).sum() / max((e.mask | t).sum(), 1)  # noqa: E731, B023 - called at once, in this iteration
            if iou(alt[0]) > iou(m):
                other[i] = True
                m = alt[0]
                lane = lane_from_boundaries(alt[1]["left"], alt[1]["right"], info["height"], info["width"], alt[1]["y_top"])
        truth.append(m)
        lanes.append(lane)
    return truth, lanes, tie, other


def side_tolerant(est: list, masks: np.ndarray, infos: list[dict], size: tuple[int, int]) -> dict:
    """The side-tolerant scores (:func:`tolerant_truth`): IoU, F1 and the lane errors, with the
    number of tie frames and of those scored on the other band."""
    truth, lanes, tie, other = tolerant_truth(est, masks, infos, size)
    heads = [e.lane.heading_deg - t.heading_deg for e, t in zip(est, lanes) if e.lane is not None]
    offs = [e.lane.offset_frac - t.offset_frac for e, t in zip(est, lanes) if e.lane is not None]
    out = {"margin_frac": SIDE_MARGIN, "ambiguous_frames": int(tie.sum()), "scored_on_the_other_side": int(other.sum())}
    out.update({k: v for k, v in scores(confusion(np.stack([e.mask for e in est]), np.stack(truth))).items() if k in ("iou", "f1")})
    out.update({k: v for k, v in lane_errors(np.array(heads), np.array(offs), len(est), len(est) - len(heads)).items()
                if not k.startswith("no_path")})
    return out


def evaluate_crdld(split_dir: Path, weights: Path, limit: int | None = None, backend: str = "auto") -> dict:
    """Metrics on masks derived from the labelled row lines (see datasets.path_mask_from_row_lines),
    and the centre lane (:mod:`optnav.perception.runtime.lane`) of the prediction against the labelled one.
    The headline keys are side-tolerant (:func:`tolerant_truth`: a tie frame, whose labelled line lies
    within :data:`SIDE_MARGIN` of the bottom centre, has no defined side and is scored on either
    band); ``strict`` beside them holds the same keys under the labels' rule in every frame.
    A checkpoint whose path comes from its row-line output (``path_from``, chosen by its model
    selection) is scored on the path derived from its predicted lines the same way
    (:mod:`optnav.perception.runtime.row_lines`; its path output where they give none).

    ``frames`` in the result: one row per image (name, lanes, signed residuals prediction − label,
    ``source`` of the predicted path)."""
    from optnav.perception.network.datasets import crdld_lane, load_crdld
    from optnav.perception.runtime.lane import lane_resized
    from optnav.perception.runtime.row_lines import predict_paths
    from optnav.perception.network.unet import Segmenter

    seg = Segmenter(weights, backend=backend)
    if seg.view != "image":
        raise ValueError(f"weights '{weights}' were trained on bird's-eye views; CRDLD needs a perspective-image checkpoint")
    data, infos = load_crdld(split_dir, size=tuple(seg.input_size), limit=limit, with_info=True)
    ms = _network_ms(seg, data.images)
    t0 = time.perf_counter()
    est = predict_paths(seg, data.images)
    path_ms = (time.perf_counter() - t0) / len(est) * 1e3  # network in batches + the path and lane from its outputs
    # the predicted lanes (network input px) in each image's own geometry, where the labelled ones are measured
    est = [e if e.lane is None else e._replace(lane=lane_resized(e.lane, tuple(seg.input_size), (info["width"], info["height"])))
           for e, info in zip(est, infos)]
    pred = np.stack([e.mask for e in est])
    truth_masks, truth_lanes, tie, other = tolerant_truth(est, data.masks, infos, tuple(seg.input_size))
    res = scores(confusion(pred, np.stack(truth_masks)))  # the headline: side-tolerant in tie frames
    strict = scores(confusion(pred, data.masks))  # the labels' rule everywhere
    res.update(timing(ms))
    res["path_ms_per_image"] = path_ms
    frames = []
    for name, e, info, truth, t, o in zip(data.names, est, infos, truth_lanes, tie, other):
        label = crdld_lane(info, info["height"], info["width"])
        got = e.lane
        row = {"name": name, "ok": got is not None, "source": e.source, "tie": bool(t), "band": "other" if o else "label",
               "heading_true_deg": truth.heading_deg, "offset_true_frac": truth.offset_frac,
               "heading_true_strict_deg": label.heading_deg, "offset_true_strict_frac": label.offset_frac}
        if got is not None:
            row.update(heading_pred_deg=got.heading_deg, offset_pred_frac=got.offset_frac,
                       heading_residual_deg=got.heading_deg - truth.heading_deg,
                       offset_residual_frac=got.offset_frac - truth.offset_frac,
                       heading_residual_strict_deg=got.heading_deg - label.heading_deg,
                       offset_residual_strict_frac=got.offset_frac - label.offset_frac)
        frames.append(row)
    ok = [f for f in frames if f["ok"]]
    res.update(lane_errors(np.array([f["heading_residual_deg"] for f in ok]), np.array([f["offset_residual_frac"] for f in ok]),
                           len(frames), len(frames) - len(ok)))
    strict.update(lane_errors(np.array([f["heading_residual_strict_deg"] for f in ok]),
                              np.array([f["offset_residual_strict_frac"] for f in ok]), len(frames), len(frames) - len(ok)))
    res.update(
        images=int(len(data.images)),
        path_from=seg.path_from,
        path_from_row_lines=int(sum(e.source == "row lines" for e in est)),
        skipped_no_label_mask=int(data.skipped),
        skipped_unreadable=len(data.unreadable),
        unreadable_files=list(data.unreadable),
        masks="derived from labelled row centre lines",
        lane="mid-line of the two path boundaries over the lower half: heading of its least-squares line, offset at the bottom row",
        path=("derived from the predicted row lines as the masks from the labelled ones (the path output where they give none)"
              if seg.path_from == "row lines" else "the path output thresholded at 0.5"),
        backend=seg.backend,
        scoring=(f"side-tolerant: in the {int(tie.sum())} tie frames (labelled line within {SIDE_MARGIN:.0%} of the width of the "
                 f"bottom centre) against whichever band beside that line the prediction overlaps more ({int(other.sum())} on the "
                 "other band); elsewhere against the label's band. 'strict': the labels' band everywhere"),
        tie_frames=int(tie.sum()),
        tie_scored_on_other_band=int(other.sum()),
        strict={k: v for k, v in strict.items() if not k.startswith("no_path")},
        frames=frames,
    )
    return res


RESIDUAL_COLUMNS = ("name", "ok", "source", "tie", "band", "heading_true_deg", "heading_pred_deg", "heading_residual_deg",
                    "offset_true_frac", "offset_pred_frac", "offset_residual_frac",
                    "heading_true_strict_deg", "heading_residual_strict_deg", "offset_true_strict_frac", "offset_residual_strict_frac")


def write_residuals(path: Path, frames: list[dict]) -> None:
    """One CSV row per image: the labelled and predicted centre lane and residual (prediction − label),
    side-tolerant (``band``: the band a tie frame was scored on) and strict (``*_strict*``: the label's
    band); the prediction's columns are empty where it gave no path (ok = 0)."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, RESIDUAL_COLUMNS, restval="")
        w.writeheader()
        for f in frames:
            w.writerow({k: (int(v) if isinstance(v, bool) else f"{v:.6g}" if isinstance(v, float) else v) for k, v in f.items()})
