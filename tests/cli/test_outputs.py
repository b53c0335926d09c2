"""Nothing already written is lost, and nothing listens on the network (issue 15, parts 5 and 6).

- ``optnav run`` is all or nothing: a failed, interrupted or SIGKILLed run leaves the earlier
  run byte for byte; a used folder is refused (exit 2, one line) unless ``--force``, which
  replaces it with no stale ``trial_*``; a bad ``--waypoints`` never touches ``waypoints.csv``;
- ``optnav plot`` deletes nothing; a stray or damaged file in ``runs/`` is reported and skipped;
- one sweep per folder (a real ``flock``: refused with the holder's pid, released by SIGKILL);
- every file honours the umask; checkpoints are saved atomically and never, by the documented
  commands, over the shipped ones; the embedded Dask cluster listens on 127.0.0.1 only.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from optnav.cli import main
from optnav.config import validate
from optnav.files import FolderLocked, atomic_path, exclusive_lock, staged_dir, write_json
from optnav.sweep.design import SweepConfig
from optnav.sweep.engine import LOCK_FILE, run_sweep
from optnav.sweep.table import RUNS_DIR, consolidate, row_for, write_part

import sweep_toys
from cli_runs import assert_one_line_error, in_process, snapshot
from repo_paths import HELPERS, ROOT, helpers_env

pytestmark = pytest.mark.usefixtures("helpers_on_pythonpath")  # workers import the toy run function by name

SHORT = ["--no-progress", "--set", "field.row_length=8", "--set", "route.n_paths=2"]  # a short run with its plots
ENV = helpers_env(PYTHONWARNINGS="ignore")
TOY = {
    "name": "toy",
    "base": "default",
    "seeds": [0, 1],
    "set": {"route.n_paths": 2},
    "grid": {"vehicle.wheelbase": [0.6, 0.7, 0.8], "field.row_spacing": [0.9, 1.0]},
}


def leftovers(out: Path) -> list[str]:
    """Staged or moved-aside folders of ``out`` beside it (a finished or refused run leaves none)."""
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.") and p.is_dir())


# ---- optnav run: all or nothing -------------------------------------------------------------


def test_a_used_folder_is_refused_and_force_replaces_it_cleanly(capsys, earlier):
    import json

    out, before = earlier
    code, err = in_process(capsys, "run", "default", "--out", str(out), *SHORT)
    assert_one_line_error(code, err, "holds an earlier run")
    assert "--force" in err
    assert snapshot(out) == before and leftovers(out) == []

    assert main(["run", "default", "--out", str(out), *SHORT, "--seed", "5", "--force"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".optnav-run.json", "events.json", "gps.parquet", "log.parquet", "metrics.json", "plants_touched.json",
                     "scenario.json", "trajectory.pdf", "trajectory.png", "waypoints.csv"]
    manifest = json.loads((out / ".optnav-run.json").read_text())["files"]  # what a later --force may replace
    assert manifest == names[1:]
    assert not any(n.startswith("trial_") for n in names)  # the earlier run's trials are gone with it
    assert json.loads((out / "metrics.json").read_text())["seed"] == 5
    assert leftovers(out) == []  # neither the staged nor the replaced folder is left beside it


def test_force_never_clears_a_folder_that_is_not_a_run(capsys, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my thesis\n")
    code, err = in_process(capsys, "run", "default", "--out", str(out), *SHORT, "--force")
    assert_one_line_error(code, err, "not an optnav run (notes.txt)")
    assert list(snapshot(out)) == ["notes.txt"] and (out / "notes.txt").read_text() == "my thesis\n"
    assert leftovers(out) == []


@pytest.mark.parametrize("out", [".", ".."])
def test_the_current_folder_is_never_an_out(capsys, monkeypatch, tmp_path, out):
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    code, err = in_process(capsys, "run", "default", "--out", out, *SHORT, "--force")
    assert_one_line_error(code, err, "is the current folder or holds it")
    assert list(tmp_path.iterdir()) == [here] and list(here.iterdir()) == []


class Boom(RuntimeError):
    pass


@pytest.mark.parametrize("exc, rc", [(Boom("disk full"), None), (KeyboardInterrupt(), 130)])
def test_a_run_that_fails_after_writing_leaves_the_earlier_run_byte_identical(monkeypatch, earlier, exc, rc):
    import optnav.experiments.single as single

    out, before = earlier
    real = single.write_episode
    staged = []

    def write_then_fail(result, out_dir):
        real(result, out_dir)  # every file of the new run written, metrics.json included ...
        staged.append(Path(out_dir))
        raise exc  # ... and then it fails

    monkeypatch.setattr(single, "write_episode", write_then_fail)
    args = ["run", "default", "--out", str(out), *SHORT, "--force"]
    if rc is None:
        with pytest.raises(Boom):
            main(args)
    else:
        assert main(args) == rc
    assert staged and staged[0] != out and staged[0].parent == out.parent  # it wrote beside, not into, --out
    assert snapshot(out) == before
    assert leftovers(out) == []  # the staged folder is removed


def test_a_run_killed_after_its_recording_leaves_the_earlier_run_byte_identical(earlier):
    out, before = earlier
    cmd = [sys.executable, "-m", "optnav.cli", "run", "paper-gps", "--out", str(out), "--force", *SHORT,
           "--set", "experiment.trials=4", "--set", "experiment.plots=false"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline, recorded = time.monotonic() + 120, []
        while time.monotonic() < deadline and proc.poll() is None and not recorded:
            recorded = list(out.parent.glob(f".{out.name}.staged-*/waypoints.csv"))
            time.sleep(0.02)
        assert recorded, f"no recording was staged: {proc.stderr.read().decode()[-2000:] if proc.poll() is not None else ''}"
        assert proc.poll() is None, "the run ended before the kill"
        assert not (recorded[0].parent / "metrics.json").exists()  # killed between recording and metrics
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.stderr.close()
    assert snapshot(out) == before  # no new waypoints beside the old metrics
    assert len(leftovers(out)) == 1  # the killed run's staged folder, hidden beside --out

    # the next run into the folder cleans it up (it holds the folder's lock: no live run owns it)
    assert main(["run", "default", "--out", str(out), *SHORT, "--force"]) == 0
    assert leftovers(out) == [] and (out / "waypoints.csv").is_file()


def test_a_second_run_into_a_folder_in_use_is_refused_with_the_holders_pid(capsys, tmp_path):
    out = tmp_path / "busy"
    with exclusive_lock(tmp_path / ".busy.lock", "--out"):  # what a running `optnav run --out busy` holds
        code, err = in_process(capsys, "run", "default", "--out", str(out), *SHORT)
    assert_one_line_error(code, err, f"in use by pid {os.getpid()}")
    assert not out.exists()


BAD_WAYPOINTS = {
    "malformed": "time,lat,lon,fix_quality\n0,31.47,oops,4\n",
    "one place": "time,lat,lon,fix_quality\n" + "".join(f"{i},31.4720,-83.5280,4\n" for i in range(10)),
}


@pytest.mark.parametrize("scenario", ["paper-gps", "paper-hybrid", "tracker-comparison"])
@pytest.mark.parametrize("bad", list(BAD_WAYPOINTS))
def test_a_bad_waypoint_file_leaves_the_earlier_waypoints_intact(capsys, tmp_path, earlier, scenario, bad):
    out, before = earlier
    assert "trial_0/waypoints.csv" in before
    wp = tmp_path / "bad.csv"
    wp.write_text(BAD_WAYPOINTS[bad])
    code, err = in_process(capsys, "run", scenario, "--out", str(out), *SHORT, "--waypoints", str(wp), "--force")
    assert_one_line_error(code, err, "waypoint file" if bad == "malformed" else "points are identical")
    assert snapshot(out) == before and leftovers(out) == []


# ---- sweep folders: read-only plot, stray files, one sweep at a time -------------------------


def _toy_rows(cfg: SweepConfig, runs: Path) -> None:
    """Parts of every run of ``cfg`` with the toy metrics, as a finished sweep leaves them."""
    for spec in cfg.runs():
        L, w = spec.values["vehicle.wheelbase"], spec.values["field.row_spacing"]
        m = 100.0 * ((L - 0.7) ** 2 + (w - 1.0) ** 2) + spec.seed
        write_part(runs, row_for(spec, {"status": "ok", "wall_s": 0.1, "metric.lateral_error_mean_cm": m}))


def test_plot_deletes_nothing_and_reports_the_files_it_skips(tmp_path):
    out = tmp_path / "sweep"
    cfg = validate(SweepConfig, TOY)
    _toy_rows(cfg, out / RUNS_DIR)
    consolidate(out, cfg.runs())
    time.sleep(0.01)
    (out / RUNS_DIR / "0123456789abcdef.parquet").write_bytes(b"PAR1 damaged by a full disk")  # newer than the table
    (out / RUNS_DIR / "notes.txt").write_text("not a part\n")
    before = snapshot(out)
    r = subprocess.run([sys.executable, "-m", "optnav.cli", "plot", str(out), "--no-runs"],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    after = snapshot(out)
    assert {k: v for k, v in after.items() if not k.startswith("figures/")} == before  # nothing deleted or rewritten
    assert any(k.startswith("figures/") and k.endswith(".pdf") for k in after)
    warned = [ln for ln in r.stderr.splitlines() if ln.startswith("optnav: warning: skipped")]
    assert len(warned) == 2, r.stderr
    assert any("0123456789abcdef.parquet" in ln and "not readable as Parquet" in ln for ln in warned)
    assert any("notes.txt" in ln and "not a run part" in ln for ln in warned)


def test_a_stray_parquet_in_runs_is_skipped_with_a_warning(tmp_path, caplog):
    out = tmp_path / "sweep"
    runs = out / RUNS_DIR
    runs.mkdir(parents=True)
    pd.DataFrame({"x": [1.0, 2.0]}).to_parquet(runs / "exported.parquet")  # someone's own table
    pd.DataFrame([{"run_id": "other", "status": "ok", "finished_at": 1.0}]).to_parquet(runs / "copy.parquet")
    before = snapshot(runs)
    cfg = validate(SweepConfig, TOY)
    with caplog.at_level(logging.WARNING, logger="optnav.sweep.table"):
        table, summary = run_sweep(cfg, out, run_fn=sweep_toys.toy_run, workers=1, progress=False)
    assert summary.n_run == summary.n_ok == 12 and summary.n_failed == 0
    assert sorted(table["run_id"]) == sorted(s.run_id for s in cfg.runs())  # the strays are no rows
    skipped = [r.getMessage() for r in caplog.records if "skipped" in r.getMessage()]
    assert len(skipped) == 2, skipped  # reported once each, at the start
    assert any("exported.parquet" in m and "no column run_id" in m for m in skipped)
    assert any("copy.parquet" in m and "'other'" in m for m in skipped)
    assert {k: v for k, v in snapshot(runs).items() if k in before} == before  # kept as they were


SWEEP_BG = """
import sys
sys.path.insert(0, {helpers!r})
import sweep_toys
from optnav.config import validate
from optnav.sweep.design import SweepConfig
from optnav.sweep.engine import run_sweep
run_sweep(validate(SweepConfig, {cfg!r}), {out!r}, run_fn=sweep_toys.toy_run, workers=1, progress=False)
"""


def _toml(cfg: dict) -> str:
    import json

    lines = [f'name = "{cfg["name"]}"', f'base = "{cfg["base"]}"', f"seeds = {json.dumps(cfg['seeds'])}", "[set]"]
    lines += [f'"{k}" = {json.dumps(v)}' for k, v in cfg["set"].items()] + ["[grid]"]
    lines += [f'"{k}" = {json.dumps(v)}' for k, v in cfg["grid"].items()]
    return "\n".join(lines) + "\n"


def test_a_second_sweep_into_a_running_sweeps_folder_is_refused_and_sigkill_frees_it(tmp_path):
    out = tmp_path / "sweep"
    env = {**ENV, "OPTNAV_TOY_SLEEP": "5.0"}  # 12 runs × 5 s on one worker: still running when asked, even under load
    proc = subprocess.Popen([sys.executable, "-c", SWEEP_BG.format(helpers=str(HELPERS), cfg=TOY, out=str(out))],
                            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline, lock = time.monotonic() + 90, out / LOCK_FILE
        while time.monotonic() < deadline and proc.poll() is None:
            if lock.exists() and f'"pid": {proc.pid}' in lock.read_text():
                break  # the first sweep holds the folder (its pid is in the lock file)
            time.sleep(0.05)
        assert proc.poll() is None, f"the first sweep ended early: {proc.stderr.read().decode()[-2000:]}"

        toml = tmp_path / "toy.toml"
        toml.write_text(_toml(TOY))
        r = subprocess.run([sys.executable, "-m", "optnav.cli", "sweep", str(toml), "--out", str(out), "--no-progress"],
                           capture_output=True, text=True, env=ENV, timeout=120)
        assert r.returncode == 2, r.stderr[-2000:]
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"in use by pid {proc.pid}" in lines[0], r.stderr
        with pytest.raises(FolderLocked, match=f"pid {proc.pid}"):
            run_sweep(validate(SweepConfig, TOY), out, run_fn=sweep_toys.toy_run, progress=False)
        n_before = len(list((out / RUNS_DIR).glob("*.parquet")))

        os.kill(proc.pid, signal.SIGKILL)  # the sweep's own process only: its lock must go with it
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # then its cluster's processes
        except ProcessLookupError:
            pass
        proc.stderr.close()
    assert n_before < 12
    table, summary = run_sweep(validate(SweepConfig, TOY), out, run_fn=sweep_toys.toy_run, workers=1, progress=False)
    assert summary.n_skipped >= n_before and summary.n_skipped + summary.n_run == 12
    assert len(table) == 12 and table["run_id"].is_unique and (table["status"] == "ok").all()


def test_the_lock_is_released_when_its_holder_is_sigkilled(tmp_path):
    lock = tmp_path / "x.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", f"import time; from optnav.files import exclusive_lock\n"
         f"with exclusive_lock({str(lock)!r}, 'x'):\n    print('held', flush=True); time.sleep(60)"],
        env=ENV, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderLocked, match=f"x is in use by pid {holder.pid} on "):
            with exclusive_lock(lock, "x"):
                pass
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
    finally:
        holder.kill()
        holder.stdout.close()
    assert lock.exists()  # the stale file stays ...
    with exclusive_lock(lock, "x"):  # ... and blocks no one
        assert f'"pid": {os.getpid()}' in lock.read_text()
    assert lock.read_text() == ""  # released cleanly: no pid left to mislead


# ---- permissions, checkpoints, the dashboard --------------------------------------------------


@pytest.mark.parametrize("umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700), (0o002, 0o664, 0o775)])
def test_written_files_and_run_folders_honour_the_umask(tmp_path, umask, file_mode, dir_mode):
    old = os.umask(umask)
    try:
        p = write_json(tmp_path / "a" / "m.json", {"x": 1})
        with atomic_path(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"1")
        with staged_dir(tmp_path / "run") as stage:
            write_json(stage / "metrics.json", {"x": 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == file_mode
    assert stat.S_IMODE((tmp_path / "b.bin").stat().st_mode) == file_mode
    assert stat.S_IMODE((tmp_path / "run").stat().st_mode) == dir_mode
    assert stat.S_IMODE((tmp_path / "run" / "metrics.json").stat().st_mode) == file_mode


def test_checkpoints_are_saved_atomically_with_the_umask(tmp_path, monkeypatch):
    import torch

    from optnav.perception.network.unet import UNet, load_checkpoint, save_checkpoint

    path = tmp_path / "unet.pt"
    save_checkpoint(path, UNet(1, 2), {"epoch": 1})
    good = path.read_bytes()
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~_umask()

    def half_then_die(obj, f, *a, **k):  # half the bytes where torch.save writes (a buffer, then the file), then a full disk
        (f.write if hasattr(f, "write") else Path(f).write_bytes)(good[: len(good) // 2])
        raise OSError("No space left on device")

    monkeypatch.setattr(torch, "save", half_then_die)
    with pytest.raises(OSError, match="No space"):
        save_checkpoint(path, UNet(1, 2), {"epoch": 2})
    assert path.read_bytes() == good and [p.name for p in tmp_path.iterdir()] == ["unet.pt"]
    assert load_checkpoint(path)[1]["epoch"] == 1


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


def test_training_refuses_to_write_over_the_shipped_checkpoints(capsys, tmp_path):
    from optnav.perception.config import DEFAULT_WEIGHTS

    shipped = DEFAULT_WEIGHTS["synthetic"]
    before = shipped.read_bytes()
    missing = str(tmp_path / "none")
    code, err = in_process(capsys, "perception", "train", "--data", missing, "--val", missing, "--out", str(shipped))
    assert_one_line_error(code, err, "shipped checkpoints folder")
    # --force lets it through that check (it then stops at the missing data, before any training)
    code, err = in_process(capsys, "perception", "train", "--data", missing, "--val", missing, "--out", str(shipped), "--force")
    assert_one_line_error(code, err, "not a synthetic dataset")
    assert shipped.read_bytes() == before


def test_the_docs_train_commands_write_to_results_not_the_shipped_checkpoints():
    text = "".join(p.read_text() for p in sorted((ROOT / "docs").rglob("*.md")) if "notes" not in p.parts).replace("\\\n", " ")
    outs = re.findall(r"optnav perception train [^\n]*?--out (\S+)", text)
    assert len(outs) >= 2, outs
    assert all(o.startswith("results/") and "checkpoints" not in o for o in outs), outs


def _listening(pids: list[int]) -> list[tuple[str, int]]:
    import psutil

    out = []
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]
    return out


def _http_status(port: int, path: str) -> int:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


@pytest.mark.parametrize("dashboard", [False, True])
def test_the_embedded_cluster_listens_on_loopback_only(dashboard):
    import psutil

    from optnav.sweep.engine import Cluster

    cluster = Cluster(None, 1, dashboard=dashboard)
    try:
        pids = [os.getpid()] + [p.pid for p in psutil.Process().children(recursive=True)]
        socks = _listening(pids)
        assert socks, "the scheduler listens somewhere"
        assert {ip for ip, _ in socks} == {"127.0.0.1"}, socks  # not 0.0.0.0 / :: (all interfaces)
        port = cluster.cluster.scheduler.services["dashboard"].port  # Dask's HTTP server (health, metrics)
        assert ("127.0.0.1", port) in socks
        assert _http_status(port, "/health") == 200
        if dashboard:
            assert cluster.dashboard_link == f"http://127.0.0.1:{port}/status"
            assert _http_status(port, "/status") == 200
        else:
            assert cluster.dashboard_link is None
            assert _http_status(port, "/status") == 404  # no dashboard pages unless asked for
    finally:
        cluster.close()
