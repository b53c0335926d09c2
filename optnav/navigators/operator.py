"""A human recording run: a remote-control operator walking behind the rover.

The paper's path was recorded by driving the rover by hand (Mwitta & Rains 2024, §2.3), and
the paper blames "pre-recorded GPS points not making a smooth straight path" for part of the
hybrid's error. The ground-truth reference driver (:mod:`optnav.navigators.reference`) steers on
the true pose and ends ~0.3 cm from the row centre; this operator is the human in its place
(``navigation.recorder = "operator"``). It steers with the reference driver's pure pursuit and
speed loop, but on what a person sees and when a person acts:

- **a noisy view of the row**: the operator judges the rover's offset across the row and its
  heading with slowly varying errors, first-order Gauss–Markov processes
  b_k = φ b_{k−1} + σ √(1 − φ²) w_k, φ = exp(−Δt / τ) (std ``lateral_sigma`` / ``heading_sigma_deg``,
  correlation time ``perception_tau``), started from their stationary law;
- **turns driven by eye**: at a headland there is no row to line up with, so the lateral
  misjudgement has the larger std ``turn_lateral_sigma`` there — until the next row is in
  sight: from ``row_sight_distance`` metres (along the route) before a row starts, the operator
  lines the rover up with it and the row's ``lateral_sigma`` applies. (Without this the
  operator entered each row up to the turn's misjudgement off and corrected only inside it,
  over ~20 plants a row, which a person steering a rover into a crop row does not do);
- **a reaction delay**: the command acts on the view ``reaction_delay`` seconds old, carried
  forward to now by the operator's own prediction of the rover's motion under the commands
  given since (the kinematic bicycle, :func:`optnav.models.bicycle.rollout`): a person
  anticipates a machine they steer (the Smith-predictor model of human motor control, Miall et
  al. 1993, J. Motor Behav. 25(3)), so the delay shows in how late disturbances are corrected —
  a gully's kick, tyre slip — not as a lag on the whole path;
- **intermittent corrections**: a person corrects the steering in discrete moves, one every
  ``correction_period`` seconds, holding the stick in between;
- **walking pace**: the rover goes at the operator's walking speed in the rows
  (``walking_speed``, the route's turn speed in turns) with a slow pace wander of
  ``pace_cv`` (coefficient of variation, same Gauss–Markov law, correlation ``pace_tau``);
- **the robot it has** (``follow_actuator``): a person who has driven the rover knows how fast
  its steering moves (``vehicle.max_steer_rate``: an acme-screw actuator turns the wheels at
  5–40°/s, :mod:`optnav.models.steering`). Where the route's steering angle δ(s) = atan(L κ(s)),
  as the pursuit spreads it over its turn look-ahead ℓ, changes by |dδ/ds| per metre, the
  actuator keeps up at v ≤ m ω_max / |dδ/ds| (``steer_rate_margin`` m of the rate ω_max): the
  operator slows to that, from ``brake_distance`` before (never below ``min_speed``), and where
  even ``min_speed`` is too fast he widens the turn — a look-ahead long enough that the largest
  change of a turn, spread over it, is driven at ``min_speed``: ℓ ≥ v_min Δδ_max / (m ω_max),
  at most ``max_widening`` × the turn look-ahead; what is left he covers by watching the wheels:
  while they are more than ``steer_wait_deg`` from where he wants them (the pursuit's angle before
  the rate limit) he creeps at ``creep_speed``
  (a reversal of 74° at 7°/s takes 10 s: half a metre of creep, not a loop off the route).

Every draw comes from the controller's stream (``EpisodeContext.seed``): a recording's seed
changes the operator, not the field. Sources of each default and range: the field
descriptions below and the README ("A human recording run").
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
from collections import deque

import numpy as np
from pydantic import Field

from optnav.config import Section
from optnav.messages import Action, EpisodeContext, Observation
from optnav.navigators.reference import ReferenceDriver
from optnav.planners.pure_pursuit import pure_pursuit_steer

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario


class OperatorConfig(Section):
    """The remote-control operator of the recording run (scenario section ``operator``).

    Defaults are cited values, not calibrated: McRuer & Jex (1967, IEEE Trans. HFE-8(3)) give
    the effective time delay of a human in compensatory tracking as 0.2–0.5 s (here 0.3 s);
    drivers aim at a far point 1–2 s ahead (Land & Lee 1994, Nature 369; Donges 1978, Human
    Factors 20; here 1.5 s);
    intermittent (serial-ballistic) human control corrects 2–4 times a second (Craik 1947,
    Br. J. Psychol. 38; Loram et al. 2011, J. Physiol. 589: open-loop intervals 0.25–0.5 s; here
    0.4 s); comfortable adult walking is 1.3–1.5 m/s on pavement (Bohannon 1997, Age Ageing 26),
    slower on tilled soil and when watching a machine: the route's 0.8 m/s here, within a slow walk
    of 0.6–1.0 m/s (assumption); stride-to-stride speed varies by 2–5 % (Hausdorff 2007, Hum.
    Mov. Sci. 26; here 3 %). The perception errors are assumptions (no study measures how well
    a person walking 2–5 m behind a rover judges its place between two crop rows): 3 cm
    (range 1–5 cm) across the row, 1.5° (0.5–3°) in heading, 15 cm (5–30 cm) across a headland
    turn, each varying over 3 s (1–10 s).
    """

    reaction_delay: float = Field(0.3, ge=0.0, le=2.0, description="the operator acts on the view this old [s] (McRuer & Jex 1967: 0.2-0.5 s)")
    correction_period: float = Field(0.4, ge=0.0, le=5.0, description="one steering correction every this long, held in between [s] (Loram et al. 2011: 0.25-0.5 s; 0 = every tick)")
    lateral_sigma: float = Field(0.03, ge=0.0, le=1.0, description="std of the judged offset across the row, in rows [m] (assumption: 0.01-0.05 m)")
    heading_sigma_deg: float = Field(1.5, ge=0.0, le=20.0, description="std of the judged heading [deg] (assumption: 0.5-3 deg)")
    turn_lateral_sigma: float = Field(0.15, ge=0.0, le=2.0, description="std of the judged offset in headland turns, driven by eye [m] (assumption: 0.05-0.3 m)")
    row_sight_distance: float = Field(3.0, ge=0.0, le=50.0, description="the operator lines up with the next row from this far before it starts, along the route [m] (assumption: 2-5 m, about one headland turn's arc; 0 = the turn's error up to the row)")
    perception_tau: float = Field(3.0, gt=0.0, le=120.0, description="correlation time of the judgement errors [s] (assumption: 1-10 s)")
    preview_time: float = Field(1.5, ge=0.0, le=10.0, description="the operator aims at the route this far ahead in rows, at walking pace [s] (drivers' far-point preview 1-2 s: Land & Lee 1994, Donges 1978); the reference look-ahead if longer")
    walking_speed: float = Field(0.8, gt=0.0, le=3.0, description="rover speed in rows: the operator's walking pace [m/s] (slow walk 0.6-1.0 m/s; Bohannon 1997: 1.3-1.5 m/s comfortable on pavement)")
    pace_cv: float = Field(0.03, ge=0.0, le=0.5, description="coefficient of variation of the walking pace (Hausdorff 2007: 0.02-0.05)")
    pace_tau: float = Field(5.0, gt=0.0, le=120.0, description="correlation time of the pace wander [s] (assumption)")
    follow_actuator: bool = Field(True, description="with a linear steering actuator (vehicle.steer_actuator = 'linear'): slow down, widen the turns and wait for the wheels where the actuator cannot follow the route at walking pace (false: the pace alone, as an RC car's driver; an RC servo is always driven so)")
    steer_rate_margin: float = Field(0.7, gt=0.0, le=1.0, description="share of the actuator's rate the operator plans with, the rest kept for corrections [-] (assumption: 0.5-0.9)")
    min_speed: float = Field(0.15, gt=0.0, le=3.0, description="slowest planned speed; below it he widens the turn instead [m/s] (assumption: a slow shuffle, 0.1-0.3 m/s)")
    max_widening: float = Field(2.0, ge=1.0, le=10.0, description="the widened turn look-ahead is at most this times reference.lookahead_turn [-] (a longer one cuts a headland bulb turn into a loop the rover cannot close)")
    steer_wait_deg: float = Field(10.0, gt=0.0, le=90.0, description="wheels this far from where he steers: he creeps (creep_speed) until they follow; the speed falls linearly to it [deg] (assumption)")
    creep_speed: float = Field(0.05, ge=0.0, le=1.0, description="speed while the wheels are still turning to the steering he gave [m/s] (assumption)")


class _GaussMarkov:
    """First-order Gauss–Markov process of std ``sigma`` and correlation time ``tau`` [s], step ``dt``."""

    def __init__(self, rng: np.random.Generator, sigma: float, tau: float, dt: float) -> None:
        self.rng = rng
        self.phi = math.exp(-dt / tau)
        self.q = math.sqrt(max(0.0, 1.0 - self.phi * self.phi))
        self.value = float(rng.standard_normal())  # unit std; scaled by the caller's sigma

    def step(self) -> float:
        self.value = self.phi * self.value + self.q * float(self.rng.standard_normal())
        return self.value


class RemoteOperator(ReferenceDriver):
    """Controller: the reference driver's pursuit and speed loop on a person's delayed, noisy,
    intermittent view (:class:`OperatorConfig`); records every GPS fix as a waypoint."""

    name = "operator"

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        self.op: OperatorConfig = scenario.operator

    def row_lookahead(self) -> float:
        return max(self.cfg.lookahead, self.op.preview_time * self.op.walking_speed)

    def reset(self, ctx: EpisodeContext) -> None:
        from optnav.models.bicycle_kernels import rollout_end  # numba, loaded when an operator drives (not on import)

        self._rollout_end = rollout_end
        super().reset(ctx)
        op = self.op
        rng = np.random.default_rng(np.random.SeedSequence([int(ctx.seed), 0x0BE2]))
        self._lat, self._yaw, self._pace = (
            _GaussMarkov(r, 1.0, tau, ctx.dt)
            for r, tau in zip(rng.spawn(3), (op.perception_tau, op.perception_tau, op.pace_tau))
        )
        is_turn = np.asarray(ctx.route.is_turn, bool)
        self._is_turn = is_turn.tolist()
        # route distance [m] to the next row point: a turn closer than row_sight_distance to its row is judged on that row
        s = np.asarray(ctx.route.s, float)
        row_idx = np.flatnonzero(~is_turn)
        nxt = np.searchsorted(row_idx, np.arange(len(s)))
        to_row = np.where(nxt < len(row_idx), s[row_idx[np.minimum(nxt, len(row_idx) - 1)]] - s, np.inf)
        self._by_eye = (is_turn & (to_row > op.row_sight_distance)).tolist()
        self._speed_scale = op.walking_speed / float(self.scenario.route.speed)
        self._cap = [math.inf] * len(s)
        # an RC servo (vehicle.steer_actuator = "servo", 90 deg/s) is treated as following any route at
        # walking pace, as the servo-era operator drove it
        self._follows = op.follow_actuator and self.vehicle.steer_actuator == "linear"
        if self._follows:
            self._plan_for_actuator(ctx.route)
        delay_ticks = int(round(op.reaction_delay / ctx.dt))
        self._seen: deque = deque(maxlen=delay_ticks + 1)
        self._given: deque = deque(maxlen=delay_ticks)  # (v [m/s], steer [rad]) since the oldest view
        self._every = max(1, int(round(op.correction_period / ctx.dt)))
        self._tick = 0
        self._held = (0.0, 0.0)  # (steer [rad], alpha [rad]) of the last correction
        self._wanted = 0.0  # the steering the last correction asked for, before the actuator's rate [rad]
        self._view_idx = 0

    def _plan_for_actuator(self, route) -> None:
        """Speed cap per route sample (``self._cap`` [m/s]) and widened turn look-aheads
        (``self.ld_steps``) that keep the route's steering within m·ω_max (module doc)."""
        op, veh, res = self.op, self.vehicle, self.res
        rate = op.steer_rate_margin * veh.max_steer_rate  # [rad/s]
        delta = np.arctan(veh.wheelbase * np.asarray(route.curvature, dtype=float))
        delta = np.clip(delta, -veh.max_steer, veh.max_steer)
        ld_turn = float(self.cfg.lookahead_turn)
        turn_ld = np.asarray(self.ld_steps) * res < 0.5 * (ld_turn + self.row_lookahead())  # samples on the turn look-ahead

        def smoothed(ld: float) -> np.ndarray:
            w = max(1, int(round(ld / res)))
            pad = np.concatenate([np.full(w, delta[0]), delta, np.full(w, delta[-1])])
            return np.convolve(pad, np.ones(w) / w, mode="same")[w:-w]

        # the largest steering change of any turn, and the look-ahead that spreads it to min_speed
        grad = np.abs(np.gradient(smoothed(ld_turn), res))
        widened = ld_turn
        if grad.max() * op.min_speed > rate:
            widened = min(ld_turn * grad.max() * op.min_speed / rate, op.max_widening * ld_turn)
            grad = np.abs(np.gradient(smoothed(widened), res))
        if widened > ld_turn:
            steps = int(max(1, round(widened / res)))
            self.ld_steps = np.where(turn_ld, steps, self.ld_steps).astype(int).tolist()
        cap = np.maximum(op.min_speed, rate / np.maximum(grad, 1e-9))
        # slow down brake_distance before: the slowest cap ahead
        w = max(1, int(round(self.cfg.brake_distance / max(res, 1e-9))) + 1)
        pad = np.concatenate([cap, np.full(w - 1, cap[-1])])
        self._cap = np.lib.stride_tricks.sliding_window_view(pad, w).min(axis=1).tolist()
        self.widened_lookahead = widened

    def step(self, obs: Observation) -> Action:
        op, tr = self.op, obs.truth
        self._record(obs)
        i = self._nearest(tr.x, tr.y)  # where the rover truly is: its speed schedule and turn label
        sigma = op.turn_lateral_sigma if self._by_eye[i] else op.lateral_sigma
        e_lat = sigma * self._lat.step()
        e_yaw = math.radians(op.heading_sigma_deg) * self._yaw.step()
        pace = 1.0 + op.pace_cv * self._pace.step()
        # what the operator sees: the pose shifted across the rover's heading and turned
        c, s = math.cos(tr.yaw), math.sin(tr.yaw)
        self._seen.append((tr.x - s * e_lat, tr.y + c * e_lat, tr.yaw + e_yaw))
        if self._tick % self._every == 0:  # a correction, on the view reaction_delay old
            x, y, yaw = self._seen[0]
            if self._given and len(self._seen) == self._seen.maxlen:  # carried forward over the delay
                # rollout(...)[-1] compiled (optnav.models.bicycle_kernels: the same numbers)
                x, y, yaw = self._rollout_end(float(x), float(y), float(yaw), np.array(self._given, dtype=float), self.dt,
                                        self.vehicle.wheelbase)
            self._view_idx = self.line.advance(x, y, self._view_idx)
            out = self.pp.command((x, y, yaw), self._goal(self._view_idx, tr.vx), self._every * self.dt)
            self._held = (out.steer, out.alpha)
            want = pure_pursuit_steer(out.alpha, out.lookahead, self.vehicle.wheelbase)  # before the rate limit
            self._wanted = max(-self.vehicle.max_steer, min(self.vehicle.max_steer, want))
        self._tick += 1
        scale = 1.0 if self._is_turn[i] else self._speed_scale
        v_target = min(self.v_ref[i] * scale * pace, self._cap[i], float(self.vehicle.max_speed))
        if self._follows:  # he watches the wheels: creeps while they are still turning to where he steers
            lag = abs(self._wanted - tr.steer) / math.radians(op.steer_wait_deg)
            v_target = max(min(op.creep_speed, v_target), v_target * (1.0 - min(lag, 1.0)))
        motor = self.pid.step(v_target, tr.vx, self.dt)
        steer, alpha = self._held
        if self._given.maxlen:
            self._given.append((tr.vx, steer))
        return Action(
            motor=motor, steer=steer,
            info={"v_target": v_target, "route_index": float(i), "alpha": alpha, "operator_lateral_error": e_lat},
        )
