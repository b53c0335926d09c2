"""``optnav bench dwa``: planning-step time of the DWA, ``--backend numba`` (the compiled kernel, the
default) or ``jax`` (jit compile reported separately).

Scene: the robot in a row, two boundaries of ``--obstacles`` points in total (0.97 m
apart, 5 m ahead, a little noise), goal 2 m ahead on the centreline; every repeat draws a
fresh jittered scene and a fresh (v0, δ0), so the timing includes padding, host → device
transfer, the whole candidate scoring and fetching the choice back (``DWA.plan``).
Footprint: the chassis rectangle from ``VehicleParams`` (exact point-to-rectangle distance),
or ``--footprint circles``; ``--mode field`` adds the host-side distance transform.

    optnav bench dwa --samples 2000 --obstacles 200 --json
    optnav bench dwa --samples 20000 --obstacles 200 --json
    optnav bench dwa --samples 1111 --obstacles 64 --backend jax --json   # the calibrated scenarios' window
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from optnav.config import bounded
from optnav.planners.dwa.config import MAX_CANDIDATES

MAX_OBSTACLES = 8192  # boundary points of the scene (the perception gives at most 64)
TARGETS_MS = {2000: 2.0, 20000: 15.0}  # the targets at 200 points, 2 s horizon, this 2-core CPU


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--samples", type=bounded(int, ge=1, le=MAX_CANDIDATES), default=2000, help=f"candidates N = v × δ grid (default 2000, at most {MAX_CANDIDATES:,})")
    parser.add_argument("--obstacles", type=bounded(int, ge=0, le=MAX_OBSTACLES), default=200, help=f"boundary points M (default 200, at most {MAX_OBSTACLES:,})")
    parser.add_argument("--horizon", type=bounded(float, gt=0.0, le=20.0), default=2.0, help="rollout horizon [s] (default 2, ≤ 20)")
    parser.add_argument("--clearance-ds", type=bounded(float, gt=0.001, le=5.0), default=None, help="clearance sample arc-length step [m] (default: DWAConfig's)")
    parser.add_argument("--footprint", choices=("rectangle", "circles"), default="rectangle")
    parser.add_argument("--mode", choices=("points", "field"), default="points", help="obstacle representation")
    parser.add_argument("--pad", type=bounded(int, ge=1, le=MAX_OBSTACLES), default=None, help="obstacle pad size (default: M rounded up to 32)")
    parser.add_argument("--repeats", type=bounded(int, ge=1, le=100_000), default=200, help="timed planning steps (default 200)")
    parser.add_argument("--seed", type=bounded(int, ge=0, le=2**32 - 1), default=0)
    parser.add_argument("--reference", action="store_true", help="also time one call of the NumPy reference")
    parser.add_argument("--backend", choices=("numba", "jax"), default="numba", help="dwa.backend: the compiled planner (default) or the JAX one")


def row_scene(rng: np.random.Generator, m: int, spacing: float = 0.97, length: float = 5.0) -> np.ndarray:
    """(m, 2) boundary points of a straight row path in the robot frame, slightly offset and noisy."""
    n_left = m // 2
    off = rng.normal(0.0, 0.03)
    yaw = rng.normal(0.0, 0.03)
    s_l = np.linspace(-0.5, length, n_left)
    s_r = np.linspace(-0.5, length, m - n_left)
    left = np.stack([s_l, np.full(n_left, 0.5 * spacing + off)], 1)
    right = np.stack([s_r, np.full(m - n_left, -0.5 * spacing + off)], 1)
    pts = np.vstack([left, right]) + rng.normal(0.0, 0.01, size=(m, 2))
    c, s = np.cos(yaw), np.sin(yaw)
    return pts @ np.array([[c, s], [-s, c]])


def run(args: argparse.Namespace) -> dict[str, Any]:
    from optnav.config import ConfigError
    from optnav.models.vehicle import VehicleParams
    from optnav.planners.dwa import make_dwa
    from optnav.planners.dwa.config import DWAConfig

    vehicle = VehicleParams()
    pad = args.pad or max(32, -(-args.obstacles // 32) * 32)
    if pad < args.obstacles:
        raise ConfigError(f"--pad {pad} is smaller than --obstacles {args.obstacles}")
    upd: dict[str, Any] = {"horizon": args.horizon, "obstacle_pad": pad, "footprint": args.footprint,
                           "obstacle_mode": args.mode, "backend": args.backend}
    if args.clearance_ds is not None:
        upd["clearance_ds"] = args.clearance_ds
    if args.mode == "field":
        upd["footprint"] = "circles"
    from optnav.config import validate

    cfg = validate(DWAConfig, {**DWAConfig().with_samples(args.samples).model_dump(), **upd}, prefix="dwa")
    try:
        cfg.check_size(vehicle.max_speed)  # before the scene is drawn
    except ValueError as exc:
        raise ConfigError(f"--samples {args.samples} / --obstacles {args.obstacles} / --horizon {args.horizon}: {exc}") from None
    dwa = make_dwa(cfg, vehicle)
    rng = np.random.default_rng(args.seed)

    def scene() -> tuple[float, float, np.ndarray]:
        return float(rng.uniform(0.3, 1.0)), float(rng.normal(0.0, 0.05)), row_scene(rng, args.obstacles)

    v0, d0, pts = scene()
    t0 = time.perf_counter()
    dwa.plan(v0, d0, (2.0, 0.0), pts)
    compile_s = time.perf_counter() - t0
    for _ in range(5):  # warm caches and the allocator
        dwa.plan(*scene()[:2], (2.0, 0.0), scene()[2])

    times = np.empty(args.repeats)
    n_adm = []
    c0 = time.process_time()
    for i in range(args.repeats):
        v0, d0, pts = scene()
        t0 = time.perf_counter()
        plan = dwa.plan(v0, d0, (2.0, 0.0), pts)
        times[i] = time.perf_counter() - t0
        n_adm.append(plan.n_admissible)
    cpu_ms = (time.process_time() - c0) / args.repeats * 1e3  # this process's CPU a plan (scene drawing included)
    med = float(np.median(times))
    k = cfg.n_arc_samples(vehicle.max_speed)
    poses = cfg.steer_samples * k
    out: dict[str, Any] = {
        "samples": cfg.n_candidates,
        "grid": f"{cfg.v_samples} v x {cfg.steer_samples} steer",
        "obstacles": args.obstacles,
        "obstacle_pad": pad,
        "horizon_s": cfg.horizon,
        "clearance_samples_per_curvature": k,
        "clearance_poses": poses,
        "footprint": f"{cfg.footprint} ({'exact point-to-rectangle' if cfg.footprint == 'rectangle' else f'{cfg.footprint_circles} covering circles'})",
        "mode": cfg.obstacle_mode,
        "backend": cfg.backend,
        "median_ms": med * 1e3,
        "cpu_ms_per_plan": cpu_ms,
        "p99_ms": float(np.percentile(times, 99)) * 1e3,
        "mean_ms": float(np.mean(times)) * 1e3,
        "min_ms": float(np.min(times)) * 1e3,
        "trajectories_per_s": cfg.n_candidates / med,
        "pose_point_pairs_per_s": (poses * pad / med) if cfg.obstacle_mode == "points" else None,
        "jit_compile_s": compile_s,
        "mean_admissible": float(np.mean(n_adm)),
        "repeats": args.repeats,
        "device": _device(cfg.backend),
        "cpu_count": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
    }
    target = TARGETS_MS.get(cfg.n_candidates) if args.obstacles == 200 and cfg.horizon == 2.0 else None
    if target is not None:
        out["target_median_ms"] = target
        out["meets_target"] = med * 1e3 <= target
    if args.reference:
        from optnav.planners.dwa.reference import reference_evaluate

        t0 = time.perf_counter()
        reference_evaluate(cfg, vehicle, v0, d0, (2.0, 0.0), pts)
        out["numpy_reference_ms"] = (time.perf_counter() - t0) * 1e3
    return out


def _device(backend: str) -> str:
    """Where the plan runs: JAX's first device, or the CPU for the compiled kernel."""
    if backend != "jax":
        return "cpu (numba)"
    import jax

    return str(jax.devices()[0])


if __name__ == "__main__":
    import json

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--json", action="store_true")
    add_arguments(p)
    print(json.dumps(run(p.parse_args()), indent=None if False else 1))
