"""``optnav bench mpc``: closed-loop solve time of the MPC trackers over a whole route.

The plant is the extended kinematic bicycle (RK4, NumPy) driven by the tracker's planned
inputs, so the numbers do not depend on the pymunk world. The route is a built-in synthetic
coverage route (straight rows joined by headland U-turns) unless ``--scenario`` names one whose
field and route modules are available. Reported per control step: median / p99 / max solve
time [ms], fallback counts and the lateral error (rows / turns) of the closed loop.

    optnav bench mpc --solver fatrop --horizon 30 --json
    python -m optnav.bench.mpc --solver ltv_mpc --json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from optnav.config import bounded
from optnav.models.bicycle import extended_rhs, rk4_step
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.config import NMPC_SOLVERS, SOLVERS, MPCConfig
from optnav.navigators.mpc import make_solver
from optnav.planners.mpc.receding_horizon import PathReference, RecedingHorizonTracker

BENCH_SOLVERS = (*SOLVERS, "ltv_mpc")


def synthetic_route(
    n_rows: int = 4,
    row_length: float = 20.0,
    row_spacing: float = 0.97,
    skip: int = 1,
    turn_radius: float = 1.0,
    row_entry: float = 0.5,
    speed: float = 0.8,
    turn_speed: float = 0.5,
    resolution: float = 0.03,
    min_turn_radius: float = 0.0,
) -> PathReference:
    """Rows along +x joined by headland turns (quarter arc, straight, quarter arc), built from
    piecewise-constant curvature. Rows are ``(skip+1)·row_spacing`` apart; the corridor is half a
    row spacing either side in rows."""
    d = (skip + 1) * row_spacing
    r = min(turn_radius, d / 2.0)
    if r < min_turn_radius:
        raise ValueError(f"rows {d:.2f} m apart need turns tighter than the vehicle's {min_turn_radius:.2f} m radius")
    pieces: list[tuple[float, float, bool]] = []  # (length, curvature, is_turn)
    for i in range(n_rows):
        pieces.append((row_length, 0.0, False))
        if i < n_rows - 1:
            side = 1.0 if i % 2 == 0 else -1.0  # left turn at the east end, right turn at the west end
            pieces += [(row_entry, 0.0, True), (0.5 * math.pi * r, side / r, True), (d - 2 * r, 0.0, True),
                       (0.5 * math.pi * r, side / r, True), (row_entry, 0.0, True)]
    ds = resolution
    kap, turn = [], []
    for length, k, t in pieces:
        m = max(int(round(length / ds)), 1 if length > 0 else 0)
        kap += [k] * m
        turn += [t] * m
    kap_a = np.array(kap)
    yaw = np.concatenate([[0.0], np.cumsum(kap_a * ds)])
    # midpoint rule for positions keeps arcs closed to ~ds²
    ym = 0.5 * (yaw[:-1] + yaw[1:])
    x = np.concatenate([[0.0], np.cumsum(np.cos(ym) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(ym) * ds)])
    curv = np.concatenate([kap_a, kap_a[-1:]])
    is_turn = np.concatenate([turn, turn[-1:]]).astype(bool)
    s = np.arange(len(x)) * ds
    v = np.where(is_turn, turn_speed, speed)
    half = 0.5 * row_spacing
    return PathReference.from_arrays(
        np.stack([x, y], 1), yaw, s, curv, v,
        corridor_left=np.where(is_turn, np.inf, half), corridor_right=np.where(is_turn, -np.inf, -half), is_turn=is_turn,
    )


def closed_loop(
    tracker: RecedingHorizonTracker,
    ref: PathReference,
    vehicle: VehicleParams,
    dt_ctrl: float,
    x0: np.ndarray | None = None,
    max_time: float | None = None,
) -> dict[str, np.ndarray]:
    """Drive the kinematic plant with the tracker until the route ends; returns per-step logs."""
    state = np.array([ref.xy[0, 0], ref.xy[0, 1], ref.yaw[0], 0.0, 0.0]) if x0 is None else np.asarray(x0, float).copy()
    tracker.reset(ref)
    t_end = max_time if max_time is not None else 2.0 * ref.length / max(float(np.min(ref.speed)), 0.1) + 10.0
    log: dict[str, list[float]] = {k: [] for k in ("t", "x", "y", "yaw", "v", "steer", "solve_ms", "lateral", "s", "source")}
    t = 0.0
    src_code = {"mpc": 0, "shifted": 1, "pure_pursuit": 2}
    while t < t_end:
        cmd = tracker.command(state, dt_ctrl)
        for k, val in (("t", t), ("x", state[0]), ("y", state[1]), ("yaw", state[2]), ("v", state[3]),
                       ("steer", state[4]), ("solve_ms", cmd.solve_time * 1e3), ("lateral", cmd.lateral), ("s", cmd.s),
                       ("source", src_code[cmd.source])):
            log[k].append(float(val))
        if cmd.done:
            break
        u = np.array([
            np.clip(cmd.accel, -vehicle.max_decel, vehicle.max_accel),
            np.clip(cmd.steer_rate, -vehicle.max_steer_rate, vehicle.max_steer_rate),
        ])
        state = rk4_step(extended_rhs, state, u, dt_ctrl, vehicle.wheelbase)
        state[3] = max(state[3], 0.0)
        state[4] = float(np.clip(state[4], -vehicle.max_steer, vehicle.max_steer))
        t += dt_ctrl
    return {k: np.asarray(v) for k, v in log.items()}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--solver", choices=BENCH_SOLVERS, default="fatrop", help="NMPC solver or ltv_mpc")
    parser.add_argument("--horizon", type=bounded(int, ge=2, le=400), default=30, help="prediction steps N (2 to 400, as mpc.horizon)")
    parser.add_argument("--dt", type=bounded(float, gt=0.005, le=2.0), default=0.1, help="prediction step [s] (> 0.005, ≤ 2, as mpc.dt)")
    parser.add_argument("--control-dt", type=bounded(float, gt=0.0, le=2.0), default=None, help="control period [s] (default: = --dt; ≤ 2)")
    parser.add_argument("--rows", type=bounded(int, ge=1, le=50), default=4, help="rows in the synthetic route (1 to 50)")
    parser.add_argument("--row-length", type=bounded(float, ge=1.0, le=500.0), default=20.0, help="row length [m] (1 to 500)")
    parser.add_argument("--corridor", action="store_true", help="add the row-corridor constraint")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override an mpc.* key, e.g. --set w_lateral=80")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from optnav.config import ConfigError, parse_override, validate

    vehicle = VehicleParams()
    data: dict[str, Any] = {"horizon": args.horizon, "dt": args.dt, "corridor": bool(args.corridor)}
    if args.solver in NMPC_SOLVERS:
        data["solver"] = args.solver
    for item in args.set:
        path, value = parse_override(item)
        if len(path) != 1:
            raise ConfigError(f"--set '{item}': give an mpc key without a section, e.g. w_lateral=80")
        data[path[0]] = value
    cfg = validate(MPCConfig, data, prefix="mpc")
    dt_ctrl = args.control_dt or cfg.dt
    ref = synthetic_route(n_rows=args.rows, row_length=args.row_length, min_turn_radius=vehicle.min_turn_radius)
    t_build = time.perf_counter()
    solver = make_solver(args.solver, cfg, vehicle)
    build_s = time.perf_counter() - t_build
    tracker = RecedingHorizonTracker(solver, cfg, vehicle)
    # one untimed warm-up solve (first-call allocations), then the whole route
    closed_loop(tracker, ref, vehicle, dt_ctrl, max_time=3 * dt_ctrl)
    t_wall = time.perf_counter()
    lg = closed_loop(tracker, ref, vehicle, dt_ctrl)
    wall = time.perf_counter() - t_wall
    ms = lg["solve_ms"]
    cpu = 1e3 * np.asarray(tracker.stats.cpu_times)
    lat = np.abs(lg["lateral"])
    turn_mask = ref.is_turn[np.clip(np.searchsorted(ref.s, lg["s"]), 0, len(ref.s) - 1)] if ref.is_turn is not None else np.zeros(len(lat), bool)
    st = tracker.stats
    out = {
        "solver": args.solver,
        "horizon": cfg.horizon,
        "dt": cfg.dt,
        "control_dt": dt_ctrl,
        "steps": int(len(ms)),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(np.mean(ms)),
        "median_cpu_ms": float(np.median(cpu)),
        "p99_cpu_ms": float(np.percentile(cpu, 99)),
        "max_ms": float(np.max(ms)),
        "iterations_mean": float(np.mean(st.iterations)) if st.iterations else 0.0,
        "iterations_max": int(np.max(st.iterations)) if st.iterations else 0,
        "build_s": build_s,
        "wall_s": wall,
        "route_m": ref.length,
        "finished": bool(lg["s"][-1] >= ref.s[-1] - 0.1),
        "failed": st.failed,
        "late": st.late,
        "shifted_steps": st.shifted,
        "pure_pursuit_steps": st.pure_pursuit,
        "lateral_mean_cm_rows": float(100 * np.mean(lat[~turn_mask])) if np.any(~turn_mask) else float("nan"),
        "lateral_mean_cm_turns": float(100 * np.mean(lat[turn_mask])) if np.any(turn_mask) else float("nan"),
        "lateral_max_cm": float(100 * np.max(lat)),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="optnav bench mpc", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_arguments(parser)
    args = parser.parse_args(argv)
    out = run(args)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:>24}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
