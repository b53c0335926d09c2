"""The reward of :class:`optnav.envs.RowFieldEnv`: what one control tick did, and a default law on it.

A reward is any callable ``reward_fn(step: StepInfo) -> float``; :class:`Reward` is the default,
separate terms each with its own weight (as Nav2's MPPI critics), every one bounded, so that
a tick's reward lies in ``[-1 - crop, 1]`` (``Reward.range``; ``[-1.5, 1]`` by default)::

    progress  =  p · exp(-½ (e / lateral_scale)²)   if p > 0,   else p,
                 p = clip(Δs / (v_ref · dt), -1, 1)
    crop      = -crop · [a new plant contact this tick]
    goal      = +goal     (the tick the robot crosses the route's end, instead of the two above)
    failure   = -failure  (the tick the episode fails: stuck, off the route, physics not finite)

with Δs the arc length gained along the route this tick [m], v_ref the route's reference
speed at the robot's foot point (``route.speed`` in rows, ``route.turn_speed`` in turns), e
the signed lateral offset of the rear-axle midpoint from the route [m], dt the control period.

Why this shape (highway-env's is the model: rewards in [0, 1], a speed term):

* driving the route at its reference speed, on it, earns 1 per tick, the most a tick can
  earn; faster earns no more (``p`` is clipped), slower proportionally less;
* the lateral offset does not subtract: it scales the progress down (a 5 cm offset keeps 98 %
  of it, 25 cm 61 %, 50 cm 14 % with ``lateral_scale`` = 0.25 m), so no offset makes a tick
  worse than standing still, and standing still earns exactly 0;
* standing still, then, only loses: nothing per tick and the failure on the tick the progress
  checker calls it stuck (``sim.stuck_time``; the agent observes that timer). Leaving the
  route costs the same failure, so neither is an attractor: both lose every tick of progress
  that driving on would have earned;
* driving back along the route is penalised one for one (``p < 0``), so oscillating gains nothing.

The default weights are a design choice on the scenario's own scales, not a measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optnav.messages import TrueState


@dataclass(frozen=True)
class StepInfo:
    """One control tick as the reward sees it. Truth-based (the simulator's, not an estimate)."""

    dt: float  # control period [s]
    progress: float  # arc length gained along the route this tick [m], + forward
    s: float  # arc length of the robot's foot point on the route [m]
    lateral: float  # signed offset of the rear-axle midpoint from the route [m], + = left
    heading_error: float  # robot yaw − route heading at the foot point [rad], in (−π, π]
    speed: float  # true forward speed [m/s]
    v_ref: float  # the route's reference speed at the foot point [m/s]
    crop_contacts: int  # new plant contacts this tick
    end_crossed: bool  # the robot crossed the route's end gate this tick (not the run's route_completed)
    failed: bool  # the episode ends in failure this tick (stuck, off route, state not finite)
    terminated: bool  # Gymnasium's terminated (end crossed or failed)
    truncated: bool  # Gymnasium's truncated (the time limit)
    reason: str  # why the episode ends ("" while it goes on)
    action: np.ndarray  # the action applied (clipped to the action space)
    truth: TrueState  # the state after the tick


@dataclass(frozen=True)
class Reward:
    """The default reward (module docstring): each weight finite and in the range given."""

    lateral_scale: float = 0.25  # [m] > 0: the offset at which progress keeps exp(-½) = 61 %
    crop: float = 0.5  # [0, 1]: cost of a tick with a new plant contact
    goal: float = 1.0  # [0, 1]: once, when the robot crosses the route's end
    failure: float = 1.0  # [0, 1]: once, when the episode fails

    def __post_init__(self) -> None:
        bad = {k: v for k, v in vars(self).items() if not (np.isfinite(v) and 0.0 <= v <= 1.0)}
        bad.pop("lateral_scale", None)
        if not (math.isfinite(self.lateral_scale) and self.lateral_scale > 0.0):
            bad["lateral_scale"] = self.lateral_scale
        if bad:
            raise ValueError(f"reward weights must be finite, crop/goal/failure in [0, 1] and lateral_scale > 0: {bad}")

    @property
    def range(self) -> tuple[float, float]:
        """The bounds of one tick's reward."""
        return (-1.0 - self.crop, 1.0)

    def terms(self, step: StepInfo) -> dict[str, float]:
        """Each term's contribution this tick (their sum is the reward)."""
        out = {"progress": 0.0, "crop": 0.0, "goal": 0.0, "failure": 0.0}
        if step.end_crossed:
            out["goal"] = self.goal
            return out
        if step.failed:
            out["failure"] = -self.failure
            return out
        v_ref = step.v_ref if step.v_ref > 0.0 else 1.0
        p = float(np.clip(step.progress / (v_ref * step.dt), -1.0, 1.0))
        if p > 0.0 and math.isfinite(step.lateral):
            p *= math.exp(-0.5 * (step.lateral / self.lateral_scale) ** 2)
        out["progress"] = p
        out["crop"] = -self.crop if step.crop_contacts > 0 else 0.0
        return out

    def __call__(self, step: StepInfo) -> float:
        return float(sum(self.terms(step).values()))
