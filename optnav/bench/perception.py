"""``optnav bench perception``: full visual pipeline speed on this CPU.

Renders a handful of synthetic frames (not timed), then times, per frame, the stages the
robot runs: bird's-eye warp (camera-model homography) → U-Net → Canny + 2nd-order fits →
pixel → ground mapping (goal, centreline, obstacles). Reports ``fps`` (1000 / mean total ms)
and the per-stage mean ms; ``fps_cpu`` is 1000 / mean CPU ms per frame (one thread: what the
frame costs when no other job shares the core). Target: ≥ 30 fps (the paper: 5 fps on a Jetson AGX Xavier GPU).

The network alone is also timed on both runtimes, interleaved frame by frame so that load
from other jobs hits both alike: ``network_ms_torch``, ``network_ms_onnx`` and
``onnx_speedup`` = torch ms / ONNX Runtime ms (medians).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from optnav.config import bounded

TARGET_FPS = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=bounded(int, ge=1, le=100_000), default=100, help="timed frames (default 100)")
    parser.add_argument("--threads", type=bounded(int, ge=1, le=256), default=1, help="torch intra-op threads (default 1: on this shared 2-core CPU two threads were several times slower)")
    parser.add_argument("--weights", default=None, help="checkpoint (default: the shipped synthetic one)")
    parser.add_argument("--seed", type=bounded(int, ge=0, le=2**31 - 1), default=0)
    parser.add_argument("--backend", choices=("opencv", "onnx", "torch", "auto"), default="opencv", help="U-Net inference of the timed pipeline (perception.backend; default opencv)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from optnav.config import ConfigError
    from optnav.models.camera import CameraConfig
    from optnav.perception.config import PerceptionConfig
    from optnav.sim2d.datasets import make_sample
    from optnav.perception.runtime.pipeline import PathPerception

    cam = CameraConfig()
    try:
        pipe = PathPerception(cam, PerceptionConfig(backend=args.backend), weights=args.weights, threads=args.threads)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    frames = [make_sample(args.seed * 1000 + i, "all", cam)[0] for i in range(8)]
    for f in frames[:3]:
        pipe.process(f)  # warm-up
    stages: dict[str, list[float]] = {}
    totals, cpu, ok = [], [], 0
    for i in range(args.frames):
        t0, c0 = time.perf_counter(), time.process_time()
        r = pipe.process(frames[i % len(frames)])
        totals.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        ok += r.ok
        for k, v in r.timings.items():
            stages.setdefault(k, []).append(v)
    total = float(np.mean(totals))
    import torch

    compare = _compare_backends(pipe, frames, args)

    return {
        "fps": 1000.0 / total,
        "total_ms": total,
        "total_ms_p95": float(np.percentile(totals, 95)),
        "fps_cpu": 1000.0 / float(np.mean(cpu)),  # CPU time per frame: what the frame costs without other jobs' load
        **{k: float(np.mean(v)) for k, v in stages.items()},
        "frames": args.frames,
        "frames_with_path": int(ok),
        "camera": f"{cam.width}x{cam.height}",
        "network_input": "x".join(map(str, pipe.segmenter.input_size)),
        "unet": f"depth {pipe.segmenter.model.depth}, width {pipe.segmenter.model.width}, block {pipe.segmenter.model.block}, downsample {pipe.segmenter.model.downsample}",
        "backend": args.backend,
        **compare,
        "torch_threads": torch.get_num_threads(),
        "target_fps": TARGET_FPS,
        "meets_target": 1000.0 / total >= TARGET_FPS,
    }


def _compare_backends(pipe, frames: list, args: argparse.Namespace) -> dict[str, Any]:
    """Median network ms on torch, ONNX Runtime and OpenCV's dnn, the same bird's-eye frames, alternating."""
    import importlib.util

    if not importlib.util.find_spec("onnxruntime"):
        return {"network_ms_torch": None, "network_ms_onnx": None, "network_ms_opencv": None, "onnx_speedup": None, "opencv_speedup": None}
    from optnav.perception.runtime.pipeline import cached_segmenter

    weights = str(pipe.segmenter_weights)
    segs = {b: cached_segmenter(weights, args.threads, b) for b in ("torch", "onnx", "opencv")}
    bevs = [pipe.to_path.bev.warp(f) for f in frames]
    for s in segs.values():
        s.predict(bevs[0])
    ms: dict[str, list[float]] = {b: [] for b in segs}
    for i in range(max(args.frames, 10)):
        for b, s in segs.items():
            t0 = time.perf_counter()
            s.predict(bevs[i % len(bevs)])
            ms[b].append((time.perf_counter() - t0) * 1e3)
    t, o, c = (float(np.median(ms[b])) for b in ("torch", "onnx", "opencv"))
    return {"network_ms_torch": t, "network_ms_onnx": o, "network_ms_opencv": c, "onnx_speedup": t / o, "opencv_speedup": t / c}
