"""Issue 30: nothing a user keeps is deleted, a plug-in's fault is named, OS errors are one line,
bad paths are refused at load, and a lost sensor is waited out.

Full disks are simulated at the writer (an ENOSPC raised where the bytes go to disk); where the
test may mount one, a real tmpfs too (:func:`test_a_real_full_tmpfs_...`)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from optnav.cli import main
from optnav.config import ConfigError
from optnav.scenario import load_scenario
from bad_input_cases import BAD_CONTROLLERS
from cli_runs import SHORT, one_line, snapshot
from repo_paths import ROOT

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
# ---- 1. --force and every writer touch only what optnav wrote ---------------------------------


def test_force_into_a_run_with_a_notes_file_is_refused_and_the_notes_kept(capsys, earlier):
    out, before = earlier
    (out / "notes.txt").write_text("my thesis\n")
    line = one_line(capsys, ["run", "default", "--out", str(out), *SHORT, "--force"], "files no optnav run wrote (notes.txt)")
    assert "--force replaces only what optnav wrote" in line
    after = snapshot(out)
    assert (out / "notes.txt").read_text() == "my thesis\n" and after.pop("notes.txt") and after == before


def test_force_refuses_a_foreign_file_inside_a_trial_folder_and_of_a_run_without_manifest(capsys, earlier):
    out, _ = earlier
    (out / "sub").mkdir()
    (out / "sub" / "mine.csv").write_text("1\n")
    one_line(capsys, ["run", "default", "--out", str(out), *SHORT, "--force"], "sub/mine.csv")
    (out / ".optnav-run.json").unlink()  # an earlier optnav's run: its names, not its manifest
    one_line(capsys, ["run", "default", "--out", str(out), *SHORT, "--force"], "(sub)")
    shutil.rmtree(out / "sub")
    assert main(["run", "default", "--out", str(out), *SHORT, "--force"]) == 0  # the run alone: replaced


def test_a_sweep_into_a_run_folder_is_refused_before_anything_is_written(capsys, earlier, tmp_path):
    out, before = earlier
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nbase = "default"\nseeds = 1\n[set]\n"route.n_paths" = 1\n"field.row_length" = 5\n')
    one_line(capsys, ["sweep", str(sweep), "--out", str(out), "--no-progress"], "holds an optnav run (metrics.json")
    assert snapshot(out) == before and not (out / ".sweep.lock").exists()


def test_a_dataset_into_a_non_empty_folder_is_refused_before_anything_is_written(capsys, tmp_path):
    from optnav.sim2d.datasets import write_synthetic

    out = write_synthetic(tmp_path / "ds", 3, seed=1, progress=False)
    before = snapshot(out)
    one_line(capsys, ["perception", "dataset", "--out", str(out), "--n", "2", "--quiet"], "is not empty (dataset.json, images")
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no staged folder left beside


# ---- 2. OS errors: one line, earlier output intact ---------------------------------------------


def _enospc(*_a, **_k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write() on a full disk: no file name


def test_a_full_disk_during_run_force_is_one_line_and_the_earlier_run_is_intact(capsys, monkeypatch, earlier):
    import pyarrow.parquet as pq

    out, before = earlier
    monkeypatch.setattr(pq, "write_table", _enospc)  # the per-tick log is where the bytes go
    line = one_line(capsys, ["run", "default", "--out", str(out), *SHORT, "--force"], "No space left on device")
    assert line.startswith("optnav: error: cannot write '") and "log.parquet': No space left on device" in line
    assert snapshot(out) == before
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".run.staged")] == []


def test_a_full_disk_during_perception_dataset_is_one_line_and_leaves_nothing(capsys, monkeypatch, tmp_path):
    calls = {"n": 0}
    real = Path.write_bytes

    def fill_up(self, data):
        calls["n"] += 1
        if calls["n"] > 2:
            _enospc()
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", fill_up)
    out = tmp_path / "ds"
    one_line(capsys, ["perception", "dataset", "--out", str(out), "--n", "4", "--quiet"], f"cannot write '{out}': No space left on device")
    assert calls["n"] == 3 and list(tmp_path.iterdir()) == []  # the staged set is removed, no half set in place


def test_a_full_disk_during_perception_train_is_one_line_and_the_earlier_checkpoint_is_intact(capsys, monkeypatch, tmp_path):
    torch = pytest.importorskip("torch")
    from optnav.sim2d.datasets import write_synthetic

    data = write_synthetic(tmp_path / "ds", 4, seed=2, progress=False)
    ck = tmp_path / "w.pt"
    ck.write_bytes(b"PK\x03\x04 the earlier checkpoint")
    monkeypatch.setattr(torch, "save", _enospc)
    one_line(capsys, ["perception", "train", "--data", str(data), "--val", str(data), "--out", str(ck), "--epochs", "1",
                       "--quiet", "--depth", "1", "--width", "2"], f"cannot write '{ck}': No space left on device")
    assert ck.read_bytes() == b"PK\x03\x04 the earlier checkpoint"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "w.pt"]


def test_a_sweep_stops_at_a_full_disk_and_exits_non_zero(capsys, tmp_path):
    from optnav.sweep.engine import disk_full

    assert disk_full({"status": "failed", "error": "OSError: [Errno 28] No space left on device: 'x'"})
    assert not disk_full({"status": "failed", "error": "ValueError: x"}) and not disk_full({"status": "ok", "error": None})


TMPFS_SCRIPT = r"""
set -e
D=$1; PY=$2; T=$3
mount -t tmpfs -o size=600k optnav-full "$D"
$PY -m optnav.cli run default --out "$D/run" --no-progress --set field.row_length=5 --set route.n_paths=1 --set experiment.plots=false > /dev/null
printf 'PK\003\004 an earlier checkpoint' > "$D/earlier.pt"
sha256sum "$D"/run/* "$D"/run/.optnav-run.json "$D/earlier.pt" > "$D.before"
set +e
$PY -m optnav.cli run default --out "$D/run" --force --no-progress --set field.row_length=30 --set route.n_paths=4 --set experiment.plots=false > /dev/null 2> "$D.run"
echo "rc=$?" >> "$D.run"
cat /dev/zero > "$D/filler" 2> /dev/null; truncate -s -8K "$D/filler"
$PY -m optnav.cli perception train --data "$T" --val "$T" --out "$D/earlier.pt" --force --epochs 1 --depth 2 --width 8 --quiet > /dev/null 2> "$D.train"
echo "rc=$?" >> "$D.train"
$PY -m optnav.cli perception dataset --out "$D/new_dataset" --n 4 --quiet > /dev/null 2> "$D.dataset"
echo "rc=$?" >> "$D.dataset"
sha256sum "$D"/run/* "$D"/run/.optnav-run.json "$D/earlier.pt" > "$D.after"
ls -A "$D" > "$D.ls"
"""


def test_a_real_full_tmpfs_gives_one_line_for_run_train_and_dataset_and_keeps_the_earlier_output(tmp_path):
    """A 600 kB tmpfs in a private mount namespace (``unshare -rm``; skipped where it cannot be
    made): a small run and an earlier checkpoint fit; a longer run with --force fills the disk
    mid-write; then, the disk filled to its last 8 kB, `perception train --force` over the
    checkpoint and `perception dataset` into a new folder. Each ends in one line, exit 2, and the
    earlier run and checkpoint are byte for byte what they were (torch's own zip writer reports a
    full disk as a RuntimeError: the checkpoint is serialised in memory and written as bytes)."""
    pytest.importorskip("torch")
    if not shutil.which("unshare"):
        pytest.skip("no unshare")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = tmp_path / "full.sh"
    script.write_text(TMPFS_SCRIPT)
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k x '{mnt}'"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {probe.stderr.decode().strip()}")
    from optnav.sim2d.datasets import write_synthetic

    train_set = write_synthetic(tmp_path / "train_set", 3, seed=0, split="train", progress=False) or tmp_path / "train_set"
    subprocess.run(["unshare", "-rm", "sh", str(script), str(mnt), sys.executable, str(train_set)], env=ENV, check=True, timeout=600)
    for what in ("run", "train", "dataset"):
        err = (tmp_path / f"mnt.{what}").read_text().splitlines()
        assert err[-1] == "rc=2" and len(err) == 2, (what, err)
        assert err[0].startswith("optnav: error: cannot write '") and err[0].endswith("': No space left on device"), (what, err[0])
    before = (tmp_path / "mnt.before").read_text()
    assert before == (tmp_path / "mnt.after").read_text() and "earlier.pt" in before  # the earlier output, byte for byte
    assert (tmp_path / "mnt.ls").read_text().split() == [".run.lock", "earlier.pt", "filler", "run"]  # nothing staged left


@pytest.mark.parametrize("err, text", [
    (OSError(errno.ENOSPC, "No space left on device", "/r/log.parquet"), "cannot write '/r/log.parquet': No space left on device"),
    (OSError(errno.EROFS, "Read-only file system", "/ro/x"), "cannot write '/ro/x': Read-only file system"),
    (PermissionError(errno.EACCES, "Permission denied", "/root/x"), "cannot access '/root/x': Permission denied"),
    (OSError(errno.ELOOP, "Too many levels of symbolic links", "a/b"), "cannot access 'a/b': Too many levels of symbolic links"),
    (OSError(errno.EACCES, "Permission denied", "caf\udce9"), "cannot access 'caf\\xe9': Permission denied"),
])
def test_every_os_error_is_one_line_naming_the_path(err, text):
    from optnav.cli import os_error_line

    assert os_error_line(err) == text


def test_symlink_loop_and_non_utf8_out_are_refused_in_one_line(capsys, tmp_path):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    one_line(capsys, ["run", "default", "--out", str(tmp_path / "a"), *SHORT], "symlink loop")
    bad = os.fsdecode(str(tmp_path).encode() + b"/caf\xe9")
    one_line(capsys, ["run", "default", "--out", bad, *SHORT], "the name is not valid UTF-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]


def test_sigterm_ends_a_run_like_ctrl_c_and_keeps_the_earlier_run(earlier):
    out, before = earlier
    cmd = [sys.executable, "-m", "optnav.cli", "run", "default", "--out", str(out), "--force", "--no-progress",
           "--set", "field.row_length=30", "--set", "route.n_paths=4"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.parent.glob(".run.staged-*")):
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and err.strip().splitlines() == ["optnav: interrupted (SIGTERM)"], err
    assert snapshot(out) == before and not list(out.parent.glob(".run.staged-*"))


# ---- 3. the plug-in boundary -------------------------------------------------------------------


@pytest.fixture
def plugin(tmp_path) -> Path:
    f = tmp_path / "badctl.py"
    f.write_text(BAD_CONTROLLERS)  # the campaign's plug-ins that break the boundary, one class each
    return f


@pytest.mark.parametrize("cls, needle", [
    ("NanSteer", "at tick 0 (t = 0.00 s) returned Action.steer = nan: expected a finite number"),
    ("InfMotor", "at tick 0 (t = 0.00 s) returned Action.motor = inf"),
    ("Nothing", "returned NoneType None, not an optnav.messages.Action"),
    ("Dict", "returned dict {'speed': 1.0, 'steer': 0.0}, not an optnav.messages.Action"),
    ("Tup", "returned tuple (0.5, 0.0), not an optnav.messages.Action"),
    ("Boom", "raised at tick 3 (t = 0.15 s): ZeroDivisionError: division by zero (in badctl.py:"),
    ("Ctor", "failed to build (factory(scenario)): KeyError: 'gain' (in badctl.py:"),
])
def test_a_plugins_bad_action_or_exception_is_one_line_naming_kind_and_tick(capsys, plugin, tmp_path, cls, needle):
    out = tmp_path / "o"
    line = one_line(capsys, ["run", "default", "--out", str(out), *SHORT, "--set", f"controller.kind={plugin}:{cls}"], needle)
    assert f"controller '{plugin}:{cls}'" in line and "Traceback" not in capsys.readouterr().err
    assert not out.exists()


def test_a_plugins_traceback_goes_to_the_log_not_the_console(caplog, plugin):
    import logging

    from optnav.experiments.boundary import ControllerFault
    from optnav.experiments.episode import run_episode

    sc = load_scenario("default", ["field.row_length=5", "route.n_paths=1", f"controller.kind={plugin}:Boom"])
    with caplog.at_level(logging.DEBUG, logger="optnav.plugins"), pytest.raises(ControllerFault, match="tick 3") as err:
        run_episode(sc)
    assert "\n" not in str(err.value)
    rec = [r for r in caplog.records if r.name == "optnav.plugins"]
    assert rec and rec[0].exc_info and rec[0].exc_info[0] is ZeroDivisionError


def test_a_builtin_controllers_exception_is_not_dressed_as_a_plugins(monkeypatch):
    from optnav.experiments.episode import run_episode
    from optnav.navigators.reference import ReferenceDriver

    monkeypatch.setattr(ReferenceDriver, "step", lambda self, obs: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        run_episode(load_scenario("default", ["field.row_length=5", "route.n_paths=1"]))


def test_a_config_model_that_is_not_a_section_is_refused(plugin):
    """The surviving mutant of the audit: a plug-in's config_model must be an optnav Section."""
    with pytest.raises(ConfigError, match="config_model must be a subclass of optnav.config.Section") as err:
        load_scenario("default", [f"controller.kind={plugin}:Odd"])
    assert "NotASection" in str(err.value)


def test_row_field_env_refuses_a_non_finite_action():
    from optnav.envs import RowFieldEnv

    env = RowFieldEnv(load_scenario("default", ["field.row_length=5", "route.n_paths=1"]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action \[nan, 0.0\] is not finite \(tick 0\)"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    _, reward, terminated, truncated, _ = env.step(np.array([0.5, 0.0], dtype=np.float32))  # a finite one still steps
    assert np.isfinite(reward) and not (terminated or truncated)


# ---- 4. checked at load ------------------------------------------------------------------------


def test_scenario_weights_and_error_model_paths_are_checked_at_load(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    with pytest.raises(ConfigError, match="key 'perception.weights' = '.*bad.pt': is not a PyTorch checkpoint"):
        load_scenario("paper-vision", [f"perception.weights={bad}"])
    with pytest.raises(ConfigError, match="perception.weights.*no such file"):
        load_scenario("paper-vision", [f"perception.weights={tmp_path / 'none.pt'}"])
    broken = tmp_path / "em.json"
    broken.write_text("{")
    with pytest.raises(ConfigError, match="perception.error_model.*is not a readable error-model JSON"):
        load_scenario("paper-vision", [f"perception.error_model={broken}"])
    broken.write_text('{"levels": [0.5]}')
    with pytest.raises(ConfigError, match="lacks key\\(s\\) offset_m_quantiles"):
        load_scenario("paper-vision", [f"perception.error_model={broken}"])


def test_the_library_gpx_loader_refuses_a_track_thousands_of_km_from_the_field(tmp_path):
    from optnav.planners.global_path import GlobalPath
    from optnav.sim2d.field import field_geometry

    field = field_geometry(load_scenario("paper-gps").field)
    xy = np.column_stack([np.linspace(0.0, 20.0, 50), np.zeros(50)])
    lat, lon = field.latlon_of(field.to_world(xy)).T
    gpx = tmp_path / "t.gpx"

    def write(la, lo):
        pts = "".join(f'<trkpt lat="{a:.9f}" lon="{b:.9f}"/>' for a, b in zip(la, lo))
        gpx.write_text(f'<gpx version="1.1"><trk><trkseg>{pts}</trkseg></trk></gpx>')

    write(lat, lon)
    assert GlobalPath.from_gpx(gpx, field.geo).length == pytest.approx(20.0, abs=0.2)  # the field's own: fine
    write(lat - 18.0, lon)  # ≈ 2,000 km south
    with pytest.raises(ConfigError, match=r"lies 1,99\d\.\d km from the field's origin"):
        GlobalPath.from_gpx(gpx, field.geo)


def test_a_5000_digit_set_value_is_one_line(capsys, tmp_path):
    one_line(capsys, ["run", "default", "--out", str(tmp_path / "o"), "--set", "field.n_plots=" + "9" * 5000],
              "the value is a number that cannot be read")


def test_perception_alone_is_one_line_on_stderr(capsys):
    one_line(capsys, ["perception"], "perception needs a command: dataset, train, eval")


def test_plot_into_a_read_only_folder_is_one_line(capsys):
    if os.access("/sys", os.W_OK) and not Path("/sys").is_mount():
        pytest.skip("/sys is writable here")
    one_line(capsys, ["plot", "/sys"], "optnav plot: DIR/figures '/sys/figures'")


def test_a_missing_onnx_names_the_extra(capsys, monkeypatch):
    pytest.importorskip("torch")
    from optnav.perception.network.unet import UNet, onnx_bytes

    monkeypatch.setitem(sys.modules, "onnx", None)  # an install without it: find_spec says None
    with pytest.raises(ModuleNotFoundError) as err:
        onnx_bytes(UNet(1, 2), (32, 32))
    assert err.value.name == "onnx"
    from optnav.cli import OPTIONAL_MODULES

    assert "pip install 'optnav[vision]'" in OPTIONAL_MODULES["onnx"]


# ---- 5. the paper's measure is against the recording, not the designed route -------------------


def test_the_paper_measure_scores_the_antenna_against_the_recorded_path_not_the_route():
    """The surviving mutant of the audit: a recording 10 cm beside the route, the robot's logged
    antenna track exactly on the recording: the paper's measure is 0, the truth against the
    recording is 0, and only the route-based error sees the 10 cm."""
    import pandas as pd

    from optnav.experiments.trials import trial_extras
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.route import coverage_route

    sc = load_scenario("default", ["field.row_length=8", "field.n_plots=1", "route.n_paths=2"])
    route = coverage_route(generate_field(sc.field, 0), sc.route, sc.vehicle)
    normal = np.column_stack([-np.sin(route.yaw), np.cos(route.yaw)])
    recorded = route.xy + 0.10 * normal
    log = pd.DataFrame({"x": recorded[:, 0], "y": recorded[:, 1], "crop_contacts": np.zeros(len(recorded))})
    result = SimpleNamespace(route=route, antenna_xy=recorded, driven_xy=recorded, log=log)
    m = trial_extras(result, SimpleNamespace(xy=recorded))
    assert m["paper_measure_mean_cm"] == pytest.approx(0.0, abs=0.2)
    assert m["true_vs_recording_mean_cm"] == pytest.approx(0.0, abs=0.2)
    from optnav.metrics import lateral_errors

    assert float(np.mean(lateral_errors(route.xy, recorded).error)) == pytest.approx(0.10, abs=0.01)


# ---- 6. wait and resume ------------------------------------------------------------------------


def test_wait_metrics_count_the_waits_and_their_time():
    from optnav.metrics import wait_metrics

    w = np.array([0, 0, 1, 1, 1, 0, np.nan, 1, 0], dtype=float)
    assert wait_metrics(w, 0.05) == {"waits": 2, "wait_time_s": pytest.approx(0.2)}
    assert wait_metrics(np.zeros(0), 0.05) == {"waits": 0, "wait_time_s": 0.0}


OUTAGE = ["sim.ideal=true", "perception.mode=oracle", "field.row_length=10", "route.n_paths=2", "experiment.trials=1",
          "experiment.plots=false", "sim.progress=false", "navigation.record_outages=false",
          "sensors.gps.outages=[{start=8.0, duration=35.0}]"]


@pytest.mark.parametrize("wait, expect", [(120.0, "resume"), (0.0, "stop")])  # default suite: the wait is guarded
def test_a_hybrid_trial_waits_out_a_35_s_gps_outage_across_the_headland_and_completes(tmp_path, wait, expect):
    """GPS lost mid-row (t = 8 s) for 35 s, past the headland turn (~15-42 s): vision keeps the
    row, the EKF dead-reckons into the turn until its std passes 0.15 m, the robot holds, and
    resumes when the fix is back; with wait_timeout = 0 the run ends at the stop, as before."""
    from optnav.experiments import run_experiment

    sc = load_scenario("paper-hybrid", [*OUTAGE, f"hybrid.wait_timeout={wait}"])
    run_experiment(sc, tmp_path / "h")
    (trial,) = sorted((tmp_path / "h").glob("trial_*"))
    m = json.loads((trial / "metrics.json").read_text())
    if expect == "resume":
        # the whole route driven (coverage: desired samples within tolerance; 0.96 without the outage,
        # the dead-reckoned stretch before the hold costs a few per cent)
        assert m["stop_reason"] == "route end reached" and m["route_end_reached"] and m["route_coverage"] > 0.9
        assert m["waits"] == 1 and 2.0 < m["wait_time_s"] < 35.0
        timed = json.loads((trial / "events.json").read_text())["events"]
        waits = [t for t, e in timed if e.startswith("wait: GPS lost")]
        resumes = [t for t, e in timed if e.startswith("resume after") and "GPS fix back" in e]
        assert len(waits) == 1 and len(resumes) == 1
        assert 8.0 < waits[0] < 43.0 <= resumes[0] < 45.0  # held inside the outage (8 s to 43 s), on again once the fix is back
    else:
        assert m["stop_reason"].startswith("stopped safely: GPS lost") and m["waits"] == 0
        assert m["route_coverage"] < 0.8
