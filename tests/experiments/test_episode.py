"""The episode runner: rates, stop conditions, log, determinism, camera hook."""

import math

import numpy as np
import pytest

from optnav.experiments.episode import derive_seed, run_episode
from optnav.messages import Action, CameraFrame, Controller
from optnav.scenario import load_scenario
from repo_paths import ROOT


@pytest.fixture(scope="module")
def short_run(short_scenario):
    return run_episode(short_scenario)


def test_runs_to_route_end_at_control_rate(short_run, short_scenario):
    r = short_run
    assert r.stop_reason == "route end reached"
    t = r.log["t"].to_numpy()
    dt = 1.0 / short_scenario.sim.control_hz
    np.testing.assert_allclose(np.diff(t), dt, atol=1e-12)
    assert r.metrics["ticks"] == len(r.log)
    assert r.metrics["sim_time_s"] == pytest.approx(len(r.log) * dt)
    for col in ("t", "x", "y", "yaw", "v", "steer", "steer_cmd", "motor", "v_target"):
        assert col in r.log.columns
    assert r.metrics["route_completed"] is True
    # the robot ends at the end of the route (the gate is the plane through the last point)
    end = r.route.xy[-1]
    assert np.hypot(*(r.driven_xy[-1] - end)) < 0.2
    assert r.events[-1][1] == "stop: route end reached"


def test_gps_fixes_logged_at_gps_rate(short_run, short_scenario):
    rate = short_scenario.sensors.gps.rate_hz
    n = len(short_run.gps_fixes)
    assert n == pytest.approx(short_run.metrics["sim_time_s"] * rate, abs=2)
    assert set(short_run.gps_fixes.columns) >= {"time", "lat", "lon", "fix_quality"}
    # the reference driver recorded every (finite) fix as a waypoint
    assert len(short_run.waypoints) == int(np.isfinite(short_run.gps_fixes["lat"]).sum())


def test_same_seed_same_numbers(short_run, short_scenario):
    again = run_episode(short_scenario)
    a = {k: v for k, v in short_run.metrics.items() if k != "wall_time_s"}
    b = {k: v for k, v in again.metrics.items() if k != "wall_time_s"}
    assert a == b
    np.testing.assert_array_equal(short_run.log.to_numpy(), again.log.to_numpy())


def test_other_seed_other_noise_on_the_same_field(short_run, short_scenario):
    other = run_episode(short_scenario, seed=short_scenario.seed + 1)
    assert other.metrics["seed"] == short_scenario.seed + 1
    # one field: the truth driver drives the same ground the same way; the sensors read it anew
    assert other.metrics["lateral_error_mean_cm"] == short_run.metrics["lateral_error_mean_cm"]
    assert not np.array_equal(other.gps_fixes[["lat", "lon"]].to_numpy(), short_run.gps_fixes[["lat", "lon"]].to_numpy())
    moved = run_episode(short_scenario.model_copy(update={"field": short_scenario.field.model_copy(update={"seed": 1})}))
    assert moved.metrics["lateral_error_mean_cm"] != short_run.metrics["lateral_error_mean_cm"]  # another field


def test_derived_seeds_are_distinct_and_stable():
    seeds = [derive_seed(7, s) for s in ("world", "sensors", "camera", "controller")]
    assert len(set(seeds)) == 4
    assert seeds == [derive_seed(7, s) for s in ("world", "sensors", "camera", "controller")]


class _Straight(Controller):
    """Constant motor, straight steering; optional stop after n ticks; records camera frames."""

    def __init__(self, n_stop=None, needs_camera=False):
        self.n_stop = n_stop
        self.needs_camera = needs_camera
        self.frames = []
        self.k = 0

    def reset(self, ctx):
        self.ctx = ctx

    def step(self, obs):
        if obs.camera is not None:
            self.frames.append(obs.t)
        self.k += 1
        done = self.n_stop is not None and self.k >= self.n_stop
        ev = ("mode: first tick",) if self.k == 1 else ()
        return Action(motor=0.3, steer=0.0, info={"k": float(self.k)}, events=ev, done=done, stop_reason="test stop" if done else "")


def test_controller_done_stops_the_run(short_scenario):
    r = run_episode(short_scenario, controller=_Straight(n_stop=10))
    assert r.stop_reason == "test stop"
    assert len(r.log) == 10
    assert r.log["k"].tolist() == [float(i) for i in range(1, 11)]
    assert (0.0, "mode: first tick") in r.events


def test_max_time_stops_the_run(short_scenario):
    r = run_episode(short_scenario, controller=_Straight(), max_time=2.0)
    assert r.stop_reason == "max_time"
    assert len(r.log) == 40
    assert r.metrics["route_completed"] is False


class _FakeCamera:
    rate_hz = 5.0

    def __init__(self):
        self.calls = 0

    def frame(self, truth):
        self.calls += 1
        return CameraFrame(t=truth.t, image=np.zeros((2, 2, 3), np.uint8))


def test_camera_hook_at_camera_rate(short_scenario):
    cam = _FakeCamera()
    ctl = _Straight(needs_camera=True)
    r = run_episode(short_scenario, controller=ctl, camera=cam, max_time=3.0)
    assert cam.calls == 15  # 3 s at 5 fps
    np.testing.assert_allclose(np.diff(ctl.frames), 0.2, atol=1e-9)
    assert len(r.log) == 60


def test_default_max_time_covers_slow_route(short_run):
    from optnav.experiments.termination import default_max_time

    route = short_run.route
    assert default_max_time(route) > route.length / float(np.min(route.speed))
    assert math.isfinite(default_max_time(route))


def test_end_gate_ignores_passing_near_the_end_early():
    from types import SimpleNamespace

    from optnav.experiments.termination import EndGate

    # a U route: out along y=0 to x=10, around, back along y=1 to x=0.3, ending near the start
    s1 = np.arange(0.0, 10.0, 0.03)
    th = np.linspace(-np.pi / 2, np.pi / 2, 53)
    back = np.arange(10.0, 0.3, -0.03)
    xy = np.vstack([np.column_stack([s1, 0 * s1]), np.column_stack([10 + 0.5 * np.cos(th), 0.5 + 0.5 * np.sin(th)]),
                    np.column_stack([back, np.ones_like(back)])])
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    yaw = np.r_[np.arctan2(*np.diff(xy, axis=0).T[::-1]), np.pi]
    gate = EndGate(SimpleNamespace(xy=xy, s=s, yaw=yaw))
    # driving the outbound leg near the start: the end (x=0.3, y=1) is 1 m away, must not fire
    hits = [gate.reached(x, 0.05) for x in np.arange(0.0, 10.0, 0.04)]
    assert not any(hits)
    for p in np.column_stack([10 + 0.5 * np.cos(th), 0.5 + 0.5 * np.sin(th)]):
        assert not gate.reached(*p)
    hits = [gate.reached(x, 1.02) for x in np.arange(10.0, 0.0, -0.04)]
    first = int(np.argmax(hits))
    assert any(hits) and np.arange(10.0, 0.0, -0.04)[first] <= 0.3 + 1e-9


def test_default_synthetic_camera_for_controllers_that_need_one(short_scenario):
    ctl = _Straight(needs_camera=True)
    run_episode(short_scenario, controller=ctl, max_time=1.0)
    rate = short_scenario.camera.rate_hz
    assert len(ctl.frames) == round(1.0 * rate)
    np.testing.assert_allclose(np.diff(ctl.frames), 1.0 / rate, atol=1e-9)


def test_metrics_name_the_controller_that_drove(short_scenario):
    r = run_episode(short_scenario, controller=_Straight(n_stop=3))
    assert r.metrics["controller"] == "_Straight"


def test_terminated_and_truncated_as_gymnasium_defines_them(short_run, short_scenario):
    assert short_run.terminated and not short_run.truncated  # route end reached: the task ended
    done = run_episode(short_scenario, controller=_Straight(n_stop=3))
    assert done.terminated and not done.truncated
    cut = run_episode(short_scenario, controller=_Straight(), max_time=1.0)
    assert cut.truncated and not cut.terminated and cut.stop_reason == "max_time"


def test_controller_protocol_defaults_and_refusal(short_scenario):
    ctl = _Straight()
    assert ctl.name == "_Straight" and ctl.waypoints is None and ctl.needs_camera is False

    class NotAController:
        def step(self, obs):
            return Action(0.0, 0.0)

    with pytest.raises(TypeError, match="optnav.messages.Controller"):
        run_episode(short_scenario, controller=NotAController(), max_time=1.0)


def test_example_controller_holds_its_heading_and_stops_where_it_says(short_scenario):
    import runpy

    example = ROOT / "examples" / "straight_line_controller.py"
    StraightLine = runpy.run_path(str(example))["StraightLine"]
    r = run_episode(short_scenario, controller=StraightLine(distance=4.0))
    assert r.stop_reason == "distance driven" and r.terminated
    assert r.metrics["controller"] == "straight_line"
    start = r.route.xy[0]
    assert 4.0 <= np.hypot(*(r.final_state.pose[:2] - start)) < 4.2
    heading_err = np.remainder(r.log["yaw"].to_numpy() - r.route.yaw[0] + np.pi, 2 * np.pi) - np.pi
    assert np.abs(heading_err).max() < np.radians(3.0)
    assert r.log["driven_m"].iloc[-1] >= 4.0


class _Stalled(Controller):
    """Holds full left lock and no drive: the robot never moves (a stall at a headland)."""

    mode = "crawl"

    def reset(self, ctx):
        pass

    def step(self, obs):
        return Action(motor=0.0, steer=0.6, info={"v_target": 0.5})


def test_a_stalled_robot_stops_stuck_within_the_progress_window(short_scenario, short_overrides):
    sc = load_scenario("default", short_overrides + ["sim.stuck_time=4.0"])
    r = run_episode(sc, controller=_Stalled())
    assert r.stop_reason.startswith("stuck: less than 0.25 m of progress along the route in 4.0 s (sim.stuck_time)")
    assert r.truncated and not r.terminated  # a limit put on the episode, like max_time (module doc)
    assert r.metrics["sim_time_s"] == pytest.approx(4.0) and len(r.log) == 80  # long before max_time
    end = r.final_state  # (it rolls a few cm on the rough ground's slope)
    assert math.hypot(end.x - r.route.xy[0, 0], end.y - r.route.xy[0, 1]) < 0.25
    for part in (f"at x = {end.x:.2f} m, y = {end.y:.2f} m", f"m of the route's {r.route.length:.1f} m",
                 "mode 'crawl'", "commanding motor +0.00, steer +34.4°, v_target 0.50 m/s", f"speed {end.vx:.2f} m/s"):
        assert part in r.stop_reason, part
    along = float(r.stop_reason.split(" m of the route's")[0].rsplit(" ", 1)[1])
    assert 0.0 <= along < 0.25
    assert r.events[-1] == (4.0, f"stop: {r.stop_reason}")


def test_progress_resets_the_window_and_the_checker_can_be_off(short_scenario, short_overrides):
    # driving straight makes progress for the first metres of the row: no stall until it leaves the route
    sc = load_scenario("default", short_overrides + ["sim.stuck_time=3.0"])
    moving = run_episode(sc, controller=_Straight(), max_time=6.0)
    assert moving.stop_reason == "max_time"
    none = short_scenario.model_copy(update={"sim": short_scenario.sim.model_copy(update={"stuck_time": None})})
    still = run_episode(none, controller=_Stalled(), max_time=30.0)
    assert still.stop_reason == "max_time" and still.metrics["sim_time_s"] == pytest.approx(30.0)


@pytest.mark.parametrize("bad", ["sim.stuck_time=0", "sim.stuck_time=-5", "sim.stuck_distance=0", "sim.stuck_time=1e9"])
def test_progress_checker_keys_are_validated(bad):
    from optnav.config import ConfigError

    with pytest.raises(ConfigError, match=bad.split("=")[0].replace(".", r"\.")):
        load_scenario("default", [bad])
