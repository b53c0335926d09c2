"""Table-1 segmentation metrics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis.extra.numpy import arrays

from optnav.perception.network.metrics import confusion, scores, segmentation_metrics, timing


def test_hand_counted():
    truth = np.array([[1, 1, 0, 0], [1, 1, 0, 0]], bool)
    pred = np.array([[1, 0, 1, 0], [1, 1, 0, 0]], bool)
    c = confusion(pred, truth)
    assert c == {"tp": 3, "fp": 1, "fn": 1, "tn": 3}
    s = scores(c)
    assert s["pixel_accuracy"] == pytest.approx(6 / 8)
    assert s["precision"] == pytest.approx(3 / 4)
    assert s["recall"] == pytest.approx(3 / 4)
    assert s["iou"] == pytest.approx(3 / 5)
    assert s["f1"] == pytest.approx(0.75)


def test_perfect_and_disjoint():
    t = np.zeros((5, 5), bool)
    t[1:3] = True
    assert segmentation_metrics(t, t) == {"pixel_accuracy": 1.0, "precision": 1.0, "recall": 1.0, "iou": 1.0, "f1": 1.0}
    s = segmentation_metrics(~t, t)
    assert s["iou"] == 0.0 and s["f1"] == 0.0 and s["pixel_accuracy"] == 0.0
    s = segmentation_metrics(np.zeros_like(t), t)  # predicts nothing: precision defined as 0
    assert s["precision"] == 0.0 and s["recall"] == 0.0


def test_shape_mismatch():
    with pytest.raises(ValueError, match="shape"):
        confusion(np.zeros((2, 2), bool), np.zeros((3, 2), bool))


def test_timing():
    assert timing(182.0)["fps"] == pytest.approx(1000 / 182)  # the paper's Jetson number: 5.5 fps


@settings(max_examples=100, deadline=None)
@given(arrays(bool, (6, 7)), arrays(bool, (6, 7)))
def test_f1_iou_relation(pred, truth):
    s = segmentation_metrics(pred, truth)
    # for binary masks F1 = 2 IoU / (1 + IoU), and all scores lie in [0, 1]
    assert s["f1"] == pytest.approx(2 * s["iou"] / (1 + s["iou"]), abs=1e-12)
    assert all(0.0 <= v <= 1.0 for v in s.values())
    assert s["iou"] <= min(s["precision"], s["recall"]) + 1e-12


def test_false_positives_and_false_negatives_are_not_interchangeable():
    """Counts where FP ≠ FN: swapping them (or the prediction and the truth) must change the scores."""
    truth = np.array([[1, 1, 1, 1], [0, 0, 0, 0]], bool)
    pred = np.array([[1, 1, 1, 0], [1, 1, 0, 0]], bool)
    c = confusion(pred, truth)
    assert c == {"tp": 3, "fp": 2, "fn": 1, "tn": 2}
    s = scores(c)
    assert s["precision"] == pytest.approx(3 / 5)  # TP / (TP + FP)
    assert s["recall"] == pytest.approx(3 / 4)  # TP / (TP + FN)
    assert s["iou"] == pytest.approx(3 / 6)
    assert s["f1"] == pytest.approx(2 * 0.6 * 0.75 / 1.35)
    assert s["pixel_accuracy"] == pytest.approx(5 / 8)
    swapped = scores({**c, "fp": c["fn"], "fn": c["fp"]})
    assert swapped["precision"] == pytest.approx(3 / 4) and swapped["recall"] == pytest.approx(3 / 5)
    assert confusion(truth, pred) == {"tp": 3, "fp": 1, "fn": 2, "tn": 2}  # argument order matters


def test_evaluation_passes_the_prediction_first(monkeypatch):
    """``optnav perception eval`` scores prediction against truth, not the reverse: a network that
    calls every pixel path has recall 1 and precision = the path's share of the image."""
    import optnav.perception.network.datasets as datasets
    import optnav.perception.network.unet as unet
    from optnav.perception.network.evaluate import evaluate_synthetic

    h, w = 8, 6
    masks = np.zeros((2, h, w), bool)
    masks[:, :, 2:4] = True  # the path: a third of every image
    images = np.zeros((2, h, w, 3), np.uint8)

    class AllPath:
        view, input_size, backend = "birdseye", (w, h), "fake"

        def __init__(self, weights, backend="auto"):
            pass

        def predict(self, x):
            x = np.asarray(x)
            return np.ones(x.shape[:-1], np.float32)

    monkeypatch.setattr(unet, "Segmenter", AllPath)
    monkeypatch.setattr(datasets, "load_synthetic", lambda root, view: datasets.ImageSet(images, masks, ["a", "b"], view))
    res = evaluate_synthetic("unused", "unused")
    assert res["recall"] == 1.0
    assert res["precision"] == pytest.approx(1 / 3)
    assert res["pixel_accuracy"] == pytest.approx(1 / 3)
