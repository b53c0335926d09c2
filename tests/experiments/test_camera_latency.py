"""Camera frame rate and latency: a frame reaches the controller ``camera.latency`` after it was
taken, and what perception makes of it shows the world as it was then."""

from dataclasses import replace

import numpy as np
import pytest

from optnav.config import ConfigError, validate
from optnav.experiments.episode import derive_seed, episode_camera, run_episode
from optnav.messages import Action, Controller
from optnav.models.camera import CameraConfig
from optnav.perception.modes.oracle import OraclePerception
from optnav.scenario import load_scenario
from optnav.sim2d.field import generate_field

T_STEP = 1.0  # [s] the camera's view jumps sideways from the frame taken at this time on
STEP = 0.2  # [m]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("default", ["field.row_length=8", "route.n_paths=1", "camera.rate_hz=5"])


class _SteppedView:
    """The scenario's synthetic camera, its view moved ``STEP`` to the left from ``T_STEP`` on
    (the row the perception sees steps by −``STEP``): a step change in lateral offset."""

    def __init__(self, scenario, latency):
        fld = generate_field(scenario.field, scenario.seed)
        self.cam = episode_camera(scenario, fld, derive_seed(scenario.seed, "camera"))
        self.rate_hz = self.cam.rate_hz
        self.latency = latency

    def frame(self, truth):
        moved = truth.t >= T_STEP - 1e-6
        return self.cam.frame(replace(truth, y=truth.y + (STEP if moved else 0.0)))


class _Perceiver(Controller):
    """Creeps straight ahead; keeps (tick time, frame time, perceived lateral offset) per frame."""

    needs_camera = True

    def __init__(self, scenario):
        self.perceive = OraclePerception(scenario.camera, scenario.perception, seed=scenario.seed)
        self.seen = []

    def reset(self, ctx):
        self.seen.clear()

    def step(self, obs):
        if obs.camera is not None:
            r = self.perceive.process(obs.camera)
            assert r.ok, r.reason
            self.seen.append((obs.t, obs.camera.t, r.lateral_offset))
        return Action(motor=0.25, steer=0.0)


def _jump_time(scenario, latency):
    ctl = _Perceiver(scenario)
    run_episode(scenario, controller=ctl, camera=_SteppedView(scenario, latency), max_time=2.6)
    t, taken, off = np.array(ctl.seen).T
    k = int(np.argmax(np.abs(off - off[0]) > STEP / 2))  # first frame that shows the step
    assert k > 0 and abs(off[k] - off[k - 1] + STEP) < 0.03  # the row moved right by STEP
    return t, taken, k


@pytest.mark.parametrize("latency", [0.2, 0.35])
def test_latency_delays_the_perceived_step_by_latency(scenario, latency):
    t0, taken0, k0 = _jump_time(scenario, 0.0)
    t, taken, k = _jump_time(scenario, latency)
    assert taken0[k0] == pytest.approx(T_STEP) and taken[k] == pytest.approx(T_STEP)  # same frame
    assert t0[k0] == pytest.approx(T_STEP)  # no latency: seen on the tick it was taken
    assert t[k] - t0[k0] == pytest.approx(latency, abs=1e-9)  # L a multiple of the 50 ms tick: exactly L
    np.testing.assert_allclose(t - taken, latency, atol=1e-9)  # every frame, not only the step
    np.testing.assert_allclose(np.diff(taken), 0.2, atol=1e-9)  # still 5 fps


def test_latency_between_ticks_rounds_up_to_the_next_tick(scenario):
    t0, _, k0 = _jump_time(scenario, 0.0)
    t, taken, k = _jump_time(scenario, 0.182)  # the paper's U-Net time per frame
    assert 0.182 <= t[k] - t0[k0] < 0.182 + 0.05
    assert np.all((t - taken >= 0.182 - 1e-9) & (t - taken < 0.232))


def test_latency_longer_than_a_frame_period_keeps_every_frame(scenario):
    _, taken, _ = _jump_time(scenario, 0.45)  # two frames in flight at a time
    np.testing.assert_allclose(np.diff(taken), 0.2, atol=1e-9)


def test_scenario_keys_reach_the_camera_and_are_validated(scenario):
    sc = load_scenario("default", ["camera.rate_hz=5", "camera.latency=0.182"])
    cam = episode_camera(sc, generate_field(sc.field, sc.seed), seed=1)
    assert cam.rate_hz == 5.0 and cam.latency == 0.182
    for bad in (-0.1, 6.0):
        with pytest.raises(ConfigError, match="latency"):
            validate(CameraConfig, {"latency": bad}, "camera")
