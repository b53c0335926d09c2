"""The path from predicted row lines (optnav.perception.runtime.row_lines), the row-line target and output."""


import numpy as np
import pytest

from optnav.perception.network.datasets import band_between_lines, row_line_mask
from optnav.perception.runtime.row_lines import ROW_LINE_WIDTH, ROWS, path_estimates, path_from_row_prob
from repo_paths import CRDLD

H = W = 128


def _fits(bottoms, vp=(64.0, 10.0)):
    """Straight lines x(y) from (x_bottom, H - 1) to the vanishing point."""
    out = []
    for xb in bottoms:
        slope = (xb - vp[0]) / (H - 1 - vp[1])
        out.append(np.poly1d([slope, vp[0] - slope * vp[1]]))
    return out


def _rows_prob(bottoms, width=ROW_LINE_WIDTH * W):
    fits = _fits(bottoms)
    return row_line_mask(fits, [12.0] * len(fits), H, W, width).astype(np.float32), fits


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_row_line_mask_draws_each_line_where_its_fit_runs():
    fits = _fits([20.0, 100.0])
    m = row_line_mask(fits, [30.0, 12.0], H, W, 3.0)
    for y in (40, 80, 127):
        cols = np.nonzero(m[y])[0]
        for f in fits:
            assert np.abs(cols - f(y)).min() <= 1.0  # on the line
    assert not m[20, :50].any() and m[20, 50:].any()  # the first line starts at its top row (30), the second at 12
    # width: about 3 px across each line at the bottom, nothing between the lines
    assert 4 <= m[100].sum() <= 14 and not m[100, 40:80].any()  # 3 px across, wider along a slanted row


def test_path_from_row_lines_is_the_labels_band():
    prob, fits = _rows_prob([-30.0, 40.0, 92.0, 160.0])
    mask, info = path_from_row_prob(prob)
    truth = band_between_lines(fits, [12.0] * 4, H, W)[0]
    assert mask is not None and _iou(mask, truth) > 0.93
    assert mask[-1, 45:88].all() and not mask[-1, :36].any() and not mask[-1, 97:].any()
    assert info["height"] == H * 4 and len(info["lines"]) >= 3


@pytest.mark.parametrize("xb, side", [(61.0, "right"), (67.0, "left")])
def test_side_is_decided_by_where_the_lines_cross_the_bottom(xb, side):
    """A row line 3 px from the bottom centre (64): the band is the one holding the centre."""
    prob, _ = _rows_prob([xb - 52.0, xb, xb + 52.0])
    mask, _ = path_from_row_prob(prob)
    assert mask is not None
    bottom = np.nonzero(mask[-1])[0]
    if side == "right":
        assert bottom.min() >= xb and bottom.max() > 100
    else:
        assert bottom.max() <= xb and bottom.min() < 25
    assert mask[-1, 63] or mask[-1, 64]


def test_short_blobs_are_not_lines():
    prob, _ = _rows_prob([30.0, 100.0])
    prob[118:124, 60:66] = 1.0  # a weed blob at the bottom centre, 6 rows high: not a line
    mask, _ = path_from_row_prob(prob)
    assert mask is not None and mask[-1, 35:95].all()


def test_estimates_fall_back_to_the_path_output():
    rows_ok, _ = _rows_prob([30.0, 100.0])
    path = np.zeros((2, H, W), np.float32)
    path[:, 60:, 10:60] = 1.0  # the path output: another band than the lines'
    rows = np.stack([rows_ok, np.zeros((H, W), np.float32)])  # the second image: no line found
    est = path_estimates(path, rows)
    assert [e.source for e in est] == ["row lines", "path output"]
    assert est[0].mask[-1, 35:95].all() and not est[0].mask[-1, 10:25].any()
    assert (est[1].mask == (path[1] > 0.5)).all()
    assert abs(est[0].lane.offset_frac - ((30 + 100) / 2 - 63.5) / W) < 0.01
    # a path-only checkpoint: the path output throughout
    assert [e.source for e in path_estimates(path, None)] == ["path output"] * 2
    assert path_estimates(np.zeros((1, H, W), np.float32), None)[0].source == "none"


def test_augmented_row_targets_follow_the_moved_lines():
    import albumentations as A

    from optnav.perception.network.augment import augment_batch
    from optnav.perception.network.datasets import line_keypoints

    fits = _fits([30.0, 100.0])
    lines = [(f.coeffs.tolist(), 12.0, 127.0) for f in fits]
    pts = line_keypoints(lines, (1.0, 1.0))
    im = np.zeros((H, W, 3), np.uint8)
    mask = band_between_lines(fits, [12.0, 12.0], H, W)[0]
    kp = A.KeypointParams(format="xy", label_fields=["line_id"], remove_invisible=False)
    shift = A.Compose([A.Affine(translate_px={"x": 10, "y": 0}, border_mode=0, p=1.0)], keypoint_params=kp, seed=0)
    _, m, rows = augment_batch(shift, im[None], mask[None], [pts], rows_width=3.0)
    moved = row_line_mask([f + 10 for f in fits], [12.0, 12.0], H, W, 3.0)
    assert _iou(rows[0], moved) > 0.8
    assert rows[0][-1, 40] and not rows[0][-1, 30]  # the left line moved from 30 to 40
    with pytest.raises(ValueError, match="rows_width needs lines"):
        augment_batch(shift, im[None], mask[None], None, rows_width=3.0)


def test_two_output_network_and_checkpoint(tmp_path):
    torch = pytest.importorskip("torch")
    from optnav.perception.network.unet import UNet, Segmenter, load_checkpoint, save_checkpoint

    torch.manual_seed(0)
    net = UNet(2, 4, outputs=2)
    assert net(torch.zeros(1, 3, 32, 32)).shape == (1, 2, 32, 32)
    with pytest.raises(ValueError, match="outputs"):
        UNet(2, 4, outputs=3)
    p = tmp_path / "two.pt"
    save_checkpoint(p, net, {"input_size": [32, 32], "view": "image"})
    model, _ = load_checkpoint(p)
    assert model.outputs == 2
    imgs = np.random.default_rng(0).integers(0, 255, (2, 32, 32, 3), np.uint8)
    ref, ort = Segmenter(p, backend="torch"), Segmenter(p, backend="onnx")
    assert ref.has_rows and ort.has_rows
    np.testing.assert_allclose(ort.predict(imgs, ROWS), ref.predict(imgs, ROWS), atol=1e-4)
    assert np.abs(ref.predict(imgs, ROWS) - ref.predict(imgs)).max() > 1e-3  # two different channels
    with pytest.raises(ValueError, match="output channel 2"):
        ref.predict(imgs, 2)
    both = ort.predict(imgs, None)  # every output of one pass
    assert both.shape == (2, 2, 32, 32)
    np.testing.assert_allclose(both[:, ROWS], ort.predict(imgs, ROWS), atol=1e-6)
    # a checkpoint written before the key: one output
    ck = torch.load(p, weights_only=True)
    one = UNet(2, 4)
    ck.update(state={k: v.half() for k, v in one.state_dict().items()})
    del ck["outputs"]
    torch.save(ck, tmp_path / "old.pt")
    old = Segmenter(tmp_path / "old.pt", backend="torch")
    assert not old.has_rows and old.model.outputs == 1


def test_opencv_backend_gives_the_row_lines(tmp_path):
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from optnav.perception.runtime.opencv_segmenter import OpenCVSegmenter
    from optnav.perception.network.unet import Segmenter, UNet, save_checkpoint

    torch.manual_seed(1)
    p = tmp_path / "two.pt"
    save_checkpoint(p, UNet(2, 4, outputs=2), {"input_size": [32, 32], "view": "image"})
    imgs = np.random.default_rng(1).integers(0, 255, (2, 32, 32, 3), np.uint8)
    cv = OpenCVSegmenter(p)
    np.testing.assert_allclose(cv.predict(imgs, ROWS), Segmenter(p, backend="torch").predict(imgs, ROWS), atol=1e-4)
    np.testing.assert_allclose(cv.predict(imgs, None)[:, ROWS], cv.predict(imgs, ROWS), atol=1e-6)


@pytest.mark.skipif(not (CRDLD / "train" / "image").is_dir(), reason="CRDLD folder absent")
def test_training_with_row_lines_learns_both_outputs(tmp_path):
    pytest.importorskip("torch")
    from optnav.perception.network.datasets import load_crdld
    from optnav.perception.network.train import train
    from optnav.perception.network.unet import load_checkpoint

    data = load_crdld(CRDLD / "train", size=(64, 64), limit=12)
    out = tmp_path / "rl.pt"
    res = train(data, data.subset(np.arange(len(data)) < 4), out, depth=2, width=4, epochs=2, batch=8, progress=False,
          aug_masks="lines", row_lines=True)
    model, meta = load_checkpoint(out)
    assert model.outputs == 2 and meta["row_lines"] is True
    from optnav.perception.network.train import PATH_SOURCES

    h = res["history"][meta["epoch"]]
    assert meta["path_from"] in PATH_SOURCES and meta["path_from"] == h["path_from"] and h["iou"] == max(h["iou_path_output"], h["iou_row_lines"])
    with pytest.raises(ValueError, match="row_lines needs aug_masks"):
        train(data, data, tmp_path / "x.pt", depth=2, width=4, epochs=1, progress=False, row_lines=True)


def test_selection_scores_both_paths_and_the_checkpoint_says_which(tmp_path):
    pytest.importorskip("torch")
    from optnav.perception.runtime.row_lines import predict_paths
    from optnav.perception.network.train import selection_scores
    from optnav.perception.network.unet import Segmenter, UNet, save_checkpoint

    rows, fits = _rows_prob([30.0, 100.0])
    truth = band_between_lines(fits, [12.0, 12.0], H, W)[0]
    wrong = np.zeros((H, W), np.float32)
    wrong[60:, :20] = 1.0
    prob = np.stack([wrong, rows])[None]
    sc = selection_scores(prob, truth[None])
    assert sc["row lines"]["iou"] > 0.9 and sc["path output"]["iou"] < 0.05
    assert list(selection_scores(prob[:, :1], truth[None])) == ["path output"]
    for path_from in ("row lines", "path output"):
        p = tmp_path / f"{path_from}.pt"
        save_checkpoint(p, UNet(2, 4, outputs=2), {"input_size": [W, H], "view": "image", "path_from": path_from})
        seg = Segmenter(p, backend="torch")
        both = np.stack([wrong, rows])
        seg.predict = lambda im, channel=0: np.repeat((both if channel is None else both[channel])[None], len(im), 0)  # noqa: B023 - used in this iteration
        assert seg.path_from == path_from
        got = predict_paths(seg, np.zeros((1, H, W, 3), np.uint8))[0]
        assert (got.source == "row lines") == (path_from == "row lines")
        assert _iou(got.mask, truth) > 0.9 if path_from == "row lines" else (got.mask == (wrong > 0.5)).all()


def test_loss_counts_the_row_line_output():
    torch = pytest.importorskip("torch")
    from optnav.perception.network.train import dice_bce, loss_fn

    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 2, 16, 16, generator=g)
    y = (torch.rand(2, 2, 16, 16, generator=g) > 0.5).float()
    flipped = y.clone()
    flipped[:, 1] = 1 - flipped[:, 1]
    assert float(loss_fn(logits, y)) == pytest.approx(float(dice_bce(logits[:, :1], y[:, :1]) + dice_bce(logits[:, 1:], y[:, 1:])))
    assert float(loss_fn(logits, flipped)) != pytest.approx(float(loss_fn(logits, y)))  # the row target enters
    assert float(loss_fn(logits[:, :1], y[:, :1])) == pytest.approx(float(dice_bce(logits[:, :1], y[:, :1])))


def test_cli_refuses_row_lines_without_moved_lines(tmp_path, capsys):
    from optnav.cli import main

    with pytest.raises(SystemExit) as e:
        main(["perception", "train", "--dataset", "crdld", "--out", str(tmp_path / "w.pt"), "--row-lines"])
    assert e.value.code == 2
    assert "--row-lines needs" in capsys.readouterr().err


def test_segment_command_uses_the_row_lines(tmp_path):
    """`perception segment` (ImageSegmenter) of a two-output checkpoint: the band between the
    predicted lines, at the image's own size — not the path output."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from optnav.perception.runtime.segment import ImageSegmenter
    from optnav.perception.network.unet import UNet, save_checkpoint

    torch.manual_seed(2)
    p = tmp_path / "two.pt"
    save_checkpoint(p, UNet(2, 4, outputs=2), {"input_size": [W, H], "view": "image"})
    seg = ImageSegmenter(p)
    rows, fits = _rows_prob([30.0, 100.0])
    outputs = lambda path, rows: lambda im, channel=0: np.stack([path, rows]) if channel is None else (rows if channel == ROWS else path)
    seg.net.predict = outputs(np.zeros((H, W), np.float32), rows)
    m = seg(np.zeros((2 * H, 2 * W, 3), np.uint8)).mask
    assert m.shape == (2 * H, 2 * W)
    truth = band_between_lines(fits, [12.0, 12.0], H, W)[0]
    small = m[1::2, 1::2]
    assert _iou(small, truth) > 0.9
    seg.net.predict = outputs(truth.astype(np.float32), np.zeros((H, W), np.float32))
    assert _iou(seg(np.zeros((2 * H, 2 * W, 3), np.uint8)).mask[1::2, 1::2], truth) > 0.9  # no lines: the path output


def test_broken_predicted_line_is_joined_and_the_band_reaches_up():
    """A row line with a 20-row gap: its pieces are one line again (the band is filled up to
    where both lines were seen), while a piece off the line's course is not joined."""
    from optnav.perception.network.datasets import join_collinear

    prob, fits = _rows_prob([30.0, 100.0])
    prob[60:80] = np.where(np.arange(W) < 64, 0.0, prob[60:80])  # the left line broken over rows 60-79
    mask, info = path_from_row_prob(prob)
    assert mask is not None and mask[40, 58:71].all()  # filled above the gap (the band spans 55-73 there)
    assert info["y_top"] / 4 < 30 and len(info["lines"]) == 2  # one left line, not two pieces
    a = np.stack([np.full(30, 10.0), np.arange(100, 70, -1.0)], 1)  # bottom piece x = 10, rows 100..71
    b = np.stack([np.full(30, 10.0), np.arange(50, 20, -1.0)], 1)  # the same course above a 20-row gap
    c = np.stack([np.full(30, 30.0), np.arange(50, 20, -1.0)], 1)  # 20 px off it
    assert len(join_collinear([a, b], 128, 40.0, 0.015)) == 1
    assert len(join_collinear([a, c], 128, 40.0, 0.015)) == 2
    assert len(join_collinear([a, b], 128, 10.0, 0.015)) == 2  # a gap wider than allowed
