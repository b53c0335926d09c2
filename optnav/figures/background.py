"""Figures drawn beside the run: one worker process renders them while the caller simulates.

A run's figures (the per-run map, the paper's trial figures) cost about as much CPU as its
simulation, most of it matplotlib's import, the fonts' first load and the PDF and PNG writers.
Inside :func:`drawing`, :func:`draw` hands a figure job (a module-level function and its
arguments, pickled) to a worker process started when the context opens, so that process
imports matplotlib and draws the recording's map while the caller runs the trials; outside it
(or with ``enabled = False``) :func:`draw` calls the function at once, as before.

On leaving the context every job has finished: the ones the worker has not started yet are
taken back and drawn by the caller (two processes draw the last figures side by side), and a
job's exception is raised there. So a run that writes its ``metrics.json`` and manifest after
the context (:func:`optnav.experiments.run_experiment`) still leaves every figure in place
before it finishes, and a figure that fails still fails the run. The files are the same as
drawn in-process: the same functions on the same (pickled) results.
"""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Callable, Iterator

_state: dict[str, Any] = {"pool": None, "jobs": []}  # the open context's pool and its (future, fn, args, kwargs)


def _warm() -> None:
    """The worker's first job: matplotlib, its Agg and PDF writers and the figure modules, imported
    while the caller simulates."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.backends.backend_pdf  # noqa: F401
    import matplotlib.figure  # noqa: F401

    import optnav.figures.paper  # noqa: F401
    import optnav.figures.runs  # noqa: F401


@contextmanager
def drawing(enabled: bool = True) -> Iterator[None]:
    """Within, :func:`draw` sends figure jobs to one worker process (``spawn``: a fresh
    interpreter, nothing of the caller's state shared); on exit, waits for all of them (see the
    module doc). Nested, disabled or in a daemonic process (a pool's worker, which may start none): jobs
    are drawn in-process."""
    if not enabled or _state["pool"] is not None or multiprocessing.current_process().daemon:  # a pool's worker has no children
        yield
        return
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(_warm)
    _state["pool"], _state["jobs"] = pool, []
    try:
        yield
        finish()
    finally:
        _state["pool"] = None
        for fut, *_ in _state["jobs"]:
            fut.cancel()
        _state["jobs"] = []
        pool.shutdown(wait=True, cancel_futures=True)


NOT_HERE = "optnav.figures.background: the worker cannot rebuild this job"  # _run's answer; the caller draws it


def _run(payload: bytes) -> Any:
    """A job in the worker: its function and arguments unpickled here, or :data:`NOT_HERE` where they
    need a module the worker cannot import (a plug-in controller loaded from a file) — not an error."""
    try:
        fn, args, kwargs = pickle.loads(payload)
    except Exception:  # noqa: BLE001 - any failure to rebuild the job: the caller draws it instead
        return NOT_HERE
    return fn(*args, **kwargs)


def draw(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` now, or in the worker inside :func:`drawing` (then a Future; its result is
    :data:`NOT_HERE` for a job the worker could not rebuild, which :func:`finish` draws here)."""
    pool = _state["pool"]
    if pool is None:
        return fn(*args, **kwargs)
    try:
        payload = pickle.dumps((fn, args, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 - not picklable here: drawn now
        return fn(*args, **kwargs)
    fut = pool.submit(_run, payload)
    _state["jobs"].append((fut, fn, args, kwargs))
    return fut


def finish() -> None:
    """Every job of the open context finished: the not-yet-started ones (newest first) drawn here,
    then the worker's awaited, a job it could not rebuild (or all of them, if the worker died) drawn
    here; a job's own exception raised."""
    jobs: list[tuple[Future, Callable, tuple, dict]] = _state["jobs"]
    for fut, fn, args, kwargs in reversed(jobs):
        if fut.cancel():  # the worker had not started it: draw it here, beside the worker's
            fn(*args, **kwargs)
    for fut, fn, args, kwargs in jobs:
        if fut.cancelled():
            continue
        try:
            done = fut.result()
        except BrokenProcessPool:  # the worker is gone (killed): what it had not drawn is drawn here
            done = NOT_HERE
        if isinstance(done, str) and done == NOT_HERE:
            fn(*args, **kwargs)
    jobs.clear()
