"""The navigation stack's control step against the 20 Hz budget: ``paper-hybrid`` and ``field-best``.

Each scenario drives two rows of ``--row-length`` joined by one headland turn (the path recorded
first, not timed), with ``--perception`` (default the calibrated error model); every call of the
navigator's ``step`` — estimator, perception of the tick's frame, local planner, mode logic — is
timed on the wall clock. Reported per scenario: the median, 99th percentile and maximum step time
[ms] against the control period (50 ms at 20 Hz), and the episode loop's real-time factor (so the
vision loop's speed can be compared with the paper's system in the same run, under the same load).
One process; the first episode of each scenario warms up (JIT, caches) and is not timed.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from optnav.config import bounded

SCENARIOS = ("paper-hybrid", "field-best")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--row-length", type=bounded(float, gt=1.0, le=2000.0), default=20.0, help="row length [m] (default 20)")
    from optnav.perception.config import PERCEPTION_MODES  # the modes' one list

    parser.add_argument("--perception", choices=tuple(PERCEPTION_MODES), default="error-model")
    parser.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=list(SCENARIOS))
    parser.add_argument("--seed", type=bounded(int, ge=0, le=2**31 - 1), default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override in every scenario")


class _TimedStep:
    """A controller whose ``step`` is timed (wall clock, seconds)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.times: list[float] = []
        self.name, self.needs_camera, self.waypoints = inner.name, inner.needs_camera, None

    def reset(self, ctx) -> None:
        self.inner.reset(ctx)

    def step(self, obs):
        t0 = time.perf_counter()
        a = self.inner.step(obs)
        self.times.append(time.perf_counter() - t0)
        return a


def one(name: str, args: argparse.Namespace) -> dict[str, Any]:
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record
    from optnav.navigators import make_controller
    from optnav.scenario import load_scenario

    over = [f"perception.mode={args.perception}", f"field.row_length={args.row_length}", "route.n_paths=2",
            f"seed={args.seed}", "sim.progress=false", *args.set]
    scenario = load_scenario(name, over)
    rec = record(scenario)
    out = None
    for _rep in range(2):  # warm-up, then timed
        ctl = _TimedStep(make_controller(scenario.controller.kind, scenario))
        res = run_episode(scenario, controller=ctl, seed=scenario.seed + 1, waypoints=rec.waypoints)
        out = (ctl, res)
    ctl, res = out
    ms = 1e3 * np.asarray(ctl.times)
    budget = 1e3 / scenario.sim.control_hz
    return {
        "scenario": name, "perception": args.perception, "ticks": int(len(ms)),
        "step_ms_median": float(np.median(ms)), "step_ms_p99": float(np.percentile(ms, 99)), "step_ms_max": float(np.max(ms)),
        "budget_ms": budget, "within_budget_p99": bool(np.percentile(ms, 99) <= budget),
        "real_time_factor": res.metrics["sim_time_s"] / res.extras["loop_wall_s"],
        "route_completed": res.metrics["route_completed"], "lateral_error_mean_cm": res.metrics["lateral_error_mean_cm"],
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    results = {n: one(n, args) for n in args.scenarios}
    out: dict[str, Any] = {"results": results}
    if len(results) == 2:
        a, b = (results[n] for n in SCENARIOS)
        out["real_time_factor_ratio_best_over_paper"] = b["real_time_factor"] / a["real_time_factor"]
    out["all_within_budget_p99"] = all(r["within_budget_p99"] for r in results.values())
    return out
