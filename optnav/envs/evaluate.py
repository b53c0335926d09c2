"""Score a policy on :class:`optnav.envs.RowFieldEnv` episodes with fixed seeds: return,
completion, plants touched, and the trajectory metric of ``optnav run`` (lateral deviation
of the driven path from the route every 0.05 m, :func:`optnav.metrics.trajectory_metrics`),
so a learned policy is measured exactly as the scripted controllers are.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from optnav.experiments.completion import route_completed
from optnav.metrics import trajectory_metrics


def episode_metrics(env, seed: int, policy: Callable[[dict[str, np.ndarray]], np.ndarray]) -> dict[str, Any]:
    """Run one episode of ``env`` (a RowFieldEnv or a wrapper of one) from ``reset(seed=seed)``.

    Returns ``seed``, ``return``, ``steps``, ``completed`` (the route driven to its end: :func:`optnav.experiments.completion.route_completed`),
    ``stop_reason``, ``plants_touched``, ``crop_contacts``, ``lateral_error_mean_cm``
    (truth vs route, the paper's sampling) and ``lateral_error_max_cm``.
    """
    obs, info = env.reset(seed=int(seed))
    total, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        total += float(r)
        steps += 1
        if term or trunc:
            break
    ep = env.unwrapped.episode
    cols, t = ep.record.cols, ep.truth
    driven = np.column_stack([np.append(cols["x"], t.x), np.append(cols["y"], t.y)])
    driven = driven[np.isfinite(driven).all(axis=1)]
    route = ep.route
    m = trajectory_metrics(route.xy, driven, route.is_turn, route.path_index)
    return {
        "seed": int(seed), "return": total, "steps": steps,
        "completed": route_completed(info["stop_reason"], m["route_end_reached"], ep.gate.open), "stop_reason": info["stop_reason"],
        "plants_touched": int(info["plants_touched"]), "crop_contacts": int(info["crop_contacts"]),
        "lateral_error_mean_cm": m["lateral_error_mean_cm"], "lateral_error_max_cm": m["lateral_error_max_cm"],
    }


def evaluate(env, policy: Callable[[dict[str, np.ndarray]], np.ndarray], seeds: Iterable[int]) -> dict[str, Any]:
    """:func:`episode_metrics` for each seed, and their summary: mean return, completion share,
    mean plants touched, mean lateral error [cm] (``episodes``: each episode's)."""
    eps = [episode_metrics(env, s, policy) for s in seeds]
    lat = [e["lateral_error_mean_cm"] for e in eps if e["lateral_error_mean_cm"] is not None]
    return {
        "episodes": eps,
        "n": len(eps),
        "return_mean": float(np.mean([e["return"] for e in eps])),
        "completion": float(np.mean([e["completed"] for e in eps])),
        "plants_touched_mean": float(np.mean([e["plants_touched"] for e in eps])),
        "lateral_error_mean_cm": float(np.mean(lat)) if lat else None,
    }
