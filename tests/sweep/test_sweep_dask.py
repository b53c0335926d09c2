"""A sweep against an external Dask cluster (``dask scheduler`` + ``dask worker`` processes on
localhost, random free ports) gives the same table as the embedded LocalCluster."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from optnav.config import validate
from optnav.sweep.engine import run_sweep
from optnav.sweep.design import SweepConfig

import sweep_toys
from repo_paths import helpers_env

BIN = Path(sys.executable).parent
VOLATILE = ["wall_s", "worker", "finished_at", "code_version"]  # differ between any two runs of the same sweep


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """Scheduler address of a `dask scheduler` + `dask worker` (2 processes × 1 thread) pair."""
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = helpers_env()
    logs = [open(tmp / "scheduler.log", "wb"), open(tmp / "worker.log", "wb")]
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, cwd=tmp, stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True,
        ))
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written in one go, but give the scheduler its first tick
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "worker", "--scheduler-file", str(sched_file), "--nworkers", "2", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
            env=env, cwd=tmp, stdout=logs[1], stderr=subprocess.STDOUT, start_new_session=True,
        ))
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        for f in logs:
            f.close()


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=VOLATILE).sort_values("run_id").reset_index(drop=True)


def test_external_scheduler_gives_the_same_table_as_local_cluster(dask_cluster, tmp_path, monkeypatch):
    cfg = validate(
        SweepConfig,
        {
            "name": "toy-dask",
            "base": "default",
            "seeds": [3, 4],
            "grid": {"vehicle.wheelbase": [0.6, 0.7, 0.8], "field.row_spacing": [1.0, 2.0]},
            "keep_artifacts": False,
        },
    )
    remote, s_remote = run_sweep(cfg, tmp_path / "remote", scheduler=dask_cluster, run_fn=sweep_toys.toy_run, progress=False)
    local, s_local = run_sweep(cfg, tmp_path / "local", run_fn=sweep_toys.toy_run, workers=2, progress=False)
    assert s_remote.scheduler == dask_cluster and s_remote.workers == 2
    assert s_local.scheduler.startswith("LocalCluster")
    assert len(remote) == len(local) == 12 and (remote["status"] == "ok").sum() == 6
    pd.testing.assert_frame_equal(_comparable(remote), _comparable(local))
    # both worker processes of the external cluster took runs
    assert remote["worker"].nunique() == 2 or len(remote) < 2
    assert not (tmp_path / "remote" / "artifacts").exists()  # keep_artifacts = false


REAL = {
    "name": "real-dask",
    "base": "default",
    "seeds": [0, 1],
    "set": {"field.row_length": 6.0, "route.n_paths": 2, "sim.progress": False},
    "grid": {"route.speed": [0.6, 0.9]},
    "keep_artifacts": False,
}


@pytest.mark.slow
def test_real_runs_on_external_scheduler_match_local_cluster(dask_cluster, tmp_path, monkeypatch):
    """The real experiment (reference driver, tiny field) through both clusters: same table."""
    cfg = validate(SweepConfig, REAL)
    remote, _ = run_sweep(cfg, tmp_path / "remote", scheduler=dask_cluster, progress=False)
    local, _ = run_sweep(cfg, tmp_path / "local", workers=2, progress=False)
    assert (remote["status"] == "ok").all() and len(remote) == 4
    wall = [c for c in remote.columns if "wall_time" in c]  # the runner's own timing
    pd.testing.assert_frame_equal(_comparable(remote).drop(columns=wall), _comparable(local).drop(columns=wall))
    assert remote["metric.lateral_error_mean_cm"].between(0.0, 20.0).all()


@pytest.mark.slow
def test_oracle_runs_do_not_load_torch_and_jax_compiles_once_per_worker(tmp_path, monkeypatch):
    """Visual navigation with oracle perception: no torch in the worker; the second run on the
    same worker compiles nothing new (the DWA's jitted functions are reused)."""
    cfg = validate(
        SweepConfig,
        {
            "name": "probe",
            "base": "paper-vision",
            "seeds": [0, 1, 2],
            "set": {"perception.mode": "oracle", "field.row_length": 6.0, "sim.progress": False},
            "keep_artifacts": False,
        },
    )
    table, summary = run_sweep(cfg, tmp_path / "probe", workers=1, run_fn=sweep_toys.real_run_probe, progress=False)
    assert (table["status"] == "ok").all(), table["error"].tolist()
    assert table["metric.probe.pid"].nunique() == 1  # one worker took every run
    assert not table["metric.probe.torch_loaded"].any()
    compiles = table.sort_values("finished_at")["metric.probe.jax_compiles"].tolist()
    assert compiles[0] > 0 and compiles[1:] == [0] * (len(compiles) - 1), compiles
