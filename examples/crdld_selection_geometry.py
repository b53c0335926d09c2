"""Selection IoU of CRDLD checkpoints on the held-out ``train/`` blocks, three ways (README run table).

    python examples/crdld_selection_geometry.py W.pt [W2.pt ...] [--data-root DIR]

- ``selection_iou``: the blocks as loaded (what ``perception train`` selects on);
- ``selection_geometry_iou``: each block image twice through a fixed, seeded geometry-only
  augmentation (zoom 0.7–1.0, sideways shift ±12 %, black border), masks derived again from the
  moved row lines (``augment_batch(..., lines)``): a wider, zoomed-out view like ``val/``'s;
- ``selection_centre_iou``: each image shifted sideways so that its row line nearest the bottom
  centre lies within ±3 % of the width of it (seeded), masks derived again: the case of a camera
  riding over a crop row, where the side of that line decides the band (35 % of ``val/`` frames).

Pooled IoU (all pixels of a set), the network at its trained input size, torch on one thread;
the path as ``perception eval`` takes it (``path_from``). For a checkpoint with a row-line output
(``--row-lines``) also ``path_output_iou`` and ``row_lines_iou`` on the blocks as loaded, and
``line_error_px``: how far [input px] each labelled line crosses the bottom row from the nearest
predicted one (median, p75, p90; and for the lines within 15 % of the width of the centre).
Never reads ``val/``.
"""

from __future__ import annotations

import argparse
import json

import albumentations as A
import cv2
import numpy as np
import torch

from optnav.perception.network.augment import augment_batch
from optnav.perception.config import crdld_root
from optnav.perception.network.datasets import crdld_selection, load_crdld
from optnav.perception.runtime.row_lines import predict_paths
from optnav.perception.network.unet import Segmenter

KEYPOINTS = A.KeypointParams(format="xy", label_fields=["line_id"], remove_invisible=False)


def selection_sets(size: tuple[int, int], data_root: str | None) -> dict:
    """The three sets (images, masks) at ``size`` = (width, height)."""
    d = load_crdld(crdld_root(data_root) / "train", size=size)
    s = d.subset(crdld_selection(d.names))
    geo = A.Compose([A.Affine(scale=(0.7, 1.0), translate_percent={"x": (-0.12, 0.12), "y": (0, 0)},
                              border_mode=cv2.BORDER_CONSTANT, p=1)], keypoint_params=KEYPOINTS, seed=123)
    g = [augment_batch(geo, s.images, s.masks, s.lines) for _ in range(2)]
    rng = np.random.default_rng(7)
    W, H = size
    centred = []
    for im, mk, (pts, ids, degs) in zip(s.images, s.masks, s.lines):
        xb = np.array([np.polyval(np.polyfit(pts[ids == k, 1], pts[ids == k, 0], int(dg)), H - 1) for k, dg in enumerate(degs)])
        dx = W / 2 - xb[np.argmin(np.abs(xb - W / 2))] + rng.uniform(-0.03, 0.03) * W
        shift = A.Compose([A.Affine(translate_px={"x": (int(round(dx)),) * 2, "y": (0, 0)}, border_mode=cv2.BORDER_CONSTANT, p=1)],
                          keypoint_params=KEYPOINTS, seed=0)
        centred.append(augment_batch(shift, im[None], mk[None], [(pts, ids, degs)]))
    return {"selection_iou": (s.images, s.masks),
            "selection_geometry_iou": (np.concatenate([a for a, _ in g]), np.concatenate([m for _, m in g])),
            "selection_centre_iou": (np.concatenate([a for a, _ in centred]), np.concatenate([m for _, m in centred]))}


def rows_report(seg, size: tuple[int, int], data_root: str | None) -> dict:
    """Both paths' IoU and the bottom-row line position error of a two-output checkpoint on the blocks."""
    from optnav.perception.network.datasets import fit_keypoint_lines
    from optnav.perception.runtime.row_lines import ROWS, path_from_row_prob, trace_scale
    from optnav.perception.network.train import selection_scores

    d = load_crdld(crdld_root(data_root) / "train", size=size)
    s = d.subset(crdld_selection(d.names))
    W, H = size
    prob = np.stack([np.concatenate([seg.predict(s.images[i : i + 32], c) for i in range(0, len(s), 32)]) for c in (0, ROWS)], 1)
    out = {f"{k.replace(' ', '_')}_iou": round(v["iou"], 4) for k, v in selection_scores(prob, s.masks).items()}
    err, central = [], []
    for r, ln in zip(prob[:, ROWS], s.lines):
        xt = np.array([f(H - 1) for f in fit_keypoint_lines(*ln, H, W)[0]])
        _, info = path_from_row_prob(r)
        if "lines" not in info:
            continue
        k = trace_scale(H, W)  # traced up-sampled: back to input px (pixel centres)
        xp = np.array([(np.polyval(c, k * H - 1) + 0.5) / k - 0.5 for c, _, _ in info["lines"]])
        for x in xt[(xt > 0) & (xt < W - 1)]:
            err.append(np.min(np.abs(xp - x)))
            if abs(x - (W - 1) / 2) < 0.15 * W:
                central.append(err[-1])
    q = lambda a: [round(float(np.percentile(a, p)), 2) for p in (50, 75, 90)] if a else None
    out.update(line_error_px=q(err), line_error_px_central=q(central), lines=len(err), lines_central=len(central))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", nargs="+", help="perspective-image (CRDLD) checkpoints")
    ap.add_argument("--data-root", help="folder holding crdld/ (default: $OPTNAV_DATA)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cache: dict = {}
    for w in args.weights:
        seg = Segmenter(w, backend="torch")
        size = tuple(seg.input_size)
        if size not in cache:
            cache[size] = selection_sets(size, args.data_root)
        row = {"weights": w}
        for key, (ims, mks) in cache[size].items():
            pred = np.stack([e.mask for e in predict_paths(seg, ims)])  # what `perception eval` scores
            row[key] = round(float((pred & mks).sum() / (pred | mks).sum()), 4)
        if seg.has_rows:
            row.update(rows_report(seg, size, args.data_root))
        print(json.dumps(row))


if __name__ == "__main__":
    main()
