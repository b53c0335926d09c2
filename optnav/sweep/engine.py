"""The sweep engine: run every design point × seed of a :class:`SweepConfig` on Dask.

Runs go through ``dask.distributed``: an embedded ``LocalCluster`` (worker processes, one
thread each) by default, or an existing cluster given by its scheduler address — the same
code path (a ``Client``). Each finished run is written by the client to its own part of the
results table (:mod:`optnav.sweep.table`), consolidated into ``DIR/results.parquet`` at the
end and on every start. A sweep that is killed and started again skips the runs whose part
exists, so every run is in the table exactly once. A run that raises is recorded with ``status = "failed"`` and its error.
A tuning study (:mod:`optnav.sweep.tune`) runs its candidates through the same pieces:
:class:`Cluster` (``submit``), :func:`execute_run`, :func:`record` and :func:`prepare_runs_dir`.

Workers stay alive across runs and execute :func:`execute_run`, whose experiment lookup and
scenario build are cached per worker process (``functools.lru_cache``); the planners cache
their compiled JAX functions and loaded networks per process the same way
(``optnav.planners.dwa.planner.cached_dwa``, ``optnav.perception.runtime.pipeline.cached_segmenter``), so a
worker compiles and loads once and every later run reuses it. The engine itself imports
neither torch nor JAX; oracle-perception runs never import torch.

Per run, ``DIR/artifacts/<run_id>/`` keeps the experiment's output (logs, metrics), the run's
design point (``run_spec.json``) and its printed output (``run.log``). Sweeps set
``experiment.trials = 1`` (a run is one trial) and ``experiment.plots = false`` (no per-run
figures) unless the sweep file sets them.

One sweep at a time per folder: ``DIR/.sweep.lock`` is held (``fcntl.flock``) while a sweep
runs, so a second sweep into the same folder is refused with the first one's pid; the kernel
drops the lock when its holder dies, SIGKILL included. The embedded cluster listens on
127.0.0.1 only, and its dashboard is off unless asked for (``dashboard=True``), then on
127.0.0.1 too. An external ``scheduler`` must be a cluster you trust: Dask runs the pickled
functions it is sent, so whoever controls the scheduler or its workers runs code as you.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import functools
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import pandas as pd

from optnav.config import ConfigError
from optnav.files import exclusive_lock, write_text
from optnav.sweep.design import RunSpec, SweepConfig, load_sweep, validate_points
from optnav.sweep.table import METRIC_PREFIX, RESULTS_FILE, RUNS_DIR, consolidate, flatten_metrics, row_for, write_part

log = logging.getLogger(__name__)

RunFn = Callable[[Any, Path], Mapping[str, Any]]
"""A run function: ``(scenario: Scenario, out_dir: Path) -> metrics dict``."""

ARTIFACTS_DIR = "artifacts"
SUMMARY_FILE = "sweep.json"
LOCK_FILE = ".sweep.lock"
RUN_SPEC_FILE = "run_spec.json"
RUN_LOG_FILE = "run.log"


# ---- what a worker runs ---------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _experiment_fn(kind: str) -> Callable[..., Mapping[str, Any]]:
    """The experiment callable for ``kind`` (``optnav.scenario.EXPERIMENTS``), imported once per worker."""
    from optnav.experiments import get_experiment

    return get_experiment(kind)


@functools.lru_cache(maxsize=256)
def _scenario(scenario_json: str) -> Any:
    """Validated Scenario for a JSON dict (cached: repeated points build it once per worker)."""
    from optnav.scenario import scenario_from_dict

    return scenario_from_dict(json.loads(scenario_json))


def run_experiment(scenario: Any, out_dir: Path) -> Mapping[str, Any]:
    """The default run function: the scenario's experiment for its seed, without a progress bar."""
    from optnav.experiments import finish_metrics

    kind = getattr(scenario.experiment, "kind", "single")
    _experiment_fn(kind)(scenario, out_dir, False)
    return finish_metrics(scenario, out_dir)  # the metrics as `optnav run` writes them


@contextlib.contextmanager
def _captured_output(path: Path) -> Iterator[None]:
    """The run's prints and log records go to its own file, not through the worker into the
    sweep's progress bar (a root handler also keeps logging's last-resort stderr handler quiet)."""
    with open(path, "w") as fh:
        handler = logging.StreamHandler(fh)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root = logging.getLogger()
        root.addHandler(handler)
        try:
            with contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh):
                yield
        finally:
            root.removeHandler(handler)


def execute_run(spec: RunSpec, run_fn: RunFn | None, artifacts_root: str | None) -> dict[str, Any]:
    """Run one design point on a worker and return its table row (never raises)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": spec.run_id, "status": "ok", "error": None}
    tmp: str | None = None
    try:
        scenario = _scenario(json.dumps(spec.scenario, sort_keys=True))
        if artifacts_root is not None:
            out_dir = Path(artifacts_root) / spec.run_id
            if out_dir.exists():
                shutil.rmtree(out_dir)
            out_dir.mkdir(parents=True)
            # the raw design point: rebuilds the run's scenario exactly (for `optnav plot`)
            (out_dir / RUN_SPEC_FILE).write_text(json.dumps(dataclasses.asdict(spec), sort_keys=True, default=str))
        else:
            tmp = tempfile.mkdtemp(prefix=f"optnav-run-{spec.run_id}-")
            out_dir = Path(tmp)
        with _captured_output(out_dir / RUN_LOG_FILE):
            metrics = (run_fn or run_experiment)(scenario, out_dir)
        if not isinstance(metrics, Mapping):
            raise TypeError(f"run function returned {type(metrics).__name__}, expected a metrics dict")
        row.update({METRIC_PREFIX + k: v for k, v in flatten_metrics(metrics).items()})
    except (Exception, SystemExit) as exc:  # a run's failure is data, not the sweep's end
        last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        where = f" (at {Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}{where}".strip())
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return row


# ---- the cluster ----------------------------------------------------------------------------


CONNECT_TIMEOUT_S = 5.0
"""How long to wait for an existing scheduler to answer before refusing its address."""


def connect(scheduler: str) -> Any:
    """A ``Client`` to the scheduler at ``scheduler``; a malformed or unreachable address is a
    one-line :class:`ConfigError` after at most :data:`CONNECT_TIMEOUT_S`."""
    from distributed import Client

    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, ValueError, TypeError) as exc:  # timeouts are OSErrors; bad addresses ValueErrors
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(
            f"--scheduler '{scheduler}': no Dask scheduler there ({why}); give a running scheduler's address, "
            "e.g. tcp://HOST:8786"
        ) from None


class Cluster:
    """A ``Client`` to an existing scheduler, or to an embedded ``LocalCluster`` we own.

    The embedded one binds the scheduler, workers and HTTP server to 127.0.0.1 (nothing on
    the network: the dashboard has no authentication and Dask executes what it is sent); the
    dashboard pages are served only with ``dashboard`` (link in :attr:`dashboard_link`).
    """

    def __init__(self, scheduler: str | None, workers: int, dashboard: bool = False):
        from distributed import Client, LocalCluster

        self.cluster = None
        self.dashboard_link: str | None = None
        if scheduler:
            self.client = connect(scheduler)
        else:
            self.cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                # a free port on loopback (":0" alone would listen on every interface)
                dashboard_address="127.0.0.1:0",
                scheduler_kwargs={"dashboard": dashboard},  # off: only Dask's health/metrics routes
                silence_logs=logging.ERROR,
            )
            self.client = Client(self.cluster)
            if dashboard:
                self.dashboard_link = self.cluster.dashboard_link
        self.address = self.client.scheduler.address

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def submit(self, spec: RunSpec, run_fn: RunFn | None, artifacts: str | None):
        """Start one run on a worker (:func:`execute_run`); returns its future."""
        return self.client.submit(execute_run, spec, run_fn, artifacts, key=f"run-{spec.run_id}", pure=False)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def record(runs_dir: Path, spec: RunSpec, fut: Any) -> dict[str, Any]:
    """The finished run's table row, written at once to its part in ``runs_dir`` (a worker that
    died is a failed run)."""
    try:
        result = fut.result()
    except Exception as exc:  # the worker died (KilledWorker, ...)
        result = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "wall_s": math.nan}
    row = row_for(spec, result)
    write_part(runs_dir, row)
    fut.release()
    return row


def stale_runs(done: pd.DataFrame, specs: list[RunSpec]) -> set[str]:
    """Finished runs whose scenario is no longer the spec's (the base scenario or [set] changed
    under the same point and seed): they are run again, never reused. Rows from before the
    digest was recorded cannot be checked and are reused."""
    if not len(done) or "scenario_digest" not in done:
        return set()
    now = {s.run_id: s.scenario_digest for s in specs}
    was = done.dropna(subset=["scenario_digest"])
    stale = {r for r, d in zip(was["run_id"], was["scenario_digest"]) if r in now and d != now[r]}
    if stale:
        log.warning(f"{len(stale)} finished run(s) were made from another scenario (the base or [set] changed since): running them again")
    return stale


def prepare_runs_dir(out: Path) -> Path:
    """``out/runs/``, created, without the temp files a kill mid-write left behind."""
    runs_dir = out / RUNS_DIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    return runs_dir


# ---- the sweep ------------------------------------------------------------------------------


@dataclass
class SweepSummary:
    name: str
    out_dir: str
    n_total: int
    n_skipped: int
    n_run: int
    n_ok: int
    n_failed: int
    wall_s: float
    runs_per_min: float
    scheduler: str
    workers: int
    fingerprint: str
    started_at: float
    swept_keys: list[str] = field(default_factory=list)
    variants: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    base: str = ""
    code_versions: list[str] = field(default_factory=list)

    def line(self) -> str:
        mixed = f" [table mixes runs of {len(self.code_versions)} code versions]" if len(self.code_versions) > 1 else ""
        return (
            f"sweep '{self.name}': {self.n_run} runs ({self.n_ok} ok, {self.n_failed} failed; "
            f"{self.n_skipped} already done) in {self.wall_s:.1f} s wall — {self.runs_per_min:.1f} runs/min; "
            f"table: {Path(self.out_dir) / RESULTS_FILE}{mixed}"
        )


RUN_FOLDER_MARKS = ("metrics.json", ".optnav-run.json")  # what `optnav run` leaves at the top of its folder
STUDY_MARK = "tune.json"  # what `optnav tune` leaves (optnav.sweep.tune.TUNE_FILE)


def refuse_foreign_folder(out_dir: Path) -> None:
    """Refuse (one line) an ``out_dir`` that holds an ``optnav run`` or a study: a sweep's
    lock, runs and tables would mix into it. Checked before anything is written."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out '{out_dir}' exists and is not a directory")
    marks = [m for m in (*RUN_FOLDER_MARKS, STUDY_MARK) if (out_dir / m).exists()]
    if marks:
        what = "a study" if marks == [STUDY_MARK] else "an optnav run"
        raise ConfigError(f"--out '{out_dir}' holds {what} ({', '.join(marks)}), not a sweep; choose another folder for the sweep")


DISK_FULL = f"[Errno {errno.ENOSPC}]"  # how an ENOSPC reads in a failed run's error


def disk_full(row: Mapping[str, Any]) -> bool:
    """Whether the run of table row ``row`` failed because a disk was full (ENOSPC)."""
    return row.get("status") != "ok" and DISK_FULL in str(row.get("error") or "")


def _check_folder(out_dir: Path, cfg: SweepConfig, force: bool) -> None:
    prev = out_dir / SUMMARY_FILE
    if not prev.exists() or force:
        return
    try:
        old = json.loads(prev.read_text()).get("fingerprint")
    except (OSError, json.JSONDecodeError):
        return
    if old and old != cfg.fingerprint():
        raise ConfigError(
            f"'{out_dir}' holds results of a sweep with a different base or [set] "
            f"(fingerprint {old} ≠ {cfg.fingerprint()}); use another --out, or --force to mix them"
        )


def run_sweep(
    sweep: SweepConfig | str | Path,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    run_fn: RunFn | None = None,
    retry_failed: bool = False,
    force: bool = False,
    progress: bool = True,
    root: Path | None = None,
    max_runs: int | None = None,
    dashboard: bool = False,
) -> tuple[pd.DataFrame, SweepSummary]:
    """Run a sweep into ``out_dir``; returns the consolidated table and a summary.

    ``sweep`` is a :class:`SweepConfig` or a path to its TOML. ``run_fn(scenario, out_dir)``
    replaces the real experiment (tests, custom studies); it must be importable by workers.
    Runs already in ``out_dir`` are skipped (failed ones too, unless ``retry_failed``).
    ``max_runs`` stops submitting after that many new runs (for staged sweeps).
    ``dashboard`` serves the embedded cluster's Dask dashboard on 127.0.0.1 (its link is
    printed). A sweep already running into ``out_dir`` makes this one raise
    :class:`~optnav.files.FolderLocked` (a ``ConfigError``) naming its pid.
    """
    if not isinstance(sweep, SweepConfig):
        sweep, root = load_sweep(sweep)
    if workers < 1:
        raise ConfigError(f"--workers = {workers}: need at least 1")
    out = Path(out_dir)
    specs = sweep.runs(root)
    validate_points(sweep, specs)  # every point's scenario, before any run
    if scheduler:
        connect(scheduler).close()  # a bad address is refused before anything is written
    refuse_foreign_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / LOCK_FILE, f"sweep folder '{out}'"):
        return _run_locked(sweep, out, specs, scheduler=scheduler, workers=workers, run_fn=run_fn,
                           retry_failed=retry_failed, force=force, progress=progress, max_runs=max_runs,
                           dashboard=dashboard)


def _run_locked(
    sweep: SweepConfig, out: Path, specs: list[RunSpec], *, scheduler: str | None, workers: int,
    run_fn: RunFn | None, retry_failed: bool, force: bool, progress: bool, max_runs: int | None, dashboard: bool,
) -> tuple[pd.DataFrame, SweepSummary]:
    """:func:`run_sweep` once ``out``'s lock is held."""
    from distributed import as_completed
    from tqdm import tqdm

    _check_folder(out, sweep, force)
    runs_dir = prepare_runs_dir(out)  # under the lock: no live writer owns a temp file

    done = consolidate(out, specs)
    done_ok = set(done.loc[done["status"] == "ok", "run_id"]) if len(done) else set()
    done_all = set(done["run_id"]) if len(done) else set()
    skip = (done_ok if retry_failed else done_all) - stale_runs(done, specs)
    todo = [s for s in specs if s.run_id not in skip]
    if max_runs is not None:
        todo = todo[:max_runs]
    n_skipped = sum(1 for s in specs if s.run_id in skip)

    artifacts = str((out / ARTIFACTS_DIR).resolve()) if sweep.keep_artifacts else None
    started = time.time()
    t0 = time.perf_counter()
    n_ok = n_failed = 0
    address = scheduler or "embedded LocalCluster"
    n_workers = workers
    if todo:
        cluster = Cluster(scheduler, workers, dashboard)
        address = scheduler or f"LocalCluster {cluster.address}"
        if cluster.dashboard_link:
            log.info(f"Dask dashboard (this machine only): {cluster.dashboard_link}")
        n_workers = cluster.n_workers or workers
        try:
            by_key = {}
            futures = []
            for spec in todo:
                fut = cluster.submit(spec, run_fn, artifacts)
                by_key[fut.key] = spec
                futures.append(fut)
            bar = tqdm(total=len(todo), desc=sweep.name, unit="run", disable=not progress, dynamic_ncols=True, file=sys.stderr)
            with bar:
                for fut in as_completed(futures):
                    row = record(runs_dir, by_key[fut.key], fut)
                    if disk_full(row):  # every later run would fail the same way: stop, keep what is done
                        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out))
                    if row["status"] == "ok":
                        n_ok += 1
                    else:
                        n_failed += 1
                    bar.set_postfix(done=n_ok + n_failed, failed=n_failed, refresh=False)
                    bar.update(1)
        finally:
            cluster.close()
    wall = time.perf_counter() - t0
    table = consolidate(out, specs, report=False)  # skipped files were reported at the start
    n_run = n_ok + n_failed
    summary = SweepSummary(
        name=sweep.name,
        out_dir=str(out),
        n_total=len(specs),
        n_skipped=n_skipped,
        n_run=n_run,
        n_ok=n_ok,
        n_failed=n_failed,
        wall_s=wall,
        runs_per_min=60.0 * n_run / wall if wall > 0 and n_run else 0.0,
        scheduler=address,
        workers=n_workers,
        fingerprint=sweep.fingerprint(),
        started_at=started,
        swept_keys=sweep.swept_keys,
        variants=[v for v in sweep.variant_names() if v is not None],
        seeds=list(sweep.seeds),
        base=sweep.base or "",
        code_versions=sorted(table["code_version"].dropna().unique().tolist()) if "code_version" in table else [],
    )
    info = dict(summary.__dict__)
    info["sweep"] = sweep.model_dump(mode="json")
    info["table"] = {"rows": int(len(table)), "ok": int((table["status"] == "ok").sum()) if len(table) else 0}
    write_text(out / SUMMARY_FILE, json.dumps(info, indent=2, default=str))
    return table, summary
