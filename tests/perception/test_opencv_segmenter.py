"""perception.backend = "opencv": the shipped U-Net on cv2.dnn gives PyTorch's probabilities."""

import numpy as np
import pytest

from optnav.config import ConfigError, validate
from optnav.models.camera import CameraConfig
from optnav.perception.config import DEFAULT_WEIGHTS, PerceptionConfig
from optnav.perception.runtime.pipeline import PathPerception, cached_segmenter
from optnav.sim2d.camera import SyntheticCamera
from optnav.sim2d.layouts import row_layout


@pytest.fixture(scope="module")
def views():
    cam = SyntheticCamera(row_layout(n_rows=6, weed_density=3.0, seed=1), seed=2)
    bev = PathPerception(CameraConfig(), PerceptionConfig(backend="torch")).to_path.bev
    return np.stack([bev.warp(cam.render(x, 2.5 * 0.97 + dy, yaw)[0]) for x, dy, yaw in [(4.0, 0.0, 0.0), (8.0, 0.15, 0.1), (12.0, -0.1, -0.12)]])


def test_opencv_backend_matches_torch(views):
    w = str(DEFAULT_WEIGHTS["synthetic"])
    torch_seg, cv_seg = cached_segmenter(w, 1, "torch"), cached_segmenter(w, 1, "opencv")
    assert type(cv_seg).__name__ == "OpenCVSegmenter"
    pt, pc = torch_seg.predict(views), cv_seg.predict(views)
    assert pc.shape == pt.shape == (3, 128, 96) and pc.dtype == np.float32
    np.testing.assert_allclose(pc, pt, atol=1e-4)
    assert np.array_equal(pc > 0.5, pt > 0.5)
    assert 0.1 < (pc > 0.5).mean() < 0.9  # a path was found, not a blank
    np.testing.assert_allclose(cv_seg.predict(views[1]), pt[1], atol=1e-4)  # one image, as the pipeline calls it
    with pytest.raises(ValueError, match="trained on"):
        cv_seg.predict(np.zeros((10, 10, 3), np.uint8))


def test_backend_key_is_validated():
    assert PerceptionConfig().backend == "opencv"
    with pytest.raises(ConfigError, match="backend"):
        validate(PerceptionConfig, {"backend": "tensorrt"}, "perception")


def test_opencv_backend_matches_torch_with_downsample(views, tmp_path):
    """A downsample-2 U-Net (area pooling in, bilinear logits out) on cv2.dnn, ONNX Runtime and
    torch: the same full-resolution probabilities, not the downsample-1 net's."""
    torch = pytest.importorskip("torch")
    from optnav.perception.runtime.opencv_segmenter import OpenCVSegmenter
    from optnav.perception.network.unet import Segmenter, UNet, save_checkpoint

    torch.manual_seed(3)
    m = UNet(depth=4, width=4, downsample=2).train()
    for bn in m.modules():
        if isinstance(bn, torch.nn.BatchNorm2d):
            bn.momentum = None  # running statistics = this batch's, so the logits are not flat
    with torch.no_grad():
        m(torch.from_numpy(views.transpose(0, 3, 1, 2).astype(np.float32) / 255))
        m.head.weight.mul_(5.0)
    p = tmp_path / "ds2.pt"
    save_checkpoint(p, m.eval(), {"input_size": [96, 128], "view": "birdseye"})
    cv_seg, pt_seg = OpenCVSegmenter(p), Segmenter(p, backend="torch")
    assert cv_seg.model.downsample == 2
    pt, pc = pt_seg.predict(views), cv_seg.predict(views)
    assert pc.shape == pt.shape == (3, 128, 96)
    assert pt.max() - pt.min() > 0.3  # probabilities that vary over the view
    np.testing.assert_allclose(pc, pt, atol=1e-4)
    np.testing.assert_allclose(cv_seg.predict(views[2]), pt[2], atol=1e-4)
    if __import__("importlib").util.find_spec("onnxruntime"):
        np.testing.assert_allclose(Segmenter(p, backend="onnx").predict(views), pt, atol=1e-4)
    full = UNet(depth=4, width=4).eval()
    full.load_state_dict(m.state_dict())
    save_checkpoint(tmp_path / "ds1.pt", full, {"input_size": [96, 128], "view": "birdseye"})
    assert np.abs(OpenCVSegmenter(tmp_path / "ds1.pt").predict(views) - pc).max() > 0.05  # the downsample matters
