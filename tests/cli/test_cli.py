"""The optnav console script: one-line errors with exit code 2, results written, determinism."""

import json
import os
import tomllib

import pytest

from optnav.cli import main, scenario_toml
from optnav.scenario import load_scenario, scenario_from_dict
from cli_runs import assert_one_line_error, in_process, optnav_subprocess

SHORT = ["--set", "field.row_length=8", "--set", "route.n_paths=2"]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def _cli(*args, cwd=None):
    return optnav_subprocess(*args, cwd=cwd, env=ENV, timeout=120)


def test_bad_key_subprocess_exit_2_one_line(tmp_path):
    out = tmp_path / "out"
    p = _cli("run", "default", "--out", str(out), "--set", "vehicle.wheelbse=0.8")
    assert_one_line_error(p.returncode, p.stderr, "unknown key 'vehicle.wheelbse'")
    assert not out.exists()  # nothing created before validation


def test_malformed_toml_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[field\nrow_length = 3\n")
    p = _cli("run", str(bad), "--out", str(tmp_path / "o"))
    assert_one_line_error(p.returncode, p.stderr, "not valid TOML")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--set", "vehicle.wheelbase=-1"], "vehicle.wheelbase"),
        (["--set", 'vehicle.wheelbase="long"'], "vehicle.wheelbase"),
        (["--set", "field.row_spacing=0"], "field.row_spacing"),
        (["--set", "route.turn_radius=0.3"], "turning radius"),
        (["--set", "controller.kind=warp"], "unknown controller"),
        (["--set", "experiment.kind=nope"], "unknown experiment"),
        (["--set", "field"], "expected KEY=VALUE"),
        (["--seed", "-3"], "seed"),
    ],
)
def test_bad_values_exit_2_one_line(capsys, tmp_path, args, needle):
    code, err = in_process(capsys, "run", "default", "--out", str(tmp_path / "o"), *args)
    assert_one_line_error(code, err, needle)
    assert not (tmp_path / "o").exists()


def test_unknown_scenario_and_missing_files(capsys, tmp_path):
    code, err = in_process(capsys, "run", "nosuch", "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "unknown scenario 'nosuch'")
    code, err = in_process(capsys, "run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "does not exist")
    code, err = in_process(capsys, "run", "default", "--out", str(tmp_path / "o"), "--waypoints", str(tmp_path / "wp.csv"))
    assert_one_line_error(code, err, "waypoint file")
    (tmp_path / "wp.csv").write_text("time,lat,lon,fix_quality\n0,x,-83,4\n")
    code, err = in_process(capsys, "run", "default", "--out", str(tmp_path / "o"), "--waypoints", str(tmp_path / "wp.csv"))
    assert_one_line_error(code, err, "column 'lat'")
    code, err = in_process(capsys, "bench", "nosuch")
    assert_one_line_error(code, err, "unknown benchmark")


def test_bad_input_leaves_existing_results_untouched(capsys, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "metrics.json").write_text('{"precious": 1}\n')
    code, err = in_process(capsys, "run", "default", "--out", str(out), "--set", "field.row_length=-5")
    assert_one_line_error(code, err, "field.row_length")
    assert (out / "metrics.json").read_text() == '{"precious": 1}\n'
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]


def test_out_is_a_file(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    code, err = in_process(capsys, "run", "default", "--out", str(f), *SHORT)
    assert_one_line_error(code, err, "not a directory")
    code, err = in_process(capsys, "run", "default", "--out", str(f / "sub"), *SHORT)
    assert_one_line_error(code, err, "is a file")
    assert f.read_text() == "x"


def test_run_writes_results_and_is_deterministic(capsys, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "default", "--out", str(a), "--no-progress", "--seed", "3", *SHORT]) == 0
    out = capsys.readouterr().out
    assert str(a.resolve()) in out
    assert main(["run", "default", "--out", str(b), "--no-progress", "--seed", "3", *SHORT]) == 0
    for name in ("metrics.json", "log.parquet", "trajectory.png", "trajectory.pdf", "waypoints.csv", "scenario.json"):
        assert (a / name).is_file(), name
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    required = {
        "lateral_error_mean_cm", "lateral_error_rows_mean_cm", "lateral_error_turns_mean_cm",
        "lateral_error_max_cm", "crop_contacts", "route_completed", "distance_m", "sim_time_s", "wall_time_s",
    }
    assert required <= set(ma)
    assert ma["seed"] == 3
    ma.pop("wall_time_s"), mb.pop("wall_time_s")
    assert ma == mb
    assert (a / "waypoints.csv").read_bytes() == (b / "waypoints.csv").read_bytes()
    import pandas as pd

    log = pd.read_parquet(a / "log.parquet")
    assert len(log) == ma["ticks"]
    assert not any(p.name.endswith(".tmp") for p in a.iterdir())


def test_scenarios_list_and_show_roundtrip(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("default ") or "\ndefault " in out
    assert main(["scenarios", "--show", "default"]) == 0
    shown = capsys.readouterr().out
    assert "wheelbase = 0.75  # L, rear to front axle [m]" in shown
    sc = load_scenario("default")
    assert scenario_from_dict(tomllib.loads(shown)) == sc


def test_scenario_toml_writes_every_key():
    sc = load_scenario("default", ["sim.max_time=30"])
    data = tomllib.loads(scenario_toml(sc))
    assert data["sim"]["max_time"] == 30.0
    assert data["sensors"]["gps"]["sigma_fix"] == sc.sensors.gps.sigma_fix
    assert "max_time" not in tomllib.loads(scenario_toml(load_scenario("default")))["sim"]  # None: commented out


def test_help_explains_each_subcommand():
    p = _cli("--help")
    assert p.returncode == 0
    for cmd in ("run", "scenarios", "bench"):
        assert f"    {cmd}" in p.stdout


def test_trials_write_per_trial_folders_and_means(capsys, tmp_path):
    out = tmp_path / "t"
    args = ["run", "default", "--out", str(out), "--no-progress", *SHORT, "--set", "experiment.trials=2"]
    assert main(args) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_trials"] == 2 and [t["seed"] for t in m["trials"]] == [0, 1]
    per = [t["lateral_error_mean_cm"] for t in m["trials"]]
    assert m["lateral_error_mean_cm"] == pytest.approx(sum(per) / 2)
    assert (out / "trial_1" / "log.parquet").is_file()


@pytest.mark.slow
def test_demo_scenario_twice_identical_metrics(tmp_path):
    """The Must-show on the full default scenario, through the installed console script path."""
    runs = []
    for name in ("a", "b"):
        p = _cli("run", "default", "--out", str(tmp_path / name), "--no-progress")
        assert p.returncode == 0, p.stderr
        runs.append(json.loads((tmp_path / name / "metrics.json").read_text()))
    for m in runs:
        m.pop("wall_time_s")
    assert runs[0] == runs[1]
    assert runs[0]["route_completed"] is True and runs[0]["crop_contacts"] == 0
    from optnav.files import read_log_metadata

    meta = read_log_metadata(tmp_path / "a" / "log.parquet")
    assert meta["events"][-1][1] == "stop: route end reached"
    assert meta["scenario"]["name"] == "default"


def test_run_without_out_writes_results_scenario_name(capsys, tmp_path, monkeypatch):
    """`optnav run NAME` (the README's shorthand) writes to results/NAME; a TOML file to results/STEM."""
    monkeypatch.chdir(tmp_path)
    assert main(["run", "default", "--no-progress", *SHORT]) == 0
    assert (tmp_path / "results" / "default" / "metrics.json").is_file()
    toml = tmp_path / "mine.toml"
    toml.write_text('base = "default"\nname = "mine"\n')
    assert main(["run", str(toml), "--no-progress", *SHORT]) == 0
    assert (tmp_path / "results" / "mine" / "metrics.json").is_file()
    capsys.readouterr()
    code, err = in_process(capsys, "run", "default", "--no-progress", *SHORT)  # an earlier run is there
    assert_one_line_error(code, err, "--force")
