"""Hybrid navigator: GPS global path + vision/DWA local planner, its mode switches and faults.

The closed-loop fault scenarios are ``slow`` (each drives a small field with one headland
turn, ~30–60 s): GPS outage mid-row, camera blackout, plant gaps, a weedy segmenter, and
both sources lost. GPS RTK-float episodes are switched off so the recording is clean and the
fault under test is the only one.
"""

from __future__ import annotations

import numpy as np
import pytest

from optnav.config import ConfigError, deep_merge, validate
from optnav.messages import CameraFrame
from optnav.navigators.hybrid import MODES, HybridConfig
from optnav.scenario import builtin_dict, scenario_from_dict

from kind_hardware import KIND_HARDWARE_TABLE


def test_config_and_registration():
    from optnav.navigators import resolve, CONTROLLERS

    with pytest.raises(ConfigError, match="hybrid.vision_timeout"):
        validate(HybridConfig, {"vision_timeout": 0}, prefix="hybrid")
    assert resolve(CONTROLLERS, "hybrid", "controller").__name__ == "HybridNavigator"
    assert resolve(CONTROLLERS, "vision", "controller").__name__ == "VisualNavigator"
    assert set(MODES) == {"wait", "gps", "dwa", "vision", "stop", "hold"}


def _scenario(**over):
    data = deep_merge(deep_merge(builtin_dict("paper-hybrid"), KIND_HARDWARE_TABLE), {
        "name": "test-hybrid",
        "field": {"n_plots": 1, "rows_per_plot": 4, "row_length": 8.0},
        "route": {"n_paths": 2},
        "perception": {"mode": "oracle"},
        "sensors": {"gps": {"float_probability": 0.0}},
        "experiment": {"kind": "single", "trials": 1},
    })
    return scenario_from_dict(deep_merge(data, over))


class BlackoutCamera:
    """Wraps the episode camera: black frames with empty masks during [start, start + duration)."""

    def __init__(self, scenario, start: float, duration: float, seed: int = 1):
        from optnav.experiments.episode import episode_camera, field_seed
        from optnav.sim2d.field import generate_field

        self.cam = episode_camera(scenario, generate_field(scenario.field, field_seed(scenario)), seed)  # the episode's ground
        self.rate_hz = scenario.camera.rate_hz
        self.window = (start, start + duration)

    def frame(self, truth):
        f = self.cam.frame(truth)
        if self.window[0] <= truth.t < self.window[1]:
            return CameraFrame(t=f.t, image=np.zeros_like(f.image), mask=np.zeros_like(f.mask), pose=f.pose)
        return f


_RECORDING: dict = {}


def _run(sc, camera=None):
    from optnav.experiments.episode import run_episode

    key = (sc.field.model_dump_json(), sc.route.model_dump_json())
    if key not in _RECORDING:  # the reference driver's recording, once per layout
        _RECORDING[key] = run_episode(sc, controller="reference", seed=sc.seed).waypoints
    return run_episode(sc, seed=sc.seed + 1, waypoints=_RECORDING[key], camera=camera)


def _events(res) -> list[str]:
    return [e for _, e in res.events]


def _finished(res) -> bool:
    return res.stop_reason in ("path end reached", "route end reached")


@pytest.mark.slow
def test_nominal_run_switches_between_dwa_in_rows_and_gps_in_turns():
    res = _run(_scenario())
    ev = _events(res)
    assert _finished(res), res.stop_reason
    assert res.metrics["crop_contacts"] == 0
    assert any(e.startswith("mode gps->dwa: path detected") for e in ev), ev
    assert any(e.startswith("mode dwa->gps:") for e in ev), ev
    m = res.log["mode"].to_numpy()
    assert np.mean(m == "dwa") > 0.4  # rows are most of the route
    assert res.metrics["lateral_error_rows_mean_cm"] < 8.0


@pytest.mark.slow
def test_gps_outage_mid_row_continues_on_vision():
    sc = _scenario(sensors={"gps": {"float_probability": 0.0, "outages": [{"start": 5.0, "duration": 4.0}]}})
    res = _run(sc)
    ev = _events(res)
    assert _finished(res), res.stop_reason
    assert res.metrics["crop_contacts"] == 0
    lost = [e for e in ev if e.startswith("mode dwa->vision: GPS lost")]
    assert lost, ev
    assert any(e.startswith("mode vision->dwa: GPS back") for e in ev), ev


@pytest.mark.slow
def test_camera_blackout_falls_back_to_gps_and_returns_to_dwa():
    sc = _scenario()
    res = _run(sc, camera=BlackoutCamera(sc, start=5.0, duration=3.0, seed=sc.seed + 1))
    ev = _events(res)
    assert _finished(res), res.stop_reason
    assert res.metrics["crop_contacts"] == 0
    i = next(i for i, e in enumerate(ev) if e.startswith("mode dwa->gps: no path"))
    assert any(e.startswith("mode gps->dwa: path detected") for e in ev[i + 1:]), ev


@pytest.mark.slow
def test_plant_gaps_and_lost_boundary_frames():
    # multi-plant gaps in the rows; the oracle mask is geometric, so the lost-boundary frames a
    # gap causes in a segmenter are modelled by frames that report no path (30 %)
    sc = _scenario(field={"gap_runs": 6, "gap_run_length": 1.5}, perception={"mode": "oracle", "oracle_dropout": 0.3})
    res = _run(sc)
    assert _finished(res), res.stop_reason
    assert res.metrics["crop_contacts"] == 0


@pytest.mark.slow
def test_weedy_segmenter_is_bounded_by_the_gps_path():
    # a weed patch that fools the segmenter: boundaries jitter by 12 cm per frame (offsets per side)
    sc = _scenario(field={"weed_density": 20.0}, perception={"mode": "oracle", "oracle_noise": 0.12})
    res = _run(sc)
    assert res.metrics["crop_contacts"] == 0
    assert _finished(res) or res.stop_reason.startswith("stopped safely"), res.stop_reason


@pytest.mark.slow
def test_gps_and_vision_both_lost_stops_safely_with_the_reason():
    # without the wait (hybrid.wait_timeout = 0): the stop ends the run; with it, see test_hardening.py
    sc = _scenario(sensors={"gps": {"float_probability": 0.0, "outages": [{"start": 5.0, "duration": 30.0}]}},
                   hybrid={"wait_timeout": 0.0})
    res = _run(sc, camera=BlackoutCamera(sc, start=5.5, duration=30.0, seed=sc.seed + 1))
    assert res.stop_reason.startswith("stopped safely: GPS lost"), res.stop_reason
    assert res.metrics["crop_contacts"] == 0


@pytest.mark.slow
def test_hybrid_trials_experiment_writes_figure13_and_paper_comparison(tmp_path):
    from optnav.experiments.hybrid_trials import run

    sc = _scenario(experiment={"kind": "hybrid_trials", "trials": 1})
    m = run(sc, tmp_path)
    for name in ("figure13_trajectories.png", "figure13_lateral_error.png", "metrics.json", "waypoints.csv"):
        assert (tmp_path / name).is_file(), name
    assert m["n_trials"] == 1 and m["route_completed"] is True
    assert m["crop_contacts_total"] == 0
    assert 0.0 < m["mode_share_dwa"] < 1.0 and m["mode_switches"] >= 2
    assert "paper's 12.1 / 9.5 / 14.6 cm" in m["paper_comparison"]["text"]


def test_crooked_row_entry_is_straightened_before_dwa_and_touches_no_plant(monkeypatch):
    """Regression: a turn exit that leaves the robot ~25 deg off the row at the entry.

    The full paper-hybrid run had 22–79 plant contacts per trial there: DWA took over crooked,
    found no admissible arc and handed over to pure pursuit, which drove into the plants. Now
    pure pursuit keeps the recorded path until the robot is aligned, and only then DWA drives.
    """
    from optnav.experiments.episode import run_episode
    from optnav.sim2d.world import World

    # 2 m of headland before the first plant (1 m cannot be straightened without touching it)
    # the mechanics on the compass of before: the calibrated field's unconfigured declination (-5.4 deg)
    # adds a 5 deg heading bias on top of the 25 deg the test puts there
    sc = _scenario(field={"n_plots": 1, "rows_per_plot": 3, "row_length": 5.0}, route={"n_paths": 1, "row_entry": 2.0},
                   sensors={"imu1": {"declination_deg": 0.0}, "imu2": {"declination_deg": 0.0}})
    rec = run_episode(sc, controller="reference", seed=sc.seed).waypoints
    reset = World.reset

    def crooked(self, pose=(0.0, 0.0, 0.0), speed=0.0):
        x, y, yaw = pose
        return reset(self, pose=(x, y, yaw + np.radians(25.0)), speed=speed)

    monkeypatch.setattr(World, "reset", crooked)
    res = run_episode(sc, seed=sc.seed + 1, waypoints=rec)
    ev = _events(res)
    off = np.degrees(np.remainder(res.log["yaw"].iloc[0] - res.route.yaw[0] + np.pi, 2 * np.pi) - np.pi)
    assert 24.0 < off < 26.0  # the robot really started crooked
    assert res.metrics["crop_contacts"] == 0, ev
    assert _finished(res), res.stop_reason
    m = res.log["mode"].to_numpy()
    first = int(np.argmax(m == "dwa"))
    dh = np.degrees(np.remainder(res.log["yaw"].iloc[first] - res.route.yaw[0] + np.pi, 2 * np.pi) - np.pi)
    assert abs(dh) < 12.0, dh  # pure pursuit straightened it before DWA took the row
    assert np.mean(m == "dwa") > 0.3, ev  # and it did drive the row under DWA


@pytest.mark.slow
def test_gps_lost_through_a_headland_turn_is_dead_reckoned_and_the_next_row_entered_straight():
    # an RTK-float stretch from the row's end through the whole turn (the full paper-hybrid run
    # once stopped there, and once let vision take the next row in mid-arc, 26 deg off)
    sc = _scenario(sensors={"gps": {"float_probability": 0.0, "outages": [{"start": 10.0, "duration": 14.0}]}})
    res = _run(sc)
    ev = _events(res)
    assert _finished(res), (res.stop_reason, ev)
    assert res.metrics["crop_contacts"] == 0, ev
    assert any("dead-reckoning" in e for e in ev), ev
