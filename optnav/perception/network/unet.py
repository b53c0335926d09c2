"""U-Net for path segmentation (PyTorch), configurable depth, width and block.

Encoder: ``depth`` stages of a block + 2×2 max-pool, channels ``width · 2^k``; decoder:
bilinear up-sampling (as in the paper's FCN), concatenation with the skip, the same block; a
1×1 conv gives ``outputs`` logits per pixel: channel 0 the path (vs not); a CRDLD checkpoint
trained with ``--row-lines`` has a channel 1, the crop-row centre lines as the labels draw them
(:mod:`optnav.perception.runtime.row_lines` derives the path from them). Input (N, 3, H, W) float in
[0, 1]; H and W must be divisible by downsample · 2^depth.

``downsample`` = d > 1 runs the U-Net at 1/d of the input resolution: the input is reduced by
d×d average pooling (area) inside the network, and the logits are up-sampled bilinearly
(``align_corners=False``, the pooling's pixel-centre convention) back to (H, W). The caller
still gives and gets full-resolution images (the pipeline's Canny and boundary fits see
interpolated, sub-pixel boundaries), at ≈ 1/d² of the convolutions' cost. d = 1 is the plain
U-Net (checkpoints without the key).

Blocks: ``"double"`` — (conv3×3-BN-ReLU)×2, the original U-Net (Ronneberger et al. 2015);
``"dsres"`` — a residual block of two depthwise-separable 3×3 convs (MobileNet, Howard et al.
2017; residual shortcut, He et al. 2016), ~8× fewer multiply-adds per block at the same width,
so the network can be wider for the same CPU time. The first stage of ``"dsres"`` starts with
a full 3×3 conv (a depthwise conv over 3 RGB channels mixes nothing).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from optnav.files import atomic_path
from optnav.perception.runtime.row_lines import ROWS


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


def _sep(cin: int, cout: int, relu: bool = True) -> list[nn.Module]:
    """Depthwise 3×3 + pointwise 1×1, each with BN (the last ReLU optional)."""
    return [nn.Conv2d(cin, cin, 3, padding=1, groups=cin, bias=False), nn.BatchNorm2d(cin), nn.ReLU(inplace=True),
            nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout)] + ([nn.ReLU(inplace=True)] if relu else [])


class SepResBlock(nn.Module):
    """x → ReLU(sep(sep(x)) + shortcut(x)); shortcut = 1×1 conv + BN when the width changes."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.body = nn.Sequential(*_sep(cin, cout), *_sep(cout, cout, relu=False))
        self.short = nn.Identity() if cin == cout else nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + self.short(x))


def _stem(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         SepResBlock(cout, cout))


BLOCKS = ("double", "dsres")
MAX_DOWNSAMPLE = 8
MAX_OUTPUTS = 2  # path; path + row lines (channel ROWS)


class UNet(nn.Module):
    def __init__(self, depth: int = 3, width: int = 8, in_channels: int = 3, block: str = "double", downsample: int = 1,
                 outputs: int = 1):
        super().__init__()
        if isinstance(outputs, bool) or not isinstance(outputs, int) or not 1 <= outputs <= MAX_OUTPUTS:
            raise ValueError(f"U-Net outputs = {outputs!r}: allowed integers 1..{MAX_OUTPUTS}")
        if not 1 <= depth <= 6:
            raise ValueError(f"U-Net depth = {depth}: allowed 1..6")
        if not 1 <= width <= 256:
            raise ValueError(f"U-Net width = {width}: allowed 1..256")
        if block not in BLOCKS:
            raise ValueError(f"U-Net block = {block!r}: allowed {', '.join(BLOCKS)}")
        if isinstance(downsample, bool) or not isinstance(downsample, int) or not 1 <= downsample <= MAX_DOWNSAMPLE:
            raise ValueError(f"U-Net downsample = {downsample!r}: allowed integers 1..{MAX_DOWNSAMPLE}")
        self.depth, self.width, self.block, self.downsample, self.outputs = depth, width, block, downsample, outputs
        ch = [width * 2**k for k in range(depth + 1)]
        blk, first = (_block, _block) if block == "double" else (SepResBlock, _stem)
        self.enc = nn.ModuleList([first(in_channels, ch[0])] + [blk(ch[k], ch[k + 1]) for k in range(depth)])
        self.dec = nn.ModuleList([blk(ch[k + 1] + ch[k], ch[k]) for k in reversed(range(depth))])
        self.head = nn.Conv2d(ch[0], outputs, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) in [0, 1] → (N, outputs, H, W) logits (full input resolution for any downsample)."""
        m = self.downsample * 2**self.depth
        if x.shape[-1] % m or x.shape[-2] % m:
            raise ValueError(f"U-Net input {tuple(x.shape[-2:])}: height and width must be divisible by {m}")
        d = self.downsample
        full = x.shape[-2:]
        if d > 1:
            x = F.avg_pool2d(x, d)  # area reduction: low-res pixel i is the mean of input pixels d·i .. d·i + d - 1
        skips = []
        for k, enc in enumerate(self.enc):
            x = enc(x if k == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        x = skips.pop()
        for dec in self.dec:
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="bilinear", align_corners=False)
            x = dec(torch.cat([x, s], dim=1))
        x = self.head(x)
        if d > 1:  # align_corners=False maps low-res pixel centres to d·i + (d - 1)/2: where the pooling put them
            x = F.interpolate(x, size=full, mode="bilinear", align_corners=False)
        return x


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
    import io

    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        buf = io.BytesIO()  # serialised in memory, then written as plain bytes: a full disk is an OSError
        torch.save({"format": "optnav-unet-1", "depth": model.depth, "width": model.width, "block": model.block,
                    "downsample": model.downsample, "outputs": model.outputs, "state": state,
                    "meta": dict(meta, downsample=model.downsample)}, buf)
        tmp.write_bytes(buf.getbuffer())  # (torch's own zip writer on a full disk raises a RuntimeError)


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
    block = ck.get("block", "double")  # checkpoints written before the block choice are "double"
    if block not in BLOCKS:
        raise ValueError(f"weights file '{p}': block = {block!r} is not one of {', '.join(BLOCKS)}")
    ds = ck.get("downsample", 1)  # checkpoints written before the downsample option run at full resolution
    if isinstance(ds, bool) or not isinstance(ds, int) or not 1 <= ds <= MAX_DOWNSAMPLE:
        raise ValueError(f"weights file '{p}': downsample = {ds!r} must be an integer 1..{MAX_DOWNSAMPLE}")
    outputs = ck.get("outputs", 1)  # checkpoints written before the row-line output have the path only
    if isinstance(outputs, bool) or not isinstance(outputs, int) or not 1 <= outputs <= MAX_OUTPUTS:
        raise ValueError(f"weights file '{p}': outputs = {outputs!r} must be an integer 1..{MAX_OUTPUTS}")
    model = UNet(ck["depth"], ck["width"], block=block, downsample=ds, outputs=outputs)
    try:
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ck["state"].items()})
    except (RuntimeError, AttributeError) as exc:
        raise ValueError(f"weights file '{p}' does not match its U-Net architecture: {str(exc).splitlines()[0]}") from None
    model.eval()
    return model, dict(ck.get("meta", {}))


BACKENDS = ("auto", "onnx", "torch")


def check_channel(channel: int | None, outputs: int) -> None:
    """Refuse an output ``channel`` a checkpoint with ``outputs`` outputs does not have (None: all)."""
    if channel is not None and not 0 <= channel < outputs:
        raise ValueError(f"output channel {channel}: the checkpoint has {outputs} output(s)")


def onnx_bytes(model: UNet, input_size: tuple[int, int]) -> bytes:
    """``model`` exported in memory to ONNX (torch.onnx, batch axis dynamic) for (N, 3, height,
    width) float32 input at ``input_size`` = (width, height): what ONNX Runtime and cv2.dnn read."""
    import importlib.util
    import io
    import warnings

    if importlib.util.find_spec("onnx") is None:  # torch's exporter needs it; say which extra brings it
        raise ModuleNotFoundError("No module named 'onnx' (torch.onnx.export needs it)", name="onnx")
    buf = io.BytesIO()
    w, h = input_size
    with torch.inference_mode(), warnings.catch_warnings():  # the TorchScript exporter's deprecation / tracer notes
        warnings.simplefilter("ignore")
        torch.onnx.export(model, torch.zeros(1, 3, h, w), buf, dynamo=False, input_names=["image"], output_names=["logit"],
                          dynamic_axes={"image": {0: "n"}, "logit": {0: "n"}}, opset_version=17)
    return buf.getvalue()


def onnx_session(model: UNet, input_size: tuple[int, int], threads: int | None):
    """An ONNX Runtime session of ``model`` (:func:`onnx_bytes`); ``threads`` intra-op threads (None: ORT's default)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.inter_op_num_threads = 1
    if threads:
        opts.intra_op_num_threads = threads
    return ort.InferenceSession(onnx_bytes(model, input_size), opts, providers=["CPUExecutionProvider"])


class Segmenter:
    """Inference wrapper: RGB uint8 image(s) at the trained input size → path probability.

    ``backend``: ``"onnx"`` runs the network in ONNX Runtime (measured faster on this CPU:
    ``optnav bench perception --json``, key ``onnx_speedup``), ``"torch"`` in PyTorch;
    ``"auto"`` takes ONNX Runtime when it is installed and the checkpoint records its input
    size, else torch."""

    def __init__(self, weights: str | Path, threads: int | None = 1, backend: str = "auto"):
        # one intra-op thread by default: on a shared 2-core CPU, two threads measured
        # 5-25x slower per frame (they wait on each other); None leaves torch's setting
        if backend not in BACKENDS:
            raise ValueError(f"inference backend = {backend!r}: allowed {', '.join(BACKENDS)}")
        if threads:
            torch.set_num_threads(threads)
        self.model, self.meta = load_checkpoint(weights)
        self.input_size = tuple(self.meta.get("input_size", (0, 0)))  # (width, height)
        self.view = self.meta.get("view", "birdseye")
        if backend == "auto":
            import importlib.util

            backend = "onnx" if importlib.util.find_spec("onnxruntime") and all(self.input_size) else "torch"
        if backend == "onnx" and not all(self.input_size):
            raise ValueError(f"weights '{weights}' do not record their input size; the ONNX backend needs it (use torch)")
        self.backend = backend
        self.session = onnx_session(self.model, self.input_size, threads) if backend == "onnx" else None

    def check(self, image: np.ndarray) -> None:
        a = np.asarray(image)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"image of shape {a.shape} and dtype {a.dtype}: expected (H, W, 3) uint8 RGB")
        if self.input_size[0] and (a.shape[1], a.shape[0]) != self.input_size:
            raise ValueError(
                f"image is {a.shape[1]}x{a.shape[0]} px; the network was trained on {self.input_size[0]}x{self.input_size[1]}"
            )

    @property
    def has_rows(self) -> bool:
        """Whether the checkpoint also outputs the crop-row lines (channel :data:`ROWS`)."""
        return self.model.outputs > ROWS

    @property
    def path_from(self) -> str:
        """Where the checkpoint's path comes from: ``"row lines"`` (derived from its row-line
        output, :mod:`optnav.perception.runtime.row_lines`) or ``"path output"`` — what its model
        selection chose (``meta["path_from"]``; a two-output checkpoint without it: its lines;
        a path-only one: always its path output)."""
        return self.meta.get("path_from", "row lines") if self.has_rows else "path output"

    @torch.inference_mode()
    def logits(self, x: torch.Tensor, channel: int | None = 0) -> np.ndarray:
        """(N, 3, H, W) float in [0, 1] → (N, H, W) logits of output ``channel`` ((N, outputs, H, W)
        for None: every output of one pass), on the chosen backend."""
        out = self.session.run(None, {"image": x.numpy()})[0] if self.session is not None else self.model(x).numpy()
        return out if channel is None else out[:, channel]

    def predict(self, images: np.ndarray, channel: int | None = 0) -> np.ndarray:
        """(H, W, 3) or (N, H, W, 3) uint8 → probabilities (H, W) or (N, H, W) float32 of output
        ``channel`` (0: the path; :data:`ROWS`: the row lines, where :attr:`has_rows`; None: all
        outputs of one pass, (outputs, H, W) or (N, outputs, H, W))."""
        check_channel(channel, self.model.outputs)
        single = np.asarray(images).ndim == 3
        if single:
            self.check(images)
        logit = self.logits(to_tensor(images), channel)
        prob = (1.0 / (1.0 + np.exp(-logit))).astype(np.float32)
        return prob[0] if single else prob
