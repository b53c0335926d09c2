"""``optnav/RowField-v0``: the field simulator as a Gymnasium environment.

One ``step`` is one control tick (1 / ``sim.control_hz``, 50 ms by default) of the same episode
the command line runs (:class:`optnav.experiments.episode.Episode`: field, route, pymunk world,
sensors, camera, end gate, progress checker and log, seeded as ``run_episode`` seeds them); the
agent's action takes the place of a controller's.

Action (``Box`` float32 (2,) in [-1, 1]², clipped to it; :meth:`RowFieldEnv.to_physical`
maps it to SI units and :meth:`RowFieldEnv.from_physical` back):

* ``action="speed_steer"`` (default): a[0] → target forward speed from ``vehicle.min_speed``
  (a[0] = -1) to ``vehicle.max_speed`` (+1), a[1] → steering set-point δ_ref = a[1] ·
  ``vehicle.max_steer`` [rad]; the scenario's PID speed loop (``pid``, on the wheel-encoder
  speed) turns the speed into a motor command and the steering actuator tracks δ_ref at its
  rate limit, as on the rover;
* ``action="motor_steer"``: a[0] is the motor command (full reverse … full forward), a[1] as above.

Observation: the normalised, bounded ``Dict`` of :mod:`optnav.envs.observation` (the route
ahead as look-ahead points, lateral and heading error, motion, the stuck timer; optionally the
raw sensors, the EKF estimate, the camera image and the perception output).

Reward: ``reward_fn(StepInfo) -> float``, default :class:`optnav.envs.reward.Reward`
(bounded per tick: progress along the route at the reference speed, scaled down by the
lateral offset; crop contacts; goal and failure; nothing for standing still); ``info``
carries its terms.

Episode end, as Gymnasium defines it (``terminated``: a terminal state of the task, do not
bootstrap; ``truncated``: cut off from outside it, by the time limit):

* terminated, success: the robot crossed the end of the route (``"route end reached"``);
* terminated, failure: stuck — less than ``sim.stuck_distance`` of route progress in
  ``sim.stuck_time`` (the runner's progress checker); off the route — the rear-axle midpoint
  more than ``max_lateral`` from it (default ``field.row_spacing``: a full row over, the
  robot has driven across a crop row); the physics state not finite (crashed);
* truncated: the time limit (``sim.max_time``, else route length / slowest reference speed × 3
  + 20 s, or the ``max_time`` argument).

``optnav run`` counts a stall as a truncation (``optnav.experiments.episode``): there the
stall is a limit on a fixed controller's run. Here the agent chooses the speed, so standing
still is a failure of its policy that the reward must see: a terminal state with the failure
penalty.

Seeding: ``reset(seed=s)`` runs the episode ``run_episode(scenario, seed=s)`` would with
``field.seed = s`` (same field, sensor noise and terrain) — each episode a new field unless the
scenario pins one with ``field.seed``; a ``reset()`` without a seed draws the next episode seed from the
env's ``np_random``, so a seeded sequence of resets is reproducible.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from optnav.envs.observation import Scales, SensorHold, observation_space, perception_vector, unit
from optnav.envs.render import TopView
from optnav.envs.reward import Reward, StepInfo
from optnav.experiments.episode import Episode
from optnav.experiments.termination import MAX_TIME, ROUTE_END
from optnav.geometry import wrap_angle
from optnav.messages import Action
from optnav.navigators.common import make_localizer, make_perception, to_frame
from optnav.scenario import Scenario, load_scenario

ACTIONS = ("speed_steer", "motor_steer")
PATH_POSES = ("truth", "estimate")
SEED_MAX = 2**31 - 1  # Scenario.seed's range
# projection window along the route, (behind, ahead) [m]: wider than one tick's travel
# (≤ max_speed × dt ≈ 6 cm) so the foot point follows the robot without jumping to a parallel path
_TRACK_WINDOW = (1.0, 3.0)


class RowFieldEnv(gym.Env):
    """The field simulator as a Gymnasium environment (module docstring).

    ``scenario``: a :class:`~optnav.scenario.Scenario`, a built-in name or a TOML path (with
    ``overrides``, ``key=value`` strings as ``--set``). ``path_points`` route points every
    ``path_spacing`` m in the ``path`` entry. ``sensors``: observe the GPS and IMUs too.
    ``max_lateral`` [m] ends an episode off the route (None: ``field.row_spacing``).
    ``render_size`` (width, height) [px] and ``render_extent`` [m] across for
    ``render_mode="rgb_array"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: Scenario | str = "default",
        overrides: list[str] | None = None,
        *,
        action: Literal["speed_steer", "motor_steer"] = "speed_steer",
        sensors: bool = False,
        estimate: bool = False,
        camera: bool = False,
        perception: bool = False,
        path_points: int = 10,
        path_spacing: float = 0.5,
        path_pose: Literal["truth", "estimate"] = "truth",
        reward_fn: Callable[[StepInfo], float] | None = None,
        max_time: float | None = None,
        max_lateral: float | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (400, 400),
        render_extent: float = 10.0,
    ) -> None:
        if isinstance(scenario, Scenario):
            if overrides:
                scenario = _with_overrides(scenario, overrides)
        else:
            scenario = load_scenario(scenario, overrides)
        if action not in ACTIONS:
            raise ValueError(f"action {action!r}: expected one of {', '.join(ACTIONS)}")
        if path_pose not in PATH_POSES:
            raise ValueError(f"path_pose {path_pose!r}: expected one of {', '.join(PATH_POSES)}")
        if path_pose == "estimate" and not estimate:
            raise ValueError("path_pose='estimate' needs estimate=True (the EKF runs only then)")
        if not (isinstance(path_points, int) and path_points >= 1) or not path_spacing > 0.0:
            raise ValueError(f"path_points ({path_points}) must be an integer >= 1 and path_spacing ({path_spacing} m) > 0")
        if max_lateral is not None and not max_lateral > 0.0:
            raise ValueError(f"max_lateral {max_lateral} m must be > 0")
        if max_time is not None and not max_time > 0.0:
            raise ValueError(f"max_time {max_time} s must be > 0")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self.scenario = scenario
        self.action_kind = action
        self.use_sensors, self.use_estimate = bool(sensors), bool(estimate)
        self.use_camera, self.use_perception = bool(camera), bool(perception)
        self.path_offsets = path_spacing * np.arange(1, path_points + 1, dtype=float)
        self.path_pose = path_pose
        self.reward_fn = reward_fn if reward_fn is not None else Reward()
        self.max_time = max_time
        self.max_lateral = float(max_lateral) if max_lateral is not None else scenario.field.row_spacing
        self.scales = Scales.of(scenario, path_points * path_spacing, self.max_lateral)
        self.render_mode = render_mode
        self.render_size, self.render_extent = (int(render_size[0]), int(render_size[1])), float(render_extent)

        veh = scenario.vehicle
        one = np.ones(2, dtype=np.float32)
        self.action_space = spaces.Box(-one, one, dtype=np.float32)
        # physical bounds of the action: (speed [m/s] or motor [-1, 1], steering set-point [rad])
        first = (veh.min_speed, veh.max_speed) if action == "speed_steer" else (-1.0, 1.0)
        self.action_low = np.array([first[0], -veh.max_steer])
        self.action_high = np.array([first[1], veh.max_steer])
        self.observation_space = observation_space(
            scenario, path_points, self.use_sensors, self.use_estimate, self.use_camera, self.use_perception
        )
        self.dt = 1.0 / scenario.sim.control_hz
        self.episode: Episode | None = None  # the live episode (its log, world, route), after reset
        self._ended = True

    # ------------------------------------------------------------------ units

    def to_physical(self, action) -> np.ndarray:
        """A normalised action in [-1, 1]² → (speed [m/s] or motor, steering set-point [rad])."""
        a = np.clip(np.asarray(action, dtype=float).reshape(2), -1.0, 1.0)
        return self.action_low + (a + 1.0) * 0.5 * (self.action_high - self.action_low)

    def from_physical(self, first: float, steer: float) -> np.ndarray:
        """(speed [m/s] or motor, steering set-point [rad]) → the normalised action (clipped)."""
        a = 2.0 * (np.array([first, steer], dtype=float) - self.action_low) / (self.action_high - self.action_low) - 1.0
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not 0 <= seed <= SEED_MAX:
            raise ValueError(f"seed {seed}: expected 0 … {SEED_MAX} (the range of scenario.seed)")
        super().reset(seed=seed)
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, SEED_MAX, endpoint=True))
        sc = self.scenario
        if sc.field.seed is None:
            # an agent should meet many fields: each episode's ground comes from its seed unless
            # the scenario pins one field (field.seed), as `optnav run` trials do
            sc = sc.model_copy(update={"field": sc.field.model_copy(update={"seed": ep_seed})})
        ep = Episode(sc, ep_seed, self.use_camera or self.use_perception, max_time=self.max_time)
        ep.start()
        self.episode, self.episode_seed = ep, ep_seed
        self.route = ep.route
        self.sensors = SensorHold(sc, ep.field.geo, self.scales, self.use_sensors)
        self.localizer = make_localizer(sc) if self.use_estimate else None
        self.perceive = make_perception(sc) if self.use_perception else None
        if self.perceive is not None:  # each episode its own perception error stream, as the navigators'
            self.perceive.reset(ep.context().seed)
        self._est_hint: int | None = None
        self._view: TopView | None = None
        cam = sc.camera
        self._frame = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)  # until the first frame
        self._percept = np.zeros(6, dtype=np.float32)
        proj = self.route.project((ep.truth.x, ep.truth.y), hint=0, window=_TRACK_WINDOW)
        self._hint, self._s, self._contacts = int(proj.index), float(proj.s), 0
        self._obs = self._observe(proj)
        self._ended = False
        return self._obs, self._info(proj, reason="")

    def step(self, action):
        if self.episode is None or self._ended:
            raise RuntimeError("RowFieldEnv.step: call reset() first" + (" (the episode has ended)" if self.episode else ""))
        ep = self.episode
        raw = np.asarray(action, dtype=np.float32).reshape(self.action_space.shape)
        if not np.isfinite(raw).all():  # np.clip passes NaN through to the actuators: refuse it here
            raise ValueError(f"RowFieldEnv.step: action {raw.tolist()} is not finite (tick {ep.k}); an agent's action "
                             f"must be finite numbers in {self.action_space.low.tolist()}..{self.action_space.high.tolist()}")
        a = np.clip(raw, -1.0, 1.0)
        done, cut = ep.apply(self._raw, self._actuate(a))
        truth = ep.truth
        finite = math.isfinite(truth.x) and math.isfinite(truth.y) and math.isfinite(truth.yaw)
        proj = self.route.project((truth.x, truth.y), hint=self._hint, window=_TRACK_WINDOW) if finite else None
        if proj is not None:
            progress = float(proj.s) - self._s
            self._hint, self._s = int(proj.index), float(proj.s)
        else:
            progress = 0.0
        new_contacts = int(ep.world.crop_contacts) - self._contacts
        self._contacts += new_contacts

        end_crossed = done == ROUTE_END
        reason = done or cut
        if not reason and proj is not None and abs(proj.lateral) > self.max_lateral:
            reason = f"off route: {abs(proj.lateral):.2f} m from it (max_lateral {self.max_lateral:g} m)"
        truncated = reason == MAX_TIME
        terminated = bool(reason) and not truncated
        failed = terminated and not end_crossed
        self._ended = terminated or truncated
        if finite:
            self._obs = self._observe(proj)  # else: the last observation stands (the state has no reading)
        step = StepInfo(
            dt=self.dt, progress=progress, s=self._s,
            lateral=float(proj.lateral) if proj is not None else math.nan,
            heading_error=float(wrap_angle(truth.yaw - proj.heading)) if proj is not None else math.nan,
            speed=float(truth.vx), v_ref=float(self.route.along(self._s, self.route.speed)[0]),
            crop_contacts=new_contacts, end_crossed=end_crossed, failed=failed,
            terminated=terminated, truncated=truncated, reason=reason, action=a, truth=truth,
        )
        reward = float(self.reward_fn(step))
        info = self._info(proj, reason)
        if isinstance(self.reward_fn, Reward):
            info["reward_terms"] = self.reward_fn.terms(step)
        return self._obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        ep = self.episode
        if self._view is None:
            self._view = TopView(ep.field, ep.route, self.scenario.vehicle, self.render_size, self.render_extent)
        cols = ep.record.cols
        driven = np.column_stack([cols["x"], cols["y"]]) if cols["x"] else np.zeros((0, 2))
        t = ep.truth
        touched = np.fromiter(ep.world.contacted_plants, dtype=int)
        return self._view(t.x, t.y, t.yaw, driven, touched)

    # ------------------------------------------------------------------ parts

    def _actuate(self, a: np.ndarray) -> Action:
        """The agent's action → one tick's :class:`Action`: a motor command, or a target speed that
        the runner's speed loop (``Episode.apply``: the PID on the wheel encoders) tracks."""
        first, steer = (float(v) for v in self.to_physical(a))
        if self.action_kind != "speed_steer":
            return Action(motor=first, steer=steer)
        return Action(speed=first, steer=steer, info={"v_target": first})

    def stuck_timer(self) -> float:
        """Seconds without route progress over ``sim.stuck_time``, in [0, 1] (0 with the checker off)."""
        pc = self.episode.progress
        if not math.isfinite(pc.window):
            return 0.0
        return min(max((self.episode.k * self.dt - pc.t_ref) / pc.window, 0.0), 1.0)

    def _observe(self, proj) -> dict[str, np.ndarray]:
        """Read the sensors at the current tick and build the observation (keeps the raw one)."""
        ep, k = self.episode, self.scales
        raw = self._raw = ep.observe()
        self.sensors.update(raw)
        out: dict[str, np.ndarray] = {}
        pose = np.array([ep.truth.x, ep.truth.y, ep.truth.yaw])
        foot = proj  # the projection of the pose the path is seen from
        if self.localizer is not None:
            loc = self.localizer
            loc.step(raw.t, raw.gps, raw.imu1, raw.imu2, raw.encoders)
            est = np.zeros(6, dtype=np.float32)
            if loc.ready:
                p = loc.navsat.pose_to(ep.field.geo, loc.pose)
                est[:] = unit([p[0] / k.extent, p[1] / k.extent, math.cos(p[2]), math.sin(p[2]), loc.speed / k.speed, 1.0])
            out["estimate"] = est
            if self.path_pose == "estimate":
                if loc.ready:
                    pose = np.array([p[0], p[1], p[2]])
                    hint = self._est_hint if self._est_hint is not None else self._hint
                    foot = self.route.project(pose[:2], hint=hint, window=_TRACK_WINDOW)
                    self._est_hint = int(foot.index)
                else:
                    foot = None
        if foot is None:
            out["path"] = np.zeros(2 * len(self.path_offsets), dtype=np.float32)
            out["track"] = np.zeros(5, dtype=np.float32)
        else:
            s = float(foot.s)
            ahead = self.route.point_at(s + self.path_offsets)
            out["path"] = unit(to_frame(pose, ahead).reshape(-1) / k.horizon)
            he = float(wrap_angle(pose[2] - foot.heading))
            curv, v_ref = self.route.along(s, self.route.curvature, self.route.speed)
            out["track"] = unit([float(foot.lateral) / k.max_lateral, math.sin(he), math.cos(he),
                                 float(curv) / k.curvature, float(v_ref) / k.speed])
        odo = self.sensors.odo
        out["motion"] = unit([odo[0] / k.speed, odo[1] / k.yaw_rate, ep.truth.steer / k.steer])
        out["timers"] = unit([self.stuck_timer(), ep.k / max(ep.max_ticks, 1), self._s / max(float(self.route.length), 1e-9)])
        if self.use_sensors:
            out.update(self.sensors.sensor_entries())
        if self.use_camera:
            if raw.camera is not None:
                self._frame = raw.camera.image
            out["camera"] = np.array(self._frame, dtype=np.uint8)  # a copy: observations must not share data
        if self.perceive is not None:
            if raw.camera is not None:
                self._percept = perception_vector(self.perceive(raw.camera), k)
            out["perception"] = self._percept.copy()
        return {key: out[key] for key in self.observation_space.spaces}  # the space's key order

    def _info(self, proj, reason: str) -> dict[str, Any]:
        ep = self.episode
        return {
            "t": ep.k * self.dt,
            "seed": self.episode_seed,
            "s": self._s,
            "route_length": float(self.route.length),
            "lateral": float(proj.lateral) if proj is not None else math.nan,
            "crop_contacts": self._contacts,
            "plants_touched": len(ep.world.contacted_plants),
            "stuck_timer": self.stuck_timer(),
            "stop_reason": reason,
        }


def _with_overrides(scenario: Scenario, overrides: list[str]) -> Scenario:
    """``scenario`` with ``key=value`` overrides applied (validated again)."""
    from optnav.config import apply_overrides
    from optnav.scenario import scenario_from_dict

    return scenario_from_dict(apply_overrides(scenario.to_json_dict(), list(overrides)))
