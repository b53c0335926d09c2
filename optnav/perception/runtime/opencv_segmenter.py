"""The U-Net run by OpenCV's DNN module (``perception.backend = "opencv"``).

The checkpoint is loaded as for PyTorch (:func:`optnav.perception.network.unet.load_checkpoint`), exported
once to ONNX in memory (``torch.onnx.export``, which needs the ``onnx`` package) and read with
``cv2.dnn.readNetFromONNX``. Same contract as :class:`optnav.perception.network.unet.Segmenter`
(probabilities within 1e-4 of PyTorch's); on this CPU, one thread, a 96 × 128 bird's-eye view
takes ≈ 6 ms of CPU instead of ≈ 15 ms (``optnav bench perception --backend …``): a tiny network's
time on a CPU is mostly per-layer overhead, which OpenCV's fused layers avoid.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from optnav.perception.network.unet import Segmenter, check_channel, load_checkpoint, onnx_bytes


class OpenCVSegmenter(Segmenter):
    """RGB uint8 image(s) at the trained input size → path probability, on ``cv2.dnn``."""

    def __init__(self, weights: str | Path, threads: int | None = 1):
        import torch

        if threads:  # process-wide, as for the torch backend (torch still runs the export)
            cv2.setNumThreads(threads)
            torch.set_num_threads(threads)
        self.model, self.meta = load_checkpoint(weights)
        self.input_size = tuple(self.meta.get("input_size", (0, 0)))  # (width, height)
        self.view = self.meta.get("view", "birdseye")
        w, h = self.input_size if self.input_size[0] else (96, 128)
        self.net = cv2.dnn.readNetFromONNX(np.frombuffer(onnx_bytes(self.model, (w, h)), np.uint8))

    def predict(self, images: np.ndarray, channel: int | None = 0) -> np.ndarray:
        """(H, W, 3) or (N, H, W, 3) uint8 → probabilities (H, W) or (N, H, W) float32 of output
        ``channel`` (as :meth:`Segmenter.predict`; None: all outputs of one pass)."""
        check_channel(channel, self.model.outputs)
        single = np.asarray(images).ndim == 3
        if single:
            self.check(images)
        a = np.asarray(images)
        a = a[None] if a.ndim == 3 else a
        if a.ndim != 4 or a.shape[-1] != 3:
            raise ValueError(f"images of shape {a.shape}: expected (H, W, 3) or (N, H, W, 3) RGB")
        # (N, 3, H, W) float32 in [0, 1], as to_tensor, without torch (whose thread pool would spin here)
        self.net.setInput(np.ascontiguousarray(a.transpose(0, 3, 1, 2), dtype=np.float32) * np.float32(1.0 / 255.0))
        logit = self.net.forward()
        logit = logit if channel is None else logit[:, channel]
        prob = (1.0 / (1.0 + np.exp(-logit))).astype(np.float32)
        return prob[0] if single else prob
