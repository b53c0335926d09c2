"""CRDLD loader: path masks derived from labelled row centre lines (images never copied)."""


import cv2
import numpy as np
import pytest

from optnav.perception.network.datasets import load_crdld, path_mask_from_row_lines
from repo_paths import CRDLD, ROOT

needs_data = pytest.mark.skipif(not (CRDLD / "val" / "image").is_dir(), reason="CRDLD folder absent")


def _label(lines, size=256, thick=7):
    lab = np.zeros((size, size), np.uint8)
    for (x0, y0), (x1, y1) in lines:
        cv2.line(lab, (x0, y0), (x1, y1), 255, thick)
    return lab > 127


def test_derived_mask_between_the_two_centre_lines():
    # four lines converging to a vanishing point near the top centre
    vp = (128, 20)
    lab = _label([((x, 255), vp) for x in (-60, 60, 190, 320)])
    mask, info = path_mask_from_row_lines(lab)
    assert mask is not None
    row = mask[250]
    cols = np.nonzero(row)[0]
    # bottom-row band spans between the lines through x = 60 and x = 190 (line centres)
    assert abs(cols.min() - 61) <= 3 and abs(cols.max() - 189) <= 3
    assert mask[200, 128] and not mask[250, 30] and not mask[250, 230]
    assert info["y_top"] > vp[1]  # filled only where the two lines are apart


def test_lines_extended_to_the_bottom():
    # the right line stops at y = 180 (e.g. leaves the crop); it is extended to the bottom
    lab = _label([((70, 255), (120, 40)), ((200, 180), (140, 40))])
    mask, _ = path_mask_from_row_lines(lab)
    assert mask is not None and mask[255].any()
    assert mask[250, 130]


def test_no_mask_when_lines_missing():
    assert path_mask_from_row_lines(np.zeros((64, 64), bool))[0] is None
    one = _label([((100, 255), (128, 20))])
    assert path_mask_from_row_lines(one)[0] is None


def test_loader_rejects_other_folders(tmp_path):
    with pytest.raises(ValueError, match=r"has no image/ or label/ folder"):
        load_crdld(tmp_path)


def test_loader_takes_png_and_jpeg_pairs_of_any_size(tmp_path):
    """A collection in CRDLD's layout saved as PNG (or .jpeg, any case), at 320 x 180: each image
    pairs with the label of its name, whatever that label's suffix; the mask is the labels' band."""
    lab = _label([((x, 255), (128, 20)) for x in (-60, 60, 190, 320)])
    want, _ = path_mask_from_row_lines(lab)
    for d in ("image", "label"):
        (tmp_path / d).mkdir()
    picture = np.full((180, 320, 3), 90, np.uint8)
    for stem, im_ext, lab_ext in (("1", ".png", ".png"), ("2", ".JPEG", ".png"), ("3", ".png", ".jpg")):
        cv2.imwrite(str(tmp_path / "image" / f"{stem}{im_ext}"), picture)
        cv2.imwrite(str(tmp_path / "label" / f"{stem}{lab_ext}"), lab.astype(np.uint8) * 255)
    data, infos = load_crdld(tmp_path, size=(64, 32), with_info=True)
    assert data.names == ["1", "2", "3"] and data.images.shape == (3, 32, 64, 3) and not data.unreadable
    expect = cv2.resize(cv2.resize(want.astype(np.uint8), (320, 180), interpolation=cv2.INTER_NEAREST), (64, 32),
                        interpolation=cv2.INTER_NEAREST) > 0
    assert all((m ^ expect).mean() < 0.03 for m in data.masks)
    assert all((i["width"], i["height"]) == (320, 180) for i in infos)  # the lanes are measured in these pixels
    cv2.imwrite(str(tmp_path / "image" / "1.jpg"), picture)
    with pytest.raises(ValueError, match=r"holds both '1.jpg' and '1.png'"):
        load_crdld(tmp_path)


@needs_data
def test_loads_real_val_images():
    data, infos = load_crdld(CRDLD / "val", size=(128, 128), limit=12, with_info=True)
    assert data.images.shape[1:] == (128, 128, 3) and data.masks.shape[1:] == (128, 128)
    assert len(data) + data.skipped == 12 and len(data) >= 10
    frac = data.masks.mean(axis=(1, 2))
    assert np.all(frac > 0.05) and np.all(frac < 0.7)
    # the robot's bottom centre lies on the derived path in (almost) every frame
    assert data.masks[:, -3, 60:68].any(axis=1).mean() >= 0.8
    assert all(len(i["left"]) >= 2 for i in infos)


@needs_data
def test_train_labels_are_resized():
    data = load_crdld(CRDLD / "train", size=(128, 128), limit=6)
    assert len(data) >= 4 and data.masks.any(axis=(1, 2)).all()


CRDLD_W = ROOT / "optnav" / "perception" / "checkpoints" / "unet_crdld.pt"


@needs_data
@pytest.mark.skipif(not CRDLD_W.is_file(), reason="CRDLD checkpoint not present")
def test_eval_keys_on_a_few_val_images():
    from optnav.perception.network.evaluate import evaluate_crdld

    res = evaluate_crdld(CRDLD / "val", CRDLD_W, limit=8)
    for k in ("iou", "f1", "precision", "recall", "pixel_accuracy", "heading_error_deg", "offset_error_frac",
              "images", "no_path_frames"):
        assert k in res
    assert res["images"] >= 6 and 0.0 <= res["iou"] <= 1.0
    # the headline is side-tolerant, the strict scores beside it; outside tie frames the two agree
    assert set(res["strict"]) >= {"iou", "f1", "heading_error_deg", "offset_error_frac"} and res["tie_frames"] >= res["tie_scored_on_other_band"]
    assert res["iou"] >= res["strict"]["iou"] - 1e-9
    for f in res["frames"]:
        if f["ok"] and not f["tie"]:
            assert f["heading_residual_deg"] == f["heading_residual_strict_deg"] and f["band"] == "label"


def test_model_selection_holds_out_whole_blocks_of_train():
    from optnav.perception.network.datasets import crdld_selection

    names = [str(i) for i in range(750)]
    sel = crdld_selection(names)
    assert sel.sum() == 125
    held = np.nonzero(sel)[0]
    assert set(held // 25 % 6) == {5}  # every 6th block of 25 consecutive numbers, nothing else
    assert sel[125:150].all() and not sel[:125].any()


@needs_data
@pytest.mark.skipif(not CRDLD_W.is_file(), reason="CRDLD checkpoint not present")
def test_eval_residuals_file(tmp_path, capsys):
    import csv
    import json

    from optnav.cli import main

    out = tmp_path / "res.csv"
    assert main(["perception", "eval", str(CRDLD / "val"), "--dataset", "crdld", "--limit", "6", "--json",
                 "--residuals", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    for k in ("heading_error_deg_median", "heading_error_deg_p90", "offset_error_frac_p90", "no_path_rate"):
        assert k in res
    assert "frames" not in res
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == res["images"]
    ok = [r for r in rows if r["ok"] == "1"]
    assert len(rows) - len(ok) == res["no_path_frames"]
    for r in ok:  # residual = prediction − label
        assert float(r["heading_residual_deg"]) == pytest.approx(float(r["heading_pred_deg"]) - float(r["heading_true_deg"]), abs=1e-3)
    mean_abs = np.mean([abs(float(r["heading_residual_deg"])) for r in ok])
    assert mean_abs == pytest.approx(res["heading_error_deg"], rel=1e-3)


def test_tie_frames_are_scored_on_either_band():
    """A labelled line 2 px (< 3 %) right of the bottom centre is a tie: a prediction of the band on
    its right is scored on that band (IoU ~1, its lane the truth), one of the label's band on the
    label's; 20 px away (no tie) the right band's prediction stays scored on the label's band (IoU 0)."""
    from optnav.perception.network.datasets import band_between_lines
    from optnav.perception.network.evaluate import side_tolerant, tolerant_truth
    from optnav.perception.runtime.lane import Lane, lane_from_boundaries
    from optnav.perception.runtime.row_lines import PathEstimate

    S = 128

    def frame(x_mid):
        vp = (64.0, 5.0)
        fits = [np.poly1d([(xb - vp[0]) / (S - 1 - vp[1]), vp[0] - (xb - vp[0]) / (S - 1 - vp[1]) * vp[1]]) for xb in (x_mid - 60, x_mid, x_mid + 60)]
        label, band = band_between_lines(fits, [6.0] * 3, S, S)
        right, rband = band_between_lines(fits, [6.0] * 3, S, S, centre=x_mid + 1)
        info = dict(band, lines=[(f.coeffs.tolist(), 6.0, S - 1.0) for f in fits], height=S, width=S)
        return label, right, rband, info

    for x_mid, tie in ((65.5, True), (83.5, False)):
        label, right, rband, info = frame(x_mid)
        assert not (label & right).any()  # the label's band is left of the line, the prediction right of it
        right_lane = lane_from_boundaries(rband["left"], rband["right"], S, S, rband["y_top"])
        est = [PathEstimate(right, right_lane, "path output"), PathEstimate(label, Lane(0.0, 0.0), "path output")]
        truth, lanes, ties, other = tolerant_truth(est, np.stack([label, label]), [info, info], (S, S))
        assert ties.tolist() == [tie, tie]
        assert other.tolist() == [tie, False]  # each prediction scored on the band it is (either band), only in a tie
        assert (truth[0] == (right if tie else label)).all() and (truth[1] == label).all()
        if tie:
            assert lanes[0].offset_frac == pytest.approx(right_lane.offset_frac) and lanes[0].heading_deg == pytest.approx(right_lane.heading_deg)
        res = side_tolerant(est[:1], label[None], [info], (S, S))
        assert res["ambiguous_frames"] == int(tie)
        assert (res["iou"] > 0.99) if tie else (res["iou"] < 0.01)
        assert (res["offset_error_frac"] < 1e-9) if tie else (res["offset_error_frac"] > 0.05)


@needs_data
@pytest.mark.skipif(not CRDLD_W.is_file(), reason="CRDLD checkpoint not present")
def test_shipped_checkpoint_on_a_selection_block():
    """The shipped CRDLD network on the first held-out block of train/ (files 125-149, never
    trained on): the path as `perception eval` takes it, IoU well above the checkpoint before (README)."""
    from optnav.perception.network.datasets import crdld_selection
    from optnav.perception.runtime.row_lines import predict_paths
    from optnav.perception.network.unet import Segmenter

    seg = Segmenter(CRDLD_W)
    data = load_crdld(CRDLD / "train", size=tuple(seg.input_size), limit=150)
    block = data.subset(crdld_selection(data.names))
    assert len(block) >= 20
    pred = np.stack([e.mask for e in predict_paths(seg, block.images)])
    iou = (pred & block.masks).sum() / (pred | block.masks).sum()
    assert iou > 0.90, iou  # 0.918 shipped (2026-12-24, 100 epochs); 0.880 the checkpoint before


@needs_data
@pytest.mark.skipif(not CRDLD_W.is_file(), reason="CRDLD checkpoint not present")
def test_eval_measures_both_lanes_in_the_image_s_own_pixels(tmp_path):
    """The same frames stored at 256 x 144 instead of 512 x 512: the network sees the same 128 x 128
    input, and both the predicted and the labelled lane are read in the stretched image's pixels
    (heading tangent x 16/9) — not the prediction in the network's square and the label in the image's."""
    from optnav.perception.network.evaluate import evaluate_crdld

    names = sorted((p.name for p in (CRDLD / "val" / "image").glob("*.jpg")), key=lambda s: (len(s), s))[:6]  # eval's order
    for d in ("image", "label"):
        (tmp_path / d).mkdir()
        for n in names:
            im = cv2.imread(str(CRDLD / "val" / d / n), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(tmp_path / d / n), cv2.resize(im, (256, 144), interpolation=cv2.INTER_AREA if d == "image" else cv2.INTER_NEAREST))
    square = {f["name"]: f for f in evaluate_crdld(CRDLD / "val", CRDLD_W, limit=6)["frames"]}
    wide = {f["name"]: f for f in evaluate_crdld(tmp_path, CRDLD_W)["frames"]}
    stretch = lambda h: np.degrees(np.arctan(16 / 9 * np.tan(np.radians(h))))  # noqa: E731
    both = [n for n in wide if n in square and wide[n]["ok"] and square[n]["ok"]]
    assert len(both) >= 4
    for n in both:
        # the labelled lines are fitted again on the resized label; the network sees a slightly other input
        for key, tol in (("heading_true_deg", 2.0), ("heading_pred_deg", 3.0)):
            assert wide[n][key] == pytest.approx(stretch(square[n][key]), abs=tol), (n, key)
    assert max(abs(square[n]["heading_pred_deg"]) for n in both) > 7  # the stretch moves it by > 5 deg
