"""The GPS navigator end to end: the README example, the controller in the simulator, the experiment."""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from optnav.config import ConfigError

from kind_hardware import KIND_HARDWARE
from repo_paths import ROOT

SMALL = [  # 3 rows of 8 m joined by two headland U-turns (skipping one path each)
    "field.n_plots=2",
    "field.row_length=8.0",
    "route.n_paths=3",
    "experiment.trials=2",
    "navigation.recorder=truth",  # the tracker's own error: a recording on the true pose (the operator's: tests/navigators/test_operator.py)
    "sim.ideal=true",  # the navigator, not the field: no antenna lever arm, compass deviation or steering play
    *KIND_HARDWARE,
]


def test_readme_example_runs_without_the_simulator_and_tracks(capsys):
    runpy.run_path(str(ROOT / "examples" / "gps_kinematic.py"), run_name="__main__")
    out = capsys.readouterr().out
    mean_cm = float(out.split("mean ")[1].split(" cm")[0])
    max_cm = float(out.split("max ")[1].split(" cm")[0])
    assert mean_cm < 2.0 and max_cm < 5.0
    assert len(Path(ROOT / "examples" / "gps_kinematic.py").read_text().splitlines()) <= 20


def test_planners_and_estimation_import_without_the_simulator():
    code = (
        "import sys; import optnav.planners, optnav.estimation, optnav.navigators.gps; "
        "bad = [m for m in sys.modules if m.startswith('optnav.sim2d')]; print(bad); assert not bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def test_navigators_take_the_robot_facts_from_the_vehicle():
    from optnav.navigators.common import make_localizer, speed_pid
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", ["vehicle.antenna_x=0.3", "vehicle.encoder_ticks_per_rev=1024"])
    loc = make_localizer(sc)
    assert loc.antenna_x == 0.3 and loc.odometry.ticks_per_rev == 1024
    pid = speed_pid(sc.pid, 0.1, i_converge_tau=0.7)
    assert pid.cfg.dt == 0.1 and pid.cfg.i_converge_tau == 0.7 and pid.cfg.kp == sc.pid.kp
    for old in ("sensors.gps.antenna_x=0.3", "sensors.encoders.ticks_per_rev=1024"):
        with pytest.raises(ConfigError, match="unknown key"):
            load_scenario("paper-gps", [old])


@pytest.fixture(scope="module")
def recording():
    from optnav.experiments.trials import record
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", SMALL)
    return sc, record(sc)


def test_gps_navigator_follows_the_recording_with_ekf_and_logs_its_error(recording):
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import trial_extras
    from optnav.planners.global_path import GlobalPath

    sc, rec = recording
    res = run_episode(sc, controller="gps", seed=1, waypoints=rec.waypoints)
    m = res.metrics
    assert m["stop_reason"] in ("route end reached", "path end reached")
    assert m["route_completed"]
    assert m["lateral_error_mean_cm"] < 5.0
    assert m["lateral_error_rows_mean_cm"] < m["lateral_error_turns_mean_cm"]
    log = res.log
    for key in ("est_x", "est_y", "est_yaw", "est_err_m"):
        assert key in log.columns
    err = log["est_err_m"].to_numpy()
    assert np.isfinite(err).sum() > 0.9 * len(err)
    assert np.nanmean(err) < 0.03
    extra = trial_extras(res, GlobalPath.from_waypoints(rec.waypoints, res.field.geo, sc.navigation.path))
    # no wheel in the crop; on this field (the recording's: one field, many trials) the chassis
    # brushes one plant at a row entry (x = -0.8 m, y = 1.46 m), every trial seed alike
    assert m["plants_run_over"] == 0 and m["plants_touched"] <= 1
    assert extra["crop_contacts_rows"] <= 1


def test_gps_faults_nan_outage_and_multipath_in_a_run(recording):
    """NaN fixes are dropped and counted; a 6 s outage dead-reckons with growing covariance and
    recovers; multipath jumps (2 m, unflagged) are rejected by the Mahalanobis gate."""
    from optnav.experiments.episode import run_episode
    from optnav.scenario import load_scenario

    sc, rec = recording
    faults = [
        "sensors.gps.nan_probability=0.05",
        "sensors.gps.outages=[{start=5.0, duration=6.0}]",
        "sensors.gps.multipath_rate=3.0",
    ]
    res = run_episode(load_scenario("paper-gps", SMALL + faults), controller="gps", seed=1, waypoints=rec.waypoints)
    m, log = res.metrics, res.log
    assert log["gps_dropped"].iloc[-1] >= m["sensors_gps_nan_fixes"] > 0
    assert np.isfinite(log[["est_x", "est_y"]].to_numpy()[40:]).all()
    t, err, sig = log["t"], log["est_err_m"], log["est_sigma_m"]
    before, late_outage, after = (t > 2) & (t < 5), (t > 9) & (t < 11), (t > 13) & (t < 20)
    assert sig[late_outage].mean() > 3 * sig[before].mean()
    assert err[late_outage].mean() > err[before].mean()
    assert err[after].mean() < 0.02 and sig[after].mean() < 1.5 * sig[before].mean()
    assert m["sensors_multipath_events"] > 0 and log["gps_rejected"].iloc[-1] >= 5
    assert err.max() < 0.1  # no jump was followed
    assert m["lateral_error_mean_cm"] < 5.0


def test_navigator_refuses_missing_or_bad_waypoints():
    from optnav.experiments.episode import run_episode
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", SMALL)
    with pytest.raises(ConfigError, match="needs recorded waypoints"):
        run_episode(sc, controller="gps", seed=1, max_time=1.0)
    with pytest.raises(ConfigError, match="need at least 4"):
        run_episode(sc, controller="gps", seed=1, waypoints=np.array([[31.47, -83.52], [31.4701, -83.52], [31.4702, -83.52]]), max_time=1.0)


def test_trial_means_and_paper_comparison():
    from optnav.experiments.gps_trials import paper_comparison
    from optnav.metrics import mean_over_trials

    trials = [
        {"lateral_error_mean_cm": 2.0, "route_completed": True, "crop_contacts": 0, "controller": "gps", "x": None},
        {"lateral_error_mean_cm": 4.0, "route_completed": False, "crop_contacts": 2, "controller": "gps", "x": 1.0},
    ]
    m = mean_over_trials(trials)
    assert m == {"lateral_error_mean_cm": 3.0, "route_completed": False, "crop_contacts": 1.0, "controller": "gps", "x": 1.0}
    pc = paper_comparison({"paper_measure_mean_cm": 4.15, "paper_measure_rows_mean_cm": 3.3, "paper_measure_turns_mean_cm": 5.0,
                           "true_vs_recording_mean_cm": 3.0, "lateral_error_mean_cm": 2.0, "n_trials": 4})
    assert pc["ratio"] == pytest.approx(0.5) and pc["ours_cm"] == 4.15 and pc["measure"] == "paper_measure_mean_cm"
    assert "8.3 cm" in pc["text"] and "4 trial" in pc["text"] and "rows 3.3, turns 5.0" in pc["text"]


@pytest.mark.slow
def test_gps_trials_experiment_writes_metrics_and_figures(tmp_path):
    from optnav.experiments import run_experiment
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", SMALL)
    m = run_experiment(sc, tmp_path / "out")
    out = tmp_path / "out"
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["n_trials"] == 2 and len(on_disk["trials"]) == 2
    assert on_disk["lateral_error_mean_cm"] == pytest.approx(np.mean([t["lateral_error_mean_cm"] for t in on_disk["trials"]]))
    assert [t["seed"] for t in on_disk["trials"]] == [1, 2]
    assert on_disk["paper_comparison"]["paper_cm"] == 8.3
    assert "8.3 cm" in on_disk["paper_comparison"]["text"]
    for name in ("gps_trajectories", "gps_lateral_error"):
        assert (out / f"{name}.png").stat().st_size > 1000
        assert (out / f"{name}.pdf").stat().st_size > 1000
    assert (out / "waypoints.csv").is_file() and (out / "trial_1" / "metrics.json").is_file()
    assert m["crop_contacts_rows"] == 0


def test_cli_refuses_a_bad_waypoint_file_with_exit_2(tmp_path):
    bad = tmp_path / "w.csv"
    bad.write_text("time,lat,lon,fix_quality\n0,31.47,-83.52,4\n0.1,31.47,-83.52,4\n0.2,31.47,-83.52,4\n0.3,31.47,-83.52,4\n")
    r = subprocess.run(
        [sys.executable, "-m", "optnav.cli", "run", "paper-gps", "--out", str(tmp_path / "o"), "--waypoints", str(bad), "--no-progress"],
        capture_output=True, text=True, cwd=ROOT,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "identical" in r.stderr
    assert not (tmp_path / "o").exists()


def test_gps_fix_quality_changes_are_events(recording):
    """An RTK-float stretch is said in the run's events (entering and leaving it), never silent;
    a run without float stretches logs no quality change."""
    from optnav.experiments.episode import run_episode
    from optnav.scenario import load_scenario

    sc, rec = recording
    steady = run_episode(load_scenario("paper-gps", SMALL + ["sensors.gps.float_probability=0.0"]), controller="gps",
                         seed=1, waypoints=rec.waypoints)
    assert not [e for _, e in steady.events if "fix quality" in e]
    floaty = ["sensors.gps.float_probability=0.3", "sensors.gps.float_duration=2.0"]
    res = run_episode(load_scenario("paper-gps", SMALL + floaty), controller="gps", seed=1, waypoints=rec.waypoints)
    into = [t for t, e in res.events if e == "GPS fix quality RTK fixed -> RTK float"]
    out = [t for t, e in res.events if e == "GPS fix quality RTK float -> RTK fixed"]
    assert into and out and 0 <= len(into) - len(out) <= 1
    assert all(a < b for a, b in zip(into, out))  # each stretch is left after it is entered
    assert res.metrics["sensors_gps_float_fixes"] >= len(into)


# ---- a lost fix is waited out (navigation.lost_fix; issue 30) ---------------------------------

OUTAGE_35S = "sensors.gps.outages=[{start=6.0, duration=35.0}]"  # mid-row 1 (t = 6 s) to past the first turn


def _episode(recording, extra):
    from optnav.experiments.episode import run_episode
    from optnav.scenario import load_scenario

    sc, rec = recording
    return run_episode(load_scenario("paper-gps", SMALL + extra), controller="gps", seed=1, waypoints=rec.waypoints)


def test_gps_navigator_holds_through_a_35_s_outage_resumes_and_completes(recording):
    """The fix is lost for 35 s from mid-row: the EKF dead-reckons until its position std passes
    0.15 m (~24 s), the robot holds with the brakes on, and resumes when the fix is back — the
    route completed, the wait counted in the metrics and said in the events."""
    res = _episode(recording, [OUTAGE_35S])
    m, log = res.metrics, res.log
    assert m["stop_reason"] == "path end reached" and m["route_completed"]
    assert m["waits"] == 1 and 5.0 < m["wait_time_s"] < 35.0
    waits = [(t, e) for t, e in res.events if e.startswith("wait: GPS lost: dead-reckoning std")]
    resumes = [(t, e) for t, e in res.events if e.startswith("resume after") and "GPS fix back" in e]
    assert len(waits) == 1 and len(resumes) == 1
    assert 6.0 + 35.0 <= resumes[0][0] < 6.0 + 35.0 + 1.0  # within a second of the fix's return
    held = log[(log["waiting"] == 1.0) & (log["t"] > waits[0][0] + 2.0)]  # the brakes have had 2 s
    assert len(held) > 20 and held["v"].abs().max() < 0.03
    assert log["est_sigma_m"][log["waiting"] == 1.0].max() < 0.2  # it held before the estimate drifted far
    assert m["lateral_error_mean_cm"] < 5.0


def test_gps_navigator_gives_up_after_wait_timeout_with_the_reason(recording):
    """Past ``wait_timeout`` the run ends stopped, with the reason; with a ``creep_speed`` the
    dead-reckoning before the hold is driven at no more than it."""
    res = _episode(recording, ["sensors.gps.outages=[{start=6.0, duration=200.0}]", "navigation.lost_fix.wait_timeout=5",
                               "navigation.lost_fix.dead_reckoning_timeout=5", "navigation.lost_fix.creep_speed=0.3"])
    m, log = res.metrics, res.log
    assert m["stop_reason"] == ("stopped safely: gave up after waiting 5.0 s for the GPS fix "
                                "(GPS lost: dead-reckoned 5.0 s)")
    assert not m["route_completed"] and m["waits"] == 1 and m["wait_time_s"] == pytest.approx(5.0, abs=0.1)
    creep = log[(log["t"] > 9.0) & (log["t"] < 12.0)]  # 2 s into the dead-reckoning
    assert creep["v"].max() < 0.33 and creep["v"].min() > 0.2
    assert m["sim_time_s"] < 20.0


def test_gps_navigator_continue_policy_dead_reckons_through_without_waiting(recording):
    """``policy = 'continue'`` (no wait): the 35 s outage is dead-reckoned at full speed; and with
    no outage the wait policy drives exactly as 'continue' (a float stretch is no wait)."""
    go = _episode(recording, [OUTAGE_35S, "navigation.lost_fix.policy=continue"])
    assert go.metrics["waits"] == 0 and go.metrics["route_completed"]
    assert not [e for _, e in go.events if e.startswith("wait:")]
    plain, cont = _episode(recording, []), _episode(recording, ["navigation.lost_fix.policy=continue"])
    assert plain.metrics["waits"] == 0
    assert plain.metrics["lateral_error_mean_cm"] == cont.metrics["lateral_error_mean_cm"]
    assert plain.metrics["sim_time_s"] == cont.metrics["sim_time_s"]
