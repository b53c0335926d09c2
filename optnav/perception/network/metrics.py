"""Segmentation metrics exactly as the paper's Table 1 (binary: path = positive class).

pixel accuracy = (TP + TN) / all, precision = TP / (TP + FP), recall = TP / (TP + FN),
IoU = TP / (TP + FP + FN), F1 = 2PR / (P + R); counts are summed over the whole set
(micro average). Inference time per image [ms] and frames per second = 1000 / ms.
"""

from __future__ import annotations

import numpy as np


def confusion(pred: np.ndarray, truth: np.ndarray) -> dict[str, int]:
    """TP, FP, FN, TN over all pixels of boolean arrays of equal shape."""
    p, t = np.asarray(pred, bool), np.asarray(truth, bool)
    if p.shape != t.shape:
        raise ValueError(f"prediction shape {p.shape} differs from ground truth {t.shape}")
    tp = int(np.count_nonzero(p & t))
    fp = int(np.count_nonzero(p & ~t))
    fn = int(np.count_nonzero(~p & t))
    return {"tp": tp, "fp": fp, "fn": fn, "tn": int(p.size - tp - fp - fn)}


def scores(c: dict[str, int]) -> dict[str, float]:
    """Pixel accuracy, precision, recall, IoU and F1 (fractions) from confusion counts."""
    tp, fp, fn, tn = c["tp"], c["fp"], c["fn"], c["tn"]
    total = tp + fp + fn + tn
    prec = tp / (tp + fp) if tp + fp else 0.0
    rec = tp / (tp + fn) if tp + fn else 0.0
    return {
        "pixel_accuracy": (tp + tn) / total if total else 0.0,
        "precision": prec,
        "recall": rec,
        "iou": tp / (tp + fp + fn) if tp + fp + fn else 0.0,
        "f1": 2 * prec * rec / (prec + rec) if prec + rec else 0.0,
    }


def segmentation_metrics(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    return scores(confusion(pred, truth))


def timing(ms_per_image: float) -> dict[str, float]:
    return {"ms_per_image": float(ms_per_image), "fps": 1000.0 / ms_per_image if ms_per_image > 0 else float("inf")}
