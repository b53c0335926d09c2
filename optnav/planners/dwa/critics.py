"""The DWA objective as separate, weighted, batch-vectorized critics (JAX).

In the shape of Nav2's MPPI critics: each critic maps the whole batch of rolled-out
candidates to one raw value per candidate; the planner normalises every raw term to
[0, 1] over the admissible candidates (Fox et al. 1997) and adds them with their gains:

    G(v, ω) = α · heading + β · clearance + γ · velocity        (larger is better)

    heading   = π − |angle between the end-pose heading and the line to the goal|  [rad]
    clearance = min(distance footprint → nearest obstacle over the arc, cap)         [m]
    velocity  = v                                                                    [m/s]

Each critic reads its own section ``[dwa.critics.<name>]`` (:class:`~optnav.planners.dwa.config.DWACriticsConfig`):
its gain ``weight`` and its own parameters. A new term is one more raw function in
:data:`CRITICS` and one more section in ``DWACriticsConfig``.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax.numpy as jnp

from optnav.planners.dwa.config import ClearanceCriticConfig, DWACriticsConfig, HeadingCriticConfig, VelocityCriticConfig


class Rollouts(NamedTuple):
    """The batch of candidate arcs, robot frame at planning time; every field is (N,)."""

    v: Any  # forward speed [m/s]
    steer: Any  # steering angle δ [rad]
    omega: Any  # yaw rate v tan δ / L [rad/s]
    end_x: Any  # pose at the end of the horizon [m]
    end_y: Any
    end_yaw: Any  # [rad]
    clearance: Any  # min footprint-to-obstacle distance over the sampled poses [m]
    free_dist: Any  # arc length driven before the first sampled collision [m] (inf: none)


def heading_raw(r: Rollouts, goal: Any, cfg: HeadingCriticConfig) -> Any:
    """π − |θ_end − bearing(end → goal)|: π when the arc ends pointing at the goal."""
    bearing = jnp.arctan2(goal[1] - r.end_y, goal[0] - r.end_x)
    d = bearing - r.end_yaw
    err = jnp.abs(jnp.arctan2(jnp.sin(d), jnp.cos(d)))
    return jnp.pi - err


def clearance_raw(r: Rollouts, goal: Any, cfg: ClearanceCriticConfig) -> Any:
    """Distance to the nearest obstacle along the arc, capped at ``cfg.cap`` [m]."""
    return jnp.minimum(r.clearance, cfg.cap)


def velocity_raw(r: Rollouts, goal: Any, cfg: VelocityCriticConfig) -> Any:
    """Forward speed [m/s]: prefer the fastest admissible arc."""
    return r.v


CRITICS: dict[str, Callable[[Rollouts, Any, Any], Any]] = {
    "heading": heading_raw,
    "clearance": clearance_raw,
    "velocity": velocity_raw,
}
"""Critic name (its ``[dwa.critics.<name>]`` section) → raw term (rollouts, goal_xy (2,), its config) → (N,)."""


def normalize(raw: Any, admissible: Any) -> Any:
    """Min–max normalise ``raw`` to [0, 1] over the admissible candidates (0 if they all tie)."""
    lo = jnp.min(jnp.where(admissible, raw, jnp.inf))
    hi = jnp.max(jnp.where(admissible, raw, -jnp.inf))
    span = hi - lo
    ok = jnp.isfinite(span) & (span > 0)
    return jnp.where(ok, (raw - lo) / jnp.where(ok, span, 1.0), 0.0)


def score(r: Rollouts, goal: Any, admissible: Any, critics: DWACriticsConfig) -> tuple[Any, dict[str, Any]]:
    """Weighted sum of the normalised critic terms; inadmissible candidates get −inf.

    Returns (total (N,), {critic name: normalised term (N,)}).
    """
    total = jnp.zeros_like(r.v)
    terms = {}
    for name, c in critics:  # the sections in field order: heading, clearance, velocity
        t = normalize(CRITICS[name](r, goal, c), admissible)
        terms[name] = t
        total = total + c.weight * t
    return jnp.where(admissible, total, -jnp.inf), terms
