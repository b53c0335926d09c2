"""``perception train --ema DECAY``: the checkpoint keeps the moving average of the weights."""

import pytest

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    from optnav.perception.network.datasets import load_synthetic
    from optnav.sim2d.datasets import write_synthetic

    root = write_synthetic(tmp_path_factory.mktemp("syn") / "ds", 8, seed=4, progress=False)
    return load_synthetic(root)  # bird's-eye views, 96 x 128


def _saved_vs_init(small_set, tmp_path, ema: float) -> float:
    """Largest |saved − initial| weight after two epochs of 4 steps (one-cycle to lr 0.1)."""
    from optnav.perception.network.train import train
    from optnav.perception.network.unet import UNet, load_checkpoint

    out = tmp_path / f"ema{ema}.pt"
    train(small_set, small_set, out, depth=2, width=4, epochs=2, batch=2, lr=0.1, seed=3, progress=False, ema=ema)
    saved, meta = load_checkpoint(out)
    torch.manual_seed(3)  # train() seeds torch before it builds the network: the same initial weights
    init = UNet(2, 4).state_dict()
    assert (meta.get("ema") == ema) if ema else ("ema" not in meta)
    return max(float((v.float() - init[k].float()).abs().max()) for k, v in saved.state_dict().items()
               if v.dtype.is_floating_point and "running" not in k)


def test_checkpoint_holds_the_average_not_the_trained_weights(small_set, tmp_path):
    # the average starts at the weights after the first step (one-cycle: lr 0.1 / 25) and, at
    # decay 0.9999 over 8 steps, stays there; the raw weights move on at up to lr 0.1
    moved_raw = _saved_vs_init(small_set, tmp_path, 0.0)
    moved_avg = _saved_vs_init(small_set, tmp_path, 0.9999)
    assert moved_raw > 0.1
    assert moved_avg < 0.25 * moved_raw


def test_bad_decay_is_refused(small_set, tmp_path, capsys):
    from optnav.cli import main
    from optnav.perception.network.train import train

    with pytest.raises(ValueError, match="ema = 1.0"):
        train(small_set, small_set, tmp_path / "w.pt", depth=2, width=4, epochs=1, progress=False, ema=1.0)
    with pytest.raises(SystemExit) as e:
        main(["perception", "train", "--data", str(tmp_path), "--out", str(tmp_path / "w.pt"), "--ema", "1"])
    assert e.value.code == 2 and "--ema" in capsys.readouterr().err
    assert not (tmp_path / "w.pt").exists()
