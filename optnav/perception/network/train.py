"""Training and evaluation of the path U-Net (CPU-friendly: small inputs, few threads).

Augmentation per sample with albumentations (:mod:`optnav.perception.network.augment`: geometry,
colour and light, shadows, blur, noise, JPEG). Loss: binary cross-entropy + soft Dice
(Milletari et al. 2016). AdamW with a one-cycle learning rate. Early stopping on the
validation (model-selection) IoU; the best epoch's weights are kept (float16 checkpoint).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from optnav.perception.network.augment import augment_batch, make_augment
from optnav.perception.network.datasets import ImageSet
from optnav.perception.network.metrics import confusion, scores
from optnav.perception.runtime.row_lines import ROW_LINE_WIDTH, ROWS, path_estimates
from optnav.perception.network.unet import UNet, save_checkpoint, to_tensor


def dice_bce(logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    p = torch.sigmoid(logits)
    inter = (p * y).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (p.sum(dim=(1, 2, 3)) + y.sum(dim=(1, 2, 3)) + 1)
    return F.binary_cross_entropy_with_logits(logits, y) + dice.mean()


def loss_fn(logits: torch.Tensor, y: torch.Tensor, n_rows: int | None = None) -> torch.Tensor:
    """:func:`dice_bce` of each output channel (path; row lines), summed: (N, C, H, W) logits and
    targets. ``n_rows``: only the first ``n_rows`` samples have a row-line target (mixed training:
    the synthetic renders that follow have none); the path channel counts every sample."""
    loss = dice_bce(logits[:, :1], y[:, :1])
    if n_rows != 0:  # [:None]: every sample
        loss = sum((dice_bce(logits[:n_rows, c : c + 1], y[:n_rows, c : c + 1]) for c in range(1, logits.shape[1])), loss)
    return loss


@torch.inference_mode()
def predict(model: UNet, images: np.ndarray, batch: int = 32) -> np.ndarray:
    """(N, H, W, 3) uint8 → (N, outputs, H, W) probabilities."""
    model.eval()
    out = [torch.sigmoid(model(to_tensor(images[i : i + batch]))).numpy() for i in range(0, len(images), batch)]
    return np.concatenate(out)


PATH_SOURCES = ("path output", "row lines")


def selection_scores(prob: np.ndarray, masks: np.ndarray) -> dict[str, dict]:
    """Table-1 scores of each way a checkpoint can give the path (:data:`PATH_SOURCES`): the path
    output thresholded at 0.5, and, with a row-line output, the path derived from the predicted
    lines (:mod:`optnav.perception.runtime.row_lines`; the path output where they give none)."""
    out = {"path output": scores(confusion(prob[:, 0] > 0.5, masks))}
    if prob.shape[1] > ROWS:
        out["row lines"] = scores(confusion(np.stack([e.mask for e in path_estimates(prob[:, 0], prob[:, ROWS])]), masks))
    return out


def train(
    train_set: ImageSet,
    val_set: ImageSet,
    out: Path,
    depth: int = 3,
    width: int = 8,
    block: str = "double",
    downsample: int = 1,
    epochs: int = 30,
    batch: int = 16,
    lr: float = 3e-3,
    patience: int = 5,
    seed: int = 0,
    threads: int = 1,
    max_minutes: float = 20.0,
    progress: bool = True,
    meta: dict | None = None,
    aug_masks: str = "warp",
    min_scale: float = 0.95,
    centre: float = 0.0,
    row_lines: bool = False,
    mix: ImageSet | None = None,
    mix_share: float = 0.2,
    ema: float = 0.0,
) -> dict:
    """Train a U-Net, keep the best validation-IoU epoch in ``out`` (checkpoint file). Returns history.

    ``downsample`` = d: the network pools its input by d inside and up-samples its logits back
    (:class:`optnav.perception.network.unet.UNet`), so images, masks and the loss stay at full resolution.

    ``aug_masks``: ``"warp"`` moves the path mask with the image; ``"lines"`` (CRDLD, a set with
    ``lines``) moves the labelled row lines and derives the path mask again after the geometry
    (:func:`optnav.perception.network.augment.augment_batch`; the geometry's border is then black, not
    mirrored). ``min_scale``: the smallest zoom of the
    perspective view's augmentation (< 1 zooms out). ``centre`` (with ``"lines"``): the share of
    samples shifted so that a row line lies within ±3 % of the width of the bottom centre.

    ``row_lines`` (with ``"lines"``): a second output learns the labelled row lines (drawn
    :data:`optnav.perception.runtime.row_lines.ROW_LINE_WIDTH` of the width wide; loss: the same BCE +
    Dice, added). Each epoch is then scored both on its path output and on the path derived from
    its predicted lines (:func:`selection_scores`); the better of the two is the epoch's
    selection IoU, and the checkpoint records which (``path_from``), so `eval` scores that one.

    ``mix`` (an :class:`ImageSet` of the same size and view, e.g.
    :func:`optnav.perception.network.datasets.synthetic_for_crdld`): mixed training — each epoch adds
    renders drawn afresh from ``mix`` (seeded, without replacement) so that they make up
    ``mix_share`` of its samples; they are augmented alike with their masks warped (they have
    no row lines: the row-line loss counts only the real samples).

    ``ema`` (0 < decay < 1; 0 = off): an exponential moving average of the weights and
    BatchNorm statistics, updated after every step (``torch.optim.swa_utils.AveragedModel``), is
    what each epoch scores and what the checkpoint keeps; the optimiser still trains the raw
    weights."""
    from tqdm import tqdm

    h, w = train_set.images.shape[1:3]
    _check_options(train_set, mix, h, w, depth, downsample, aug_masks, row_lines, centre, mix_share, ema)
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    model = UNet(depth, width, block=block, downsample=downsample, outputs=2 if row_lines else 1)
    avg = (torch.optim.swa_utils.AveragedModel(model, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(ema), use_buffers=True)
           if ema else None)
    kept = model if avg is None else avg.module  # the weights scored and saved
    batches = _Batches.make(train_set, mix, mix_share, seed, batch, aug_masks, min_scale, centre, row_lines, g)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * int(np.ceil((batches.n_real + batches.n_mix) / batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    best, best_epoch, history, bad = -1.0, -1, [], 0
    t_start = time.time()
    bar = tqdm(range(epochs), desc="train U-Net", disable=not progress, unit="epoch")
    for ep in bar:
        losses = _train_epoch(model, opt, sched, avg, batches)
        scored = selection_scores(predict(kept, val_set.images), val_set.masks)
        path_from = max(scored, key=lambda k: scored[k]["iou"])  # the checkpoint's path: whichever selects better
        val = scored[path_from]
        history.append({"epoch": ep, "loss": float(np.mean(losses)), **{k: round(v, 4) for k, v in val.items()},
                        "path_from": path_from, **{f"iou_{k.replace(' ', '_')}": round(v["iou"], 4) for k, v in scored.items()}})
        bar.set_postfix(loss=f"{np.mean(losses):.3f}", val_iou=f"{val['iou']:.3f}")
        if val["iou"] > best:
            best, best_epoch, bad = val["iou"], ep, 0
            info = dict(meta or {}, input_size=[int(w), int(h)], view=train_set.view, val_iou=val["iou"],
                        val_f1=val["f1"], epoch=ep, seed=seed, depth=depth, width=width, block=block,
                        val_images=len(val_set), train_images=len(train_set),
                        aug_masks=aug_masks, min_scale=min_scale, centre=centre, row_lines=row_lines,
                        path_from=path_from, **({"ema": ema} if ema else {}),
                        **({"mix_images": len(mix), "mix_share": mix_share, "mix_per_epoch": batches.n_mix} if mix is not None else {}))
            save_checkpoint(out, kept, info)
        else:
            bad += 1
            if bad >= patience:
                break
        if (time.time() - t_start) / 60 > max_minutes:
            break
    bar.close()
    return {"best_val_iou": best, "best_epoch": best_epoch, "history": history, "minutes": (time.time() - t_start) / 60}


def _check_options(train_set: ImageSet, mix: ImageSet | None, h: int, w: int, depth: int, downsample: int, aug_masks: str,
                   row_lines: bool, centre: float, mix_share: float, ema: float) -> None:
    """Refuse a combination of :func:`train`'s options before an epoch is spent."""
    if row_lines and aug_masks != "lines":
        raise ValueError("row_lines needs aug_masks = 'lines' (the row lines are drawn where the augmentation moved them)")
    if not 0.0 <= ema < 1.0:
        raise ValueError(f"ema = {ema}: the moving average's decay must lie in [0, 1) (0 = off)")
    m = downsample * 2**depth
    if h % m or w % m:
        raise ValueError(f"images are {w}x{h} px: width and height must be multiples of downsample x 2^depth = {m}")
    if aug_masks not in ("warp", "lines"):
        raise ValueError(f"aug_masks = {aug_masks!r}: expected 'warp' or 'lines'")
    if aug_masks == "lines" and train_set.lines is None:
        raise ValueError("aug_masks = 'lines' needs a set with labelled row lines (CRDLD)")
    if centre and aug_masks != "lines":
        raise ValueError(f"centre = {centre}: needs aug_masks = 'lines' (the shift is chosen from the row lines)")
    if mix is not None:
        if not 0.0 < mix_share < 1.0:
            raise ValueError(f"mix_share = {mix_share}: must lie strictly between 0 and 1")
        if mix.images.shape[1:3] != (h, w) or mix.view != train_set.view:
            raise ValueError(f"mixed set: {mix.images.shape[2]}x{mix.images.shape[1]} {mix.view} images, the training set's are {w}x{h} {train_set.view}")


@dataclass
class _Batches:
    """An epoch's augmented batches: the training set's samples, and with ``mix`` that epoch's renders."""

    train_set: ImageSet
    mix: ImageSet | None
    n_mix: int  # renders per epoch
    batch: int
    aug: Any
    lines: list | None  # the row lines the augmentation moves (aug_masks = 'lines')
    rows_width: float | None  # a row-line target this wide [px] (row_lines)
    centre: float
    rng: np.random.Generator  # the augmentation's choices
    rng_mix: np.random.Generator  # which renders an epoch draws
    g: torch.Generator  # the epoch's order

    @classmethod
    def make(cls, train_set: ImageSet, mix: ImageSet | None, mix_share: float, seed: int, batch: int, aug_masks: str,
             min_scale: float, centre: float, row_lines: bool, g: torch.Generator) -> "_Batches":
        w = train_set.images.shape[2]
        n_mix = 0 if mix is None else min(len(mix), int(round(mix_share / (1.0 - mix_share) * len(train_set))))
        rng_mix = np.random.default_rng([seed, 1])
        lines = train_set.lines if aug_masks == "lines" else None
        rows_width = ROW_LINE_WIDTH * w if row_lines else None
        rng = np.random.default_rng(seed)
        # moved lines are paired up again: a constant border shows no mirrored lines to pair
        aug = make_augment(train_set.view, seed, min_scale=min_scale, border="constant" if lines is not None else "reflect")
        return cls(train_set, mix, n_mix, batch, aug, lines, rows_width, centre, rng, rng_mix, g)

    @property
    def n_real(self) -> int:
        return len(self.train_set)

    def epoch(self):
        """Yield ``(x, y, n_rows)`` tensors per batch; ``n_rows``: how many samples lead with a row-line target (None: all)."""
        n_real, n_mix, ts, lines = self.n_real, self.n_mix, self.train_set, self.lines
        perm = torch.randperm(n_real + n_mix, generator=self.g).numpy()
        drawn = self.rng_mix.choice(len(self.mix), n_mix, replace=False) if n_mix else None  # this epoch's renders
        for i in range(0, len(perm), self.batch):
            idx = np.sort(perm[i : i + self.batch])
            idx, extra = idx[idx < n_real], drawn[idx[idx >= n_real] - n_real] if n_mix else None
            parts = [augment_batch(self.aug, ts.images[idx], ts.masks[idx], None if lines is None else [lines[j] for j in idx],
                                   centre=self.centre, rng=self.rng, rows_width=self.rows_width)] if len(idx) else []
            if n_mix and len(extra):
                syn = augment_batch(self.aug, self.mix.images[extra], self.mix.masks[extra])
                # no row lines on a render: a placeholder target the loss skips
                parts.append(syn if self.rows_width is None else (*syn, np.zeros_like(syn[1])))
            got = parts[0] if len(parts) == 1 else tuple(np.concatenate(a) for a in zip(*parts))
            xb, yb = to_tensor(got[0]), torch.from_numpy(np.stack(got[1:], axis=1).astype(np.float32))
            yield xb, yb, (len(idx) if n_mix else None)


def _train_epoch(model: UNet, opt, sched, avg, batches: _Batches) -> list[float]:
    """One pass over :meth:`_Batches.epoch`: a step of the optimiser, the schedule and the average per batch; the losses."""
    model.train()
    losses = []
    for xb, yb, n_rows in batches.epoch():
        loss = loss_fn(model(xb), yb, n_rows)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if avg is not None:
            avg.update_parameters(model)
        losses.append(float(loss.detach()))
    return losses
