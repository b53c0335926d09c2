"""The Gymnasium environment ``optnav/RowField-v0``: API conformance (no checker warnings),
normalised spaces, the bounded reward and its shape, episode ends, the stuck timer, seeding,
render, Gymnasium and Stable-Baselines3 vector envs."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import optnav.envs  # noqa: F401  (registers the env)
from optnav.envs import ROW_FIELD_ID, PathPursuit, Reward, RowFieldEnv, StepInfo
from optnav.envs import render as top_view
from optnav.messages import TrueState

# a short route on flat ground: a reset (field, terrain, world) costs milliseconds
SHORT = ["field.row_length=8", "route.n_paths=2", "terrain.roughness=0"]


def make(**kw):
    return gym.make(ROW_FIELD_ID, scenario="default", overrides=SHORT, **kw)


def run(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    rewards, infos, observations = [], [info], [obs]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        rewards.append(r)
        infos.append(info)
        observations.append(obs)
        if term or trunc:
            return np.array(rewards), infos, term, trunc, observations


STAND = lambda obs: np.array([-1.0, 0.0], dtype=np.float32)  # noqa: E731  (min speed: 0 m/s)


@pytest.mark.parametrize("kw", [{}, {"sensors": True, "action": "motor_steer"}])
def test_check_env_passes_without_a_warning(kw):
    env = make(render_mode="rgb_array", **kw)
    assert env.spec.id == ROW_FIELD_ID and isinstance(env.unwrapped, RowFieldEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning (unbounded, unnormalised, ...) fails
        check_env(env.unwrapped)


def test_stable_baselines3_checker_passes_without_a_warning():
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_checker.check_env(make().unwrapped, warn=True)


def test_spaces_are_normalised_and_bounded():
    env = make(sensors=True, estimate=True)
    assert env.action_space.low.tolist() == [-1.0, -1.0] and env.action_space.high.tolist() == [1.0, 1.0]
    for key, box in env.observation_space.spaces.items():
        assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high)), key
        assert box.low.min() >= -1.0 and box.high.max() <= 1.0, key
    # the action in SI units: speed [m/s] from min to max, steering ±max_steer [rad]
    u, veh = env.unwrapped, env.unwrapped.scenario.vehicle
    np.testing.assert_allclose(u.to_physical([-1, -1]), [veh.min_speed, -veh.max_steer])
    np.testing.assert_allclose(u.to_physical([1, 1]), [veh.max_speed, veh.max_steer])
    np.testing.assert_allclose(u.to_physical(u.from_physical(0.8, 0.1)), [0.8, 0.1], rtol=1e-6)


def test_random_rollout_stays_in_the_spaces_and_the_reward_bounds():
    env = make(sensors=True)
    lo, hi = Reward().range
    env.action_space.seed(1)
    obs, _ = env.reset(seed=1)
    ends = []
    for _ in range(1000):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert lo <= r <= hi
        if term or trunc:
            assert term != trunc and info["stop_reason"]
            ends.append(info["stop_reason"])
            with pytest.raises(RuntimeError, match="reset"):
                env.step(env.action_space.sample())
            obs, _ = env.reset()
    assert ends and all(e.startswith(("off route", "stuck", "route end")) for e in ends), ends


def test_pursuit_completes_the_route_earning_about_one_per_tick():
    env = make()
    rewards, infos, term, trunc, obs = run(env, PathPursuit(env))
    assert (term, trunc) == (True, False) and infos[-1]["stop_reason"] == "route end reached"
    assert rewards[-1] == 1.0 and infos[-1]["reward_terms"]["goal"] == 1.0
    assert max(abs(i["lateral"]) for i in infos) < 0.5  # well inside the path (rows 0.97 m apart)
    assert infos[-1]["crop_contacts"] == 0
    # at the reference speed, on the route: close to the most a tick can earn
    assert 0.8 < rewards[:-1].mean() <= 1.0
    # the look-ahead points lie ahead of the robot, in the horizon's units
    p = obs[50]["path"].reshape(-1, 2)
    assert np.all(p[:, 0] > 0.0) and p[-1, 0] == pytest.approx(1.0, abs=0.1)


def test_standing_still_earns_nothing_and_the_stuck_timer_shows_the_end_coming():
    env = gym.make(ROW_FIELD_ID, scenario="default", overrides=[*SHORT, "sim.stuck_time=2"])
    rewards, infos, term, trunc, obs = run(env, STAND)
    assert (term, trunc) == (True, False) and infos[-1]["stop_reason"].startswith("stuck")
    assert len(rewards) == pytest.approx(2.0 / 0.05, abs=1)
    assert np.all(rewards[:-1] == 0.0) and rewards[-1] == -1.0  # nothing, then the failure
    timer = np.array([o["timers"][0] for o in obs[:-1]])
    np.testing.assert_allclose(timer, np.arange(len(timer)) * 0.05 / 2.0, atol=0.03)  # seconds waited / stuck_time
    assert timer[-1] > 0.9


def test_driving_beats_standing_still_and_progress_is_proportional_to_speed():
    env = make()
    standing = run(env, STAND)[0].sum()
    slow = run(env, lambda obs: PathPursuit(env, speed=0.3)(obs))[0]
    assert slow.sum() > 50.0 > 0.0 > standing
    assert 0.3 < slow[:-1].mean() < 0.5  # 0.3 of the route's 0.8 m/s (0.5 in turns)


def test_time_limit_is_truncated_not_terminated():
    env = make(max_time=1.0)
    rewards, infos, term, trunc, _ = run(env, PathPursuit(env))
    assert (term, trunc) == (False, True) and infos[-1]["stop_reason"] == "max_time"
    assert len(rewards) == 20 and infos[-1]["reward_terms"]["failure"] == 0.0


def test_leaving_the_route_is_terminated_as_a_failure():
    env = make()
    rewards, infos, term, trunc, _ = run(env, lambda obs: np.array([0.0, 0.9], dtype=np.float32))
    assert (term, trunc) == (True, False) and infos[-1]["stop_reason"].startswith("off route")
    assert abs(infos[-1]["lateral"]) > env.unwrapped.scenario.field.row_spacing
    assert rewards[-1] == -1.0 and infos[-1]["reward_terms"]["failure"] == -1.0


def test_motor_actions_drive_forward_and_reverse():
    env = make(action="motor_steer")
    for motor, sign in ((0.6, 1.0), (-0.6, -1.0)):
        env.reset(seed=0)
        for _ in range(20):
            obs, *_ = env.step(np.array([motor, 0.0], dtype=np.float32))
        assert sign * obs["motion"][0] * env.unwrapped.scales.speed > 0.2  # encoder speed [m/s]


def test_a_replaced_reward_function_is_used():
    seen = []
    env = make(reward_fn=lambda s: (seen.append(s), s.speed)[1])
    env.reset(seed=0)
    for _ in range(10):
        _, r, *_ = env.step(env.unwrapped.from_physical(0.8, 0.0))
        assert r == seen[-1].truth.vx
    assert isinstance(seen[-1], StepInfo) and seen[-1].speed > 0.0 and seen[-1].v_ref == 0.8


def _step(**kw):
    truth = TrueState(0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
    base = dict(dt=0.05, progress=0.02, s=1.0, lateral=0.0, heading_error=0.0, speed=0.4, v_ref=0.8, crop_contacts=0,
                end_crossed=False, failed=False, terminated=False, truncated=False, reason="", action=np.zeros(2),
                truth=truth)
    return StepInfo(**{**base, **kw})


def test_reward_law_and_weights():
    r = Reward(lateral_scale=0.2, crop=0.5)
    assert r(_step()) == pytest.approx(0.5)  # half the reference speed: half the progress reward
    assert r(_step(progress=0.1)) == 1.0  # faster than the reference earns no more
    assert r(_step(lateral=0.2)) == pytest.approx(0.5 * math.exp(-0.5))  # the offset scales progress down
    assert r(_step(progress=-0.02, lateral=0.3)) == pytest.approx(-0.5)  # driving back: penalised, not scaled
    assert r(_step(progress=0.0)) == 0.0  # standing still
    assert r(_step(crop_contacts=3)) == pytest.approx(0.5 - 0.5)  # one crop cost per tick with contacts
    assert r(_step(end_crossed=True)) == 1.0 and r(_step(failed=True)) == -1.0
    assert r.range == (-1.5, 1.0)
    for bad in ({"lateral_scale": 0.0}, {"crop": 2.0}, {"goal": -1.0}, {"failure": math.nan}):
        with pytest.raises(ValueError, match="reward weights"):
            Reward(**bad)


def test_same_seed_same_rollout_other_seed_other_field():
    def rollout(seed, n=60):
        env = make(sensors=True)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs["gps"].copy()]
        for _ in range(n):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(np.concatenate([obs["gps"], obs["imu"].ravel(), obs["track"], [r]]))
            if term or trunc:
                obs, _ = env.reset()
        return env, out

    env_a, a = rollout(5)
    _, b = rollout(5)
    env_c, c = rollout(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a[1:], c[1:]))
    assert not np.array_equal(env_a.unwrapped.episode.field.plants, env_c.unwrapped.episode.field.plants)


def test_reset_seed_is_the_run_episode_seed():
    from optnav.sim2d.field import generate_field

    env = make()
    env.reset(seed=11)
    np.testing.assert_array_equal(env.unwrapped.episode.field.plants, generate_field(env.unwrapped.scenario.field, 11).plants)


def test_render_is_an_rgb_top_view_centred_on_the_robot():
    env = make(render_mode="rgb_array", render_size=(200, 160), render_extent=8.0)
    pursue = PathPursuit(env)
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        obs, *_ = env.step(pursue(obs))
    img = env.render()
    assert img.shape == (160, 200, 3) and img.dtype == np.uint8
    assert tuple(img[80, 100]) == top_view.CHASSIS
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert {top_view.PLANT, top_view.SOIL} <= colours
    assert np.any(np.all(img == top_view.DRIVEN, axis=-1))


def test_gymnasium_vector_env_of_four():
    envs = gym.make_vec(ROW_FIELD_ID, num_envs=4, vectorization_mode="sync", scenario="default", overrides=SHORT)
    obs, infos = envs.reset(seed=0)
    assert obs["path"].shape == (4, 20) and obs["timers"].shape == (4, 3)
    assert list(infos["seed"]) == [0, 1, 2, 3]  # one seed per sub-env: four fields
    envs.action_space.seed(0)
    for _ in range(30):
        obs, rewards, term, trunc, infos = envs.step(envs.action_space.sample())
        assert rewards.shape == (4,) and np.all(np.isfinite(rewards))
        assert envs.observation_space.contains(obs)
    envs.close()


def test_stable_baselines3_vector_env_of_four_steps_and_trains():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(lambda: make(), n_envs=4, seed=0)
    obs = venv.reset()
    assert obs["path"].shape == (4, 20)
    obs, rewards, dones, infos = venv.step(np.zeros((4, 2), dtype=np.float32))
    assert rewards.shape == (4,) and len(infos) == 4
    model = sb3.PPO("MultiInputPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64
    venv.close()


def test_estimate_camera_and_perception_observations():
    env = gym.make(
        ROW_FIELD_ID, scenario="default",
        overrides=[*SHORT, "camera.width=64", "camera.height=36", "perception.mode=oracle"],
        estimate=True, camera=True, perception=True, path_pose="estimate",
    )
    pursue = PathPursuit(env)
    obs, _ = env.reset(seed=0)
    assert obs["camera"].shape == (36, 64, 3) and obs["camera"].any()
    for _ in range(20):  # the EKF averages the compass at standstill for ekf.init_time (1 s)
        obs, *_ = env.step(STAND(obs))
    for _ in range(30):
        obs, *_ = env.step(pursue(obs))
    assert env.observation_space.contains(obs)
    est, k = obs["estimate"], env.unwrapped.scales
    t = env.unwrapped.episode.truth
    assert est[5] == 1.0 and math.hypot(est[0] * k.extent - t.x, est[1] * k.extent - t.y) < 0.2
    assert math.atan2(est[3], est[2]) == pytest.approx(t.yaw, abs=0.1)
    assert obs["path"].any() and abs(obs["track"][0] * k.max_lateral) < 0.3
    assert obs["perception"][0] == 1.0 and abs(obs["perception"][3] * k.row_spacing) < 0.3


@pytest.mark.parametrize(
    "kw, match",
    [({"action": "torque"}, "action 'torque'"), ({"path_pose": "estimate"}, "needs estimate=True"),
     ({"max_lateral": 0.0}, "max_lateral"), ({"render_mode": "human"}, "render_mode")],
)
def test_bad_arguments_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        RowFieldEnv("default", SHORT, **kw)


def test_bench_env_reports_one_env_and_a_vector_of_four(capsys):
    import json

    from optnav.cli import main

    assert main(["bench", "env", "--json", "--row-length", "4", "--repeats", "1", "--vector-steps", "10"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["vector_num_envs"] == 4 and out["vector_mode"] == "sync" and out["stop_reason"] == "route end reached"
    assert out["steps_per_s"] > 0 and out["vector_steps_per_s"] == pytest.approx(4 * out["vector_calls_per_s"])
