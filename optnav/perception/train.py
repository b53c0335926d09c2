"""Training and evaluation of the path U-Net (CPU-friendly: small inputs, few threads).

Augmentation (batch-wise, on tensors): horizontal flip, per-channel gain (white balance),
brightness/contrast, Gaussian noise, and for perspective images a small random shift.
Loss: binary cross-entropy + soft Dice. Early stopping on validation IoU; the best
epoch's weights are kept (float16 checkpoint).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from optnav.perception.datasets import ImageSet
from optnav.perception.metrics import confusion, scores
from optnav.perception.unet import UNet, save_checkpoint, to_tensor


def augment(x: torch.Tensor, y: torch.Tensor, g: torch.Generator, shift: bool) -> tuple[torch.Tensor, torch.Tensor]:
    n = x.shape[0]
    flip = torch.rand(n, generator=g) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    y = torch.where(flip[:, None, None, None], y.flip(-1), y)
    gain = 1.0 + 0.15 * (2 * torch.rand(n, 3, 1, 1, generator=g) - 1)
    bright = 0.25 * (2 * torch.rand(n, 1, 1, 1, generator=g) - 1)
    contrast = 1.0 + 0.3 * (2 * torch.rand(n, 1, 1, 1, generator=g) - 1)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * contrast + mean * (1 + bright)
    x = x * gain + 0.02 * torch.randn(x.shape, generator=g)
    if shift:
        dx = int(torch.randint(-8, 9, (1,), generator=g))
        x, y = torch.roll(x, dx, dims=-1), torch.roll(y, dx, dims=-1)
    return x.clamp_(0, 1), y


def dice_bce(logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    p = torch.sigmoid(logits)
    inter = (p * y).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (p.sum(dim=(1, 2, 3)) + y.sum(dim=(1, 2, 3)) + 1)
    return F.binary_cross_entropy_with_logits(logits, y) + dice.mean()


@torch.inference_mode()
def predict(model: UNet, images: np.ndarray, batch: int = 32) -> np.ndarray:
    model.eval()
    out = [torch.sigmoid(model(to_tensor(images[i : i + batch])))[:, 0].numpy() for i in range(0, len(images), batch)]
    return np.concatenate(out)


def train(
    train_set: ImageSet,
    val_set: ImageSet,
    out: Path,
    depth: int = 3,
    width: int = 8,
    epochs: int = 30,
    batch: int = 16,
    lr: float = 3e-3,
    patience: int = 5,
    seed: int = 0,
    threads: int = 1,
    max_minutes: float = 20.0,
    progress: bool = True,
    meta: dict | None = None,
) -> dict:
    """Train a U-Net, keep the best validation-IoU epoch in ``out`` (checkpoint file). Returns history."""
    from tqdm import tqdm

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    h, w = train_set.images.shape[1:3]
    model = UNet(depth, width)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * int(np.ceil(len(train_set) / batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    X = to_tensor(train_set.images)
    Y = torch.from_numpy(train_set.masks[:, None].astype(np.float32))
    best, best_epoch, history, bad = -1.0, -1, [], 0
    t_start = time.time()
    bar = tqdm(range(epochs), desc="train U-Net", disable=not progress, unit="epoch")
    for ep in bar:
        model.train()
        perm = torch.randperm(len(X), generator=g)
        losses = []
        for i in range(0, len(X), batch):
            idx = perm[i : i + batch]
            xb, yb = augment(X[idx], Y[idx], g, shift=train_set.view == "image")
            loss = dice_bce(model(xb), yb)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
        prob = predict(model, val_set.images)
        val = scores(confusion(prob > 0.5, val_set.masks))
        history.append({"epoch": ep, "loss": float(np.mean(losses)), **{k: round(v, 4) for k, v in val.items()}})
        bar.set_postfix(loss=f"{np.mean(losses):.3f}", val_iou=f"{val['iou']:.3f}")
        if val["iou"] > best:
            best, best_epoch, bad = val["iou"], ep, 0
            info = dict(meta or {}, input_size=[int(w), int(h)], view=train_set.view, val_iou=val["iou"],
                        val_f1=val["f1"], epoch=ep, seed=seed, depth=depth, width=width)
            save_checkpoint(out, model, info)
        else:
            bad += 1
            if bad >= patience:
                break
        if (time.time() - t_start) / 60 > max_minutes:
            break
    return {"best_val_iou": best, "best_epoch": best_epoch, "history": history, "minutes": (time.time() - t_start) / 60}
