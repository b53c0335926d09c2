"""U-Net: shapes, checkpoints, bad input, a tiny training run, and the shipped checkpoint."""


import numpy as np
import pytest
from repo_paths import ROOT

torch = pytest.importorskip("torch")

from optnav.models.camera import CameraConfig  # noqa: E402

from optnav.perception.config import PerceptionConfig  # noqa: E402
from optnav.perception.network.datasets import ImageSet  # noqa: E402
from optnav.sim2d.datasets import make_sample  # noqa: E402
from optnav.perception.network.unet import Segmenter, UNet, load_checkpoint, save_checkpoint, to_tensor  # noqa: E402

SHIPPED = ROOT / "optnav" / "perception" / "checkpoints" / "unet_small.pt"


def test_shapes_and_divisibility():
    m = UNet(depth=3, width=4).eval()
    with torch.inference_mode():
        assert m(torch.zeros(2, 3, 64, 48)).shape == (2, 1, 64, 48)
    with pytest.raises(ValueError, match="divisible by 8"):
        m(torch.zeros(1, 3, 60, 48))
    with pytest.raises(ValueError, match="depth"):
        UNet(depth=0)
    with pytest.raises(ValueError, match="expected"):
        to_tensor(np.zeros((10, 10), np.uint8))


def test_checkpoint_round_trip_and_bad_files(tmp_path):
    m = UNet(depth=2, width=4).eval()
    p = tmp_path / "w.pt"
    save_checkpoint(p, m, {"input_size": [32, 32], "view": "birdseye"})
    m2, meta = load_checkpoint(p)
    x = torch.rand(1, 3, 32, 32)
    with torch.inference_mode():
        assert torch.allclose(m(x), m2(x), atol=5e-2)  # float16 storage
    assert meta["input_size"] == [32, 32]
    with pytest.raises(ValueError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"hello": 1}, other)
    with pytest.raises(ValueError, match="not an optnav U-Net"):
        load_checkpoint(other)
    seg = Segmenter(p)
    with pytest.raises(ValueError, match="trained on 32x32"):
        seg.predict(np.zeros((40, 32, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8 RGB"):
        seg.predict(np.zeros((32, 32, 4), np.uint8))
    assert seg.predict(np.zeros((32, 32, 3), np.uint8)).shape == (32, 32)


def _bev_samples(n, split, seed):
    from optnav.perception.runtime.birdseye import BirdsEyeView
    from optnav.models.camera import CameraModel

    bev = BirdsEyeView.from_config(CameraModel.from_config(CameraConfig()), PerceptionConfig())
    ims, ms = [], []
    for i in range(n):
        img, mask, _ = make_sample(seed + i, split, CameraConfig())
        ims.append(bev.warp(img))
        ms.append(bev.warp(mask.astype(np.uint8) * 255, nearest=True) > 127)
    return ImageSet(np.stack(ims), np.stack(ms), [str(i) for i in range(n)], "birdseye")


def test_tiny_training_learns_and_checkpoints(tmp_path):
    from optnav.perception.network.train import train

    data = _bev_samples(12, "train", 100)
    out = tmp_path / "tiny.pt"
    res = train(data, data, out, depth=2, width=4, epochs=8, batch=4, lr=1e-2, patience=20, threads=1, progress=False)
    assert out.is_file()
    h = res["history"]
    assert len(h) == 8
    assert min(e["loss"] for e in h[-3:]) < 0.85 * h[0]["loss"]
    assert res["best_epoch"] == max(range(8), key=lambda i: h[i]["iou"])  # kept the best validation IoU
    _, meta = load_checkpoint(out)
    assert meta["input_size"] == [96, 128] and meta["view"] == "birdseye"


@pytest.mark.skipif(not SHIPPED.is_file(), reason="shipped checkpoint not present")
def test_shipped_checkpoint_segments_heldout_conditions():
    """Fresh renders with the held-out (strongest shadows, densest weeds) conditions."""
    from optnav.perception.network.metrics import segmentation_metrics

    seg = Segmenter(SHIPPED)
    data = _bev_samples(12, "heldout", 9000)
    pred = seg.predict(data.images) > 0.5
    s = segmentation_metrics(pred, data.masks)
    assert s["iou"] > 0.7 and s["f1"] > 0.8


@pytest.mark.skipif(not SHIPPED.is_file(), reason="shipped checkpoint not present")
def test_pipeline_with_unet_and_wrong_image():
    from optnav.perception.runtime.pipeline import PathPerception

    pipe = PathPerception()
    img, _, _ = make_sample(4242, "train", CameraConfig())
    r = pipe.process(img)
    assert set(r.timings) >= {"warp_ms", "unet_ms", "edges_fit_ms"}
    with pytest.raises(ValueError, match="camera image"):
        pipe.process(np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(ValueError, match="does not exist"):
        PathPerception(weights="/nonexistent/w.pt")


def test_dsres_block_round_trip_and_old_checkpoints(tmp_path):
    m = UNet(depth=2, width=4, block="dsres").eval()
    p = tmp_path / "ds.pt"
    save_checkpoint(p, m, {"input_size": [32, 32], "view": "image"})
    m2, _ = load_checkpoint(p)
    assert m2.block == "dsres" and any(mod.groups > 1 for mod in m2.modules() if isinstance(mod, torch.nn.Conv2d))
    # a checkpoint from before the block choice (no "block" key) loads as the double-conv U-Net
    old = UNet(depth=2, width=4)
    ck = {"format": "optnav-unet-1", "depth": 2, "width": 4, "state": old.state_dict(), "meta": {}}
    torch.save(ck, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt")[0].block == "double"
    with pytest.raises(ValueError, match="block"):
        UNet(block="vgg")


@pytest.mark.parametrize("block", ["double", "dsres"])
def test_onnx_backend_matches_torch(tmp_path, block):
    pytest.importorskip("onnxruntime")
    torch.manual_seed(0)
    m = UNet(depth=2, width=4, block=block)
    m.train()
    m(torch.rand(4, 3, 32, 48))  # move the BN running statistics off their defaults
    p = tmp_path / "w.pt"
    save_checkpoint(p, m.eval(), {"input_size": [48, 32], "view": "birdseye"})
    imgs = np.random.default_rng(0).integers(0, 256, (3, 32, 48, 3), dtype=np.uint8)
    ref = Segmenter(p, backend="torch")
    ort = Segmenter(p, backend="onnx")
    assert (ref.backend, ort.backend, Segmenter(p).backend) == ("torch", "onnx", "onnx")
    np.testing.assert_allclose(ort.predict(imgs), ref.predict(imgs), atol=1e-5)
    np.testing.assert_allclose(ort.predict(imgs[0]), ref.predict(imgs[0]), atol=1e-5)
    with pytest.raises(ValueError, match="backend"):
        Segmenter(p, backend="tensorrt")


def _moved_bn(model, shape):
    """``model`` with its BN running statistics moved off their defaults, in eval mode, and its
    head scaled up so the logits vary over several units (a random net's are nearly flat)."""
    model.train()
    for bn in model.modules():
        if isinstance(bn, torch.nn.BatchNorm2d):
            bn.momentum = None  # running statistics = this one batch's
    with torch.no_grad():
        model(_structured(4, *shape, 99))
        model.head.weight.mul_(5.0)
    return model.eval()


def _structured(n, h, w, seed):
    """(n, 3, h, w) in [0, 1]: smooth blobs plus a sharp vertical edge at an odd column (sub-block detail)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.nn.functional.interpolate(torch.rand(n, 3, h // 8, w // 8, generator=g), size=(h, w), mode="bilinear")
    x[..., : w // 3 + 1] *= 0.3
    return x


def test_downsample_runs_the_unet_on_the_area_pooled_image_and_upsamples_bilinearly():
    """downsample 2 = the same weights at downsample 1 on the 2×2-area-pooled image, logits resized
    by OpenCV's bilinear (half-pixel centres): an independent reference that a shifted, nearest or
    align_corners=True up-sampling, or an ignored downsample, does not meet."""
    import cv2

    torch.manual_seed(1)
    m = _moved_bn(UNet(depth=2, width=4, downsample=2), (32, 48))
    inner = UNet(depth=2, width=4).eval()
    inner.load_state_dict(m.state_dict())
    x = _structured(2, 32, 48, 0)
    with torch.inference_mode():
        out = m(x)[:, 0].numpy()
        low = inner(torch.nn.functional.avg_pool2d(x, 2))[:, 0].numpy()
        full = inner(x)[:, 0].numpy()
    assert out.shape == (2, 32, 48) and low.shape == (2, 16, 24)
    assert out.max() - out.min() > 3.0  # logits that vary: the checks below mean something
    ref = np.stack([cv2.resize(a, (48, 32), interpolation=cv2.INTER_LINEAR) for a in low])
    np.testing.assert_allclose(out, ref, atol=1e-4)
    assert np.abs(out - full).max() > 0.3  # not the full-resolution net
    for axis in (1, 2):  # a one-pixel shift either way is seen
        assert np.abs(out - np.roll(ref, 1, axis=axis))[:, 1:, 1:].max() > 0.1
    nearest = np.repeat(np.repeat(low, 2, axis=1), 2, axis=2)
    assert np.abs(out - nearest).max() > 0.1
    with pytest.raises(ValueError, match="divisible by 8"):
        m(torch.zeros(1, 3, 36, 48))  # 36 is a multiple of 2^depth = 4, not of 2 x 4
    for bad in (0, 9, 1.5, True):
        with pytest.raises(ValueError, match="downsample"):
            UNet(depth=2, width=4, downsample=bad)


def test_downsample_checkpoint_round_trip_and_default(tmp_path):
    torch.manual_seed(2)
    m = _moved_bn(UNet(depth=2, width=4, downsample=2), (32, 48))
    p = tmp_path / "ds2.pt"
    save_checkpoint(p, m, {"input_size": [48, 32], "view": "birdseye"})
    m2, meta = load_checkpoint(p)
    assert m2.downsample == 2 and meta["downsample"] == 2
    x = torch.rand(1, 3, 32, 48)
    with torch.inference_mode():
        assert torch.allclose(m(x), m2(x), atol=5e-2)  # float16 storage
    assert load_checkpoint(_save_plain(tmp_path))[0].downsample == 1  # no key: full resolution
    ck = torch.load(p, weights_only=True)
    ck["downsample"] = 0
    torch.save(ck, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="downsample = 0"):
        load_checkpoint(tmp_path / "bad.pt")


def _save_plain(tmp_path):
    old = UNet(depth=2, width=4)
    ck = {"format": "optnav-unet-1", "depth": 2, "width": 4, "state": old.state_dict(), "meta": {}}
    torch.save(ck, tmp_path / "plain.pt")
    return tmp_path / "plain.pt"


@pytest.mark.parametrize("downsample", [1, 2])
def test_onnx_backend_matches_torch_with_downsample(tmp_path, downsample):
    pytest.importorskip("onnxruntime")
    torch.manual_seed(3)
    m = _moved_bn(UNet(depth=2, width=4, downsample=downsample), (32, 48))
    p = tmp_path / "w.pt"
    save_checkpoint(p, m, {"input_size": [48, 32], "view": "birdseye"})
    imgs = (_structured(3, 32, 48, 1).permute(0, 2, 3, 1).numpy() * 255).astype(np.uint8)
    ref, ort = Segmenter(p, backend="torch"), Segmenter(p, backend="onnx")
    assert ref.model.downsample == ort.model.downsample == downsample
    pt, po = ref.predict(imgs), ort.predict(imgs)
    assert po.shape == (3, 32, 48) and pt.min() < 0.2 and pt.max() > 0.8  # probabilities that vary
    np.testing.assert_allclose(po, pt, atol=1e-4)
    np.testing.assert_allclose(ort.predict(imgs[1]), pt[1], atol=1e-4)


def test_train_downsample_records_it_and_checks_the_size(tmp_path):
    from optnav.perception.network.train import train

    data = _bev_samples(4, "train", 200)
    out = tmp_path / "ds.pt"
    res = train(data, data, out, depth=2, width=4, downsample=2, epochs=1, batch=4, threads=1, progress=False)
    m, meta = load_checkpoint(out)
    assert m.downsample == 2 and meta["downsample"] == 2 and meta["input_size"] == [96, 128]
    assert len(res["history"]) == 1
    with pytest.raises(ValueError, match="96x128 px: .* multiples of downsample x 2\\^depth = 128"):
        train(data, data, tmp_path / "no.pt", depth=4, width=4, downsample=8, epochs=1, progress=False)
    assert not (tmp_path / "no.pt").exists()
