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
from optnav.sweep import run_sweep
from optnav.sweep_config import SweepConfig

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))
import sweep_toys  # noqa: E402

BIN = Path(sys.executable).parent
VOLATILE = ["wall_s", "worker", "finished_at"]  # differ between any two runs of the same sweep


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
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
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
    monkeypatch.setenv("PYTHONPATH", str(TESTS))  # for the LocalCluster's worker processes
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
