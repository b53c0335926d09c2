"""CRDLD ``train/`` against ``val/`` through their labels, and a checkpoint's per-frame IoU by where
the nearest row line meets the bottom row (README, "Where the `val/` gap comes from").

    python examples/crdld_domain_stats.py [--weights W.pt] [--data-root DIR]

Per split, from the derived path masks (labels at 512 × 512, as ``load_crdld`` derives them): the
share of frames with a row line within 3 % / 6 % of the width of the bottom centre, the path width
at the bottom row [fraction of the width], the path share of the image, the labelled lane's
|heading| [deg], the number of traced lines, and the images' mean HSV value and saturation (0–255).
With ``--weights``: that checkpoint's per-frame IoU on ``val/`` binned by that distance.
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

from optnav.perception.config import crdld_root
from optnav.perception.network.datasets import trace_lines, crdld_lane, load_crdld, path_mask_from_row_lines

BINS = (0.0, 0.03, 0.06, 0.10, 0.20, 1.0)


def centre_distance(info: dict) -> float:
    """|column − centre| / width at the bottom row of the nearer of the two path lines."""
    H, W = info["height"], info["width"]
    return min(abs(np.polyval(info[k], H - 1) / W - 0.5) for k in ("left", "right"))


def split_stats(split_dir) -> dict:
    names = sorted((p.stem for p in (split_dir / "image").glob("*.jpg")), key=lambda s: (len(s), s))
    rows = []
    for nm in names:
        im = cv2.imread(str(split_dir / "image" / f"{nm}.jpg"))
        lab = cv2.imread(str(split_dir / "label" / f"{nm}.jpg"), cv2.IMREAD_GRAYSCALE)
        h, w = im.shape[:2]
        lab = cv2.resize(lab, (w, h), interpolation=cv2.INTER_NEAREST) > 127
        mask, info = path_mask_from_row_lines(lab)
        if mask is None:
            continue
        info.update(height=h, width=w)
        hsv = cv2.cvtColor(im, cv2.COLOR_BGR2HSV)
        rows.append((centre_distance(info), mask[-1].mean(), mask.mean(), abs(crdld_lane(info, h, w).heading_deg),
                     len(trace_lines(lab.astype(np.int8))), hsv[..., 2].mean(), hsv[..., 1].mean()))
    a = np.array(rows)
    pct = lambda v: [round(float(x), 3) for x in np.percentile(v, (10, 50, 90))]
    return {"frames": len(a), "line_within_3pct": round(float((a[:, 0] < 0.03).mean()), 3),
            "line_within_6pct": round(float((a[:, 0] < 0.06).mean()), 3), "bottom_width_p10_p50_p90": pct(a[:, 1]),
            "path_share_mean": round(float(a[:, 2].mean()), 3), "lane_abs_heading_p50_p90": pct(a[:, 3])[1:],
            "lines_traced_mean": round(float(a[:, 4].mean()), 2), "hsv_value_mean": round(float(a[:, 5].mean()), 1),
            "hsv_saturation_mean": round(float(a[:, 6].mean()), 1)}


def iou_by_distance(weights: str, val_dir) -> list[dict]:
    import torch

    from optnav.perception.runtime.row_lines import predict_paths
    from optnav.perception.network.unet import Segmenter

    torch.set_num_threads(1)
    seg = Segmenter(weights, backend="torch")
    data, infos = load_crdld(val_dir, size=tuple(seg.input_size), with_info=True)
    pred = np.stack([e.mask for e in predict_paths(seg, data.images)])  # what `perception eval` scores
    iou = (pred & data.masks).sum((1, 2)) / np.maximum((pred | data.masks).sum((1, 2)), 1)
    d = np.array([centre_distance(i) for i in infos])
    out = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        k = (d >= lo) & (d < hi)
        if k.any():
            out.append({"distance": [lo, hi], "frames": int(k.sum()), "mean_iou": round(float(iou[k].mean()), 3),
                        "frames_iou_below_0.3": int((iou[k] < 0.3).sum())})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", help="a CRDLD checkpoint: its per-frame val/ IoU by the line's distance from the centre")
    ap.add_argument("--data-root", help="folder holding crdld/ (default: $OPTNAV_DATA)")
    args = ap.parse_args()
    root = crdld_root(args.data_root)
    res = {split: split_stats(root / split) for split in ("train", "val")}
    if args.weights:
        res["val_iou_by_centre_distance"] = iou_by_distance(args.weights, root / "val")
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
