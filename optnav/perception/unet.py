"""U-Net for path segmentation (PyTorch), configurable depth and width.

Encoder: ``depth`` stages of (conv3×3-BN-ReLU)×2 + 2×2 max-pool, channels ``width · 2^k``;
decoder: bilinear up-sampling (as in the paper's FCN), concatenation with the skip, the same
double conv; a 1×1 conv gives one logit per pixel (path vs not). Input (N, 3, H, W) float in
[0, 1]; H and W must be divisible by 2^depth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from optnav.files import atomic_path


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    def __init__(self, depth: int = 3, width: int = 8, in_channels: int = 3):
        super().__init__()
        if not 1 <= depth <= 6:
            raise ValueError(f"U-Net depth = {depth}: allowed 1..6")
        if not 1 <= width <= 256:
            raise ValueError(f"U-Net width = {width}: allowed 1..256")
        self.depth, self.width = depth, width
        ch = [width * 2**k for k in range(depth + 1)]
        self.enc = nn.ModuleList([_block(in_channels, ch[0])] + [_block(ch[k], ch[k + 1]) for k in range(depth)])
        self.dec = nn.ModuleList([_block(ch[k + 1] + ch[k], ch[k]) for k in reversed(range(depth))])
        self.head = nn.Conv2d(ch[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m = 2**self.depth
        if x.shape[-1] % m or x.shape[-2] % m:
            raise ValueError(f"U-Net input {tuple(x.shape[-2:])}: height and width must be divisible by {m}")
        skips = []
        for k, enc in enumerate(self.enc):
            x = enc(x if k == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        x = skips.pop()
        for dec in self.dec:
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="bilinear", align_corners=False)
            x = dec(torch.cat([x, s], dim=1))
        return self.head(x)


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(N, H, W, 3) or (H, W, 3) uint8 RGB → (N, 3, H, W) float32 in [0, 1]."""
    a = np.asarray(images)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3:
        raise ValueError(f"images of shape {a.shape}: expected (H, W, 3) or (N, H, W, 3) RGB")
    return torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2))).float().div_(255.0)


CHECKPOINT_KEYS = ("format", "depth", "width", "state")  # what load_checkpoint needs ("meta" is optional)


def save_checkpoint(path: Path, model: UNet, meta: dict) -> None:
    """Weights in float16 (small file) + architecture + metadata, written atomically: a training
    killed mid-save leaves the previous best checkpoint whole (:func:`optnav.files.atomic_path`)."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"format": "optnav-unet-1", "depth": model.depth, "width": model.width, "state": state, "meta": meta}, tmp)


def load_checkpoint(path: str | Path) -> tuple[UNet, dict]:
    """Load a checkpoint written by :func:`save_checkpoint`; clear errors for missing/corrupt files."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"weights file '{p}' does not exist")
    try:
        ck = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a corrupt file
        raise ValueError(f"weights file '{p}' is not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(ck, dict) or ck.get("format") != "optnav-unet-1":
        raise ValueError(f"weights file '{p}' is not an optnav U-Net checkpoint")
    missing = [k for k in CHECKPOINT_KEYS if k not in ck]
    if missing:
        raise ValueError(f"weights file '{p}' lacks {', '.join(repr(k) for k in missing)} (an incomplete optnav U-Net checkpoint)")
    if not isinstance(ck["state"], dict) or not isinstance(ck.get("meta", {}), dict):
        raise ValueError(f"weights file '{p}': 'state' and 'meta' must be tables (a damaged optnav U-Net checkpoint)")
    if any(isinstance(ck[k], bool) or not isinstance(ck[k], int) for k in ("depth", "width")):
        raise ValueError(f"weights file '{p}': depth = {ck['depth']!r} and width = {ck['width']!r} must be integers")
    model = UNet(ck["depth"], ck["width"])
    try:
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ck["state"].items()})
    except (RuntimeError, AttributeError) as exc:
        raise ValueError(f"weights file '{p}' does not match its U-Net architecture: {str(exc).splitlines()[0]}") from None
    model.eval()
    return model, dict(ck.get("meta", {}))


class Segmenter:
    """Inference wrapper: RGB uint8 image(s) at the trained input size → path probability."""

    def __init__(self, weights: str | Path, threads: int | None = 1):
        # one intra-op thread by default: on a shared 2-core CPU, two threads measured
        # 5-25x slower per frame (they wait on each other); None leaves torch's setting
        if threads:
            torch.set_num_threads(threads)
        self.model, self.meta = load_checkpoint(weights)
        self.input_size = tuple(self.meta.get("input_size", (0, 0)))  # (width, height)
        self.view = self.meta.get("view", "birdseye")

    def check(self, image: np.ndarray) -> None:
        a = np.asarray(image)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"image of shape {a.shape} and dtype {a.dtype}: expected (H, W, 3) uint8 RGB")
        if self.input_size[0] and (a.shape[1], a.shape[0]) != self.input_size:
            raise ValueError(
                f"image is {a.shape[1]}x{a.shape[0]} px; the network was trained on {self.input_size[0]}x{self.input_size[1]}"
            )

    @torch.inference_mode()
    def predict(self, images: np.ndarray) -> np.ndarray:
        """(H, W, 3) or (N, H, W, 3) uint8 → probabilities (H, W) or (N, H, W) float32."""
        single = np.asarray(images).ndim == 3
        if single:
            self.check(images)
        prob = torch.sigmoid(self.model(to_tensor(images)))[:, 0].numpy()
        return prob[0] if single else prob
