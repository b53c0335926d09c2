"""A controller in ~20 lines (the :class:`optnav.messages.Controller` protocol), run in the simulator."""
import math

from optnav.messages import Action, Controller, EpisodeContext, Observation


class StraightLine(Controller):  # hold the start heading, stop after `distance` m
    name = "straight_line"

    def __init__(self, distance: float = 5.0, motor: float = 0.3, gain: float = 1.5) -> None:
        self.distance, self.motor, self.gain = distance, motor, gain

    def reset(self, ctx: EpisodeContext) -> None:
        (self.x0, self.y0), self.yaw0 = ctx.route.xy[0], float(ctx.route.yaw[0])

    def step(self, obs: Observation) -> Action:
        s = obs.truth  # a demonstration: a real controller estimates its pose
        heading_err = math.remainder(self.yaw0 - s.yaw, math.tau)  # [rad], in [-π, π]
        driven = math.hypot(s.x - self.x0, s.y - self.y0)  # [m] from the start
        if driven >= self.distance:
            return Action(0.0, 0.0, {"driven_m": driven}, done=True, stop_reason="distance driven")
        return Action(self.motor, self.gain * heading_err, {"driven_m": driven})


if __name__ == "__main__":
    from optnav.experiments.episode import run_episode
    from optnav.scenario import load_scenario

    res = run_episode(load_scenario("default", ["field.row_length=10"]), controller=StraightLine())
    print(f"{res.stop_reason} after {res.metrics['sim_time_s']:.1f} s; final heading error "
          f"{math.degrees(math.remainder(res.final_state.yaw - res.route.yaw[0], math.tau)):.2f} deg")
