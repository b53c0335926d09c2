"""Mixed real + synthetic training (``perception train --dataset crdld --mix DIR``)."""


import numpy as np
import pytest

from optnav.perception.network.datasets import synthetic_for_crdld
from repo_paths import CRDLD


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    from optnav.sim2d.datasets import write_synthetic

    return write_synthetic(tmp_path_factory.mktemp("syn") / "ds", 12, seed=5, progress=False)


def test_renders_at_the_crdld_size_keep_only_paths_holding_the_bottom_centre(renders):
    from optnav.perception.network.datasets import load_synthetic

    full = load_synthetic(renders, view="image")
    s = synthetic_for_crdld(renders, (64, 48))
    assert s.images.shape[1:] == (48, 64, 3) and s.masks.shape[1:] == (48, 64) and s.view == "image"
    assert len(s) + s.skipped == len(full) and len(s) > 0
    assert s.masks[:, -1, 31:33].any(axis=1).all()  # the bottom centre (W − 1)/2 = 31.5 lies in every kept path
    # the masks are the renders' own, resized: the path's share of the image is kept
    kept = [full.names.index(n) for n in s.names]
    assert np.allclose(s.masks.mean(axis=(1, 2)), full.masks[kept].mean(axis=(1, 2)), atol=0.02)


def test_loss_skips_the_row_target_of_samples_without_one():
    torch = pytest.importorskip("torch")
    from optnav.perception.network.train import dice_bce, loss_fn

    g = torch.Generator().manual_seed(1)
    logits = torch.randn(4, 2, 16, 16, generator=g)
    y = (torch.rand(4, 2, 16, 16, generator=g) > 0.5).float()
    z = y.clone()
    z[2:, 1] = 1 - z[2:, 1]  # the renders' (samples 2, 3) placeholder row targets changed: no effect
    assert float(loss_fn(logits, z, 2)) == pytest.approx(float(loss_fn(logits, y, 2)))
    z[:2, 1] = 1 - z[:2, 1]  # the real samples' row targets do count
    assert float(loss_fn(logits, z, 2)) != pytest.approx(float(loss_fn(logits, y, 2)))
    want = dice_bce(logits[:, :1], y[:, :1]) + dice_bce(logits[:2, 1:], y[:2, 1:])
    assert float(loss_fn(logits, y, 2)) == pytest.approx(float(want))
    assert float(loss_fn(logits, y, 0)) == pytest.approx(float(dice_bce(logits[:, :1], y[:, :1])))  # a batch of renders only


@pytest.mark.skipif(not (CRDLD / "train" / "image").is_dir(), reason="CRDLD folder absent")
def test_mixed_training_adds_the_share_of_renders_each_epoch(renders, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    import optnav.perception.network.train as T
    from optnav.perception.network.datasets import load_crdld
    from optnav.perception.network.unet import load_checkpoint

    data = load_crdld(CRDLD / "train", size=(64, 64), limit=12)
    mix = synthetic_for_crdld(renders, (64, 64))
    seen = []
    real_loss = T.loss_fn
    monkeypatch.setattr(T, "loss_fn", lambda lg, y, n_rows=None: (seen.append((len(y), n_rows)), real_loss(lg, y, n_rows))[1])
    T.train(data, data.subset(np.arange(len(data)) < 4), tmp_path / "m.pt", depth=2, width=4, epochs=2, batch=8,
            progress=False, aug_masks="lines", row_lines=True, mix=mix, mix_share=0.25)
    _, meta = load_checkpoint(tmp_path / "m.pt")
    assert meta["mix_per_epoch"] == 4 and meta["mix_share"] == 0.25  # 0.25 / 0.75 · 12 real images
    assert sum(n for n, _ in seen) == 2 * (12 + 4)  # every epoch: all real images and the drawn renders
    assert sum(r for _, r in seen) == 2 * 12  # the row-line loss counts the real ones only
    with pytest.raises(ValueError, match="mix_share"):
        T.train(data, data, tmp_path / "x.pt", depth=2, width=4, epochs=1, progress=False, mix=mix, mix_share=1.0)
    with pytest.raises(ValueError, match="mixed set"):
        T.train(data, data, tmp_path / "x.pt", depth=2, width=4, epochs=1, progress=False, mix=synthetic_for_crdld(renders, (32, 32)))


@pytest.mark.parametrize("extra, msg", [(["--dataset", "synthetic", "--data", "D", "--val", "V"], "--mix needs --dataset crdld"),
                                        (["--dataset", "crdld"], "not a synthetic set")])
def test_cli_refuses_a_bad_mix(tmp_path, capsys, extra, msg):
    from optnav.cli import main

    with pytest.raises(SystemExit) as e:
        main(["perception", "train", *extra, "--out", str(tmp_path / "w.pt"), "--mix", str(tmp_path)])
    assert e.value.code == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "w.pt").exists()
