"""The shared trial loops: seeds and folders, the recording step and its one RTK key."""

import json

import pytest

from optnav.config import ConfigError
from optnav.experiments.trials import Arm, record_then_trials, recording_scenario, run_trials
from optnav.scenario import load_scenario

SHORT = ["field.row_length=6", "route.n_paths=2", "experiment.plots=false", "experiment.trials=2"]


@pytest.mark.parametrize("old", ["hybrid.record_rtk_fixed=false", "navigation.record_rtk_only=false"])
def test_the_old_recording_keys_are_unknown(old):
    with pytest.raises(ConfigError, match="unknown key"):
        load_scenario("default", [old])


def test_recording_keeps_rtk_fixed_unless_told_not_to():
    sc = load_scenario("paper-hybrid", ["sensors.gps.float_probability=0.2", "navigation.record_rtk_fixed=true"])
    assert sc.navigation.record_rtk_fixed
    rec = recording_scenario(sc)
    assert rec.sensors.gps.float_probability == 0.0 and rec.sensors.gps.sigma_fix == sc.sensors.gps.sigma_fix
    off = sc.model_copy(update={"navigation": sc.navigation.model_copy(update={"record_rtk_fixed": False})})
    assert recording_scenario(off) is off


def test_scheduled_outages_stay_out_of_the_recording_only_when_told():
    sc = load_scenario("paper-hybrid", ["sensors.gps.outages=[{start=8.0, duration=8.0}]"])
    assert sc.navigation.record_outages and len(recording_scenario(sc).sensors.gps.outages) == 1
    off = load_scenario("paper-hybrid", ["sensors.gps.outages=[{start=8.0, duration=8.0}]", "navigation.record_outages=false",
                                         "navigation.record_rtk_fixed=true"])
    rec = recording_scenario(off)
    assert rec.sensors.gps.outages == () and rec.sensors.gps.float_probability == 0.0
    assert len(off.sensors.gps.outages) == 1  # the trials keep them


def test_run_trials_seeds_folders_and_mean(tmp_path):
    sc = load_scenario("default", SHORT)
    trials = run_trials(sc, tmp_path, "reference", first=0, extras=lambda r: {"ticks_x2": 2 * r.metrics["ticks"]})
    assert [m["seed"] for m in trials.metrics] == [sc.seed, sc.seed + 1]
    for i, m in enumerate(trials.metrics):
        assert json.loads((tmp_path / f"trial_{i}" / "metrics.json").read_text())["ticks_x2"] == m["ticks_x2"] == 2 * m["ticks"]
    s = trials.summary()
    assert s["n_trials"] == 2 and s["trials"] == trials.metrics
    assert s["ticks"] == pytest.approx((trials.metrics[0]["ticks"] + trials.metrics[1]["ticks"]) / 2)


def test_record_then_trials_gives_every_arm_the_same_recording_and_draws(tmp_path):
    sc = load_scenario("default", SHORT + ["sensors.gps.float_probability=0.5", "experiment.trials=1"])
    arms = {"top": Arm("reference"), "sub": Arm("reference", folder="sub", extras=lambda r: {"arm": "sub"})}
    done = record_then_trials(sc, tmp_path, arms)
    assert done.recording["sensors_gps_float_fixes"] == 0  # RTK fixed for the recording only
    assert (tmp_path / "recording" / "metrics.json").is_file() and (tmp_path / "waypoints.csv").is_file()
    top, sub = done.arms["top"].metrics[0], done.arms["sub"].metrics[0]
    assert (tmp_path / "trial_1" / "metrics.json").is_file() and (tmp_path / "sub" / "trial_1" / "metrics.json").is_file()
    assert top["seed"] == sub["seed"] == sc.seed + 1 and sub["arm"] == "sub" and "arm" not in top
    assert top["sensors_gps_float_fixes"] > 0  # the trials keep the scenario's GPS
    same = {k: v for k, v in top.items() if k != "wall_time_s"}
    assert same == {k: v for k, v in sub.items() if k not in ("wall_time_s", "arm")}
    assert top["true_vs_recording_mean_cm"] < 5.0  # trial_extras: the true track against the recorded path
    # the paper's measure sees the trial's RTK-float fixes (the logged GPS track), the true track does not
    assert top["paper_measure_mean_cm"] > top["true_vs_recording_mean_cm"]
