"""Cheap stand-ins for a real experiment, used by the sweep tests (importable by Dask workers)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np


def toy_run(scenario, out_dir: Path) -> dict:
    """A deterministic 'experiment': a bowl over (wheelbase, row_spacing) plus seeded noise.

    Fails (raises) when ``field.row_spacing > 1.5`` so the tests see a failed run.
    Sleeps ``OPTNAV_TOY_SLEEP`` seconds (default 0) to stand in for work.
    """
    time.sleep(float(os.environ.get("OPTNAV_TOY_SLEEP", "0")))
    L = scenario.vehicle.wheelbase
    w = scenario.field.row_spacing
    if w > 1.5:
        raise ValueError(f"toy failure: row_spacing {w} > 1.5")
    noise = np.random.default_rng(scenario.seed).normal(0.0, 0.01)
    metrics = {
        "lateral_mean_cm": 100.0 * ((L - 0.7) ** 2 + (w - 1.0) ** 2) + noise,
        "rows": {"lateral_mean_cm": 50.0 * (L - 0.7) ** 2 + noise},
        "crop_contacts": int(10 * abs(L - 0.7)),
        "trials": [{"x": 1}],
        "trials_count": scenario.experiment.trials,
    }
    (out_dir / "metrics.json").write_text(json.dumps(metrics))
    return metrics


_COMPILES = {"n": 0}


def _count_compiles(event: str, duration: float, **_: object) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILES["n"] += 1


def real_run_probe(scenario, out_dir: Path) -> dict:
    """The real experiment, plus what this worker process had to load or compile for it:
    ``probe.torch_loaded`` / ``probe.jax_loaded`` (after the run) and ``probe.jax_compiles``
    (XLA compilations during this run), ``probe.pid``."""
    import sys

    from optnav.sweep.engine import run_experiment

    import jax.monitoring  # the probe itself loads JAX (not torch), to count compilations

    if not _COMPILES.get("registered"):
        jax.monitoring.register_event_duration_secs_listener(_count_compiles)
        _COMPILES["registered"] = True
    before = _COMPILES["n"]
    metrics = dict(run_experiment(scenario, out_dir))
    metrics["probe"] = {
        "torch_loaded": "torch" in sys.modules,
        "jax_loaded": "jax" in sys.modules,
        "jax_compiles": _COMPILES["n"] - before,
        "pid": os.getpid(),
    }
    return metrics


def kill_after_parts(code: str, env: dict, runs_dir: Path, at_least: int, timeout: float) -> int:
    """Run ``python -c code`` in its own process group, SIGKILL the whole group (client,
    scheduler, workers) once ``runs_dir`` holds ``at_least`` parts; returns the parts on disk."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            done = list(runs_dir.glob("*.parquet")) if runs_dir.is_dir() else []
            if len(done) >= at_least or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, f"ended before the kill: {proc.stderr.read().decode()[-2000:]}"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.stderr.close()
    return len(list(runs_dir.glob("*.parquet")))


BAD_ANTENNA_X = 0.45  # field_toy_run: fields with vehicle.antenna_x above this are the look-ahead-1.0 tail


def field_toy_run(scenario, out_dir: Path) -> dict:
    """A field-set 'experiment' (tests/sweep/test_tune_field_set.py): the look-ahead decides the error, the field
    (vehicle.antenna_x, a candidate's key) its tail. 1.0: 4 cm, but 14 cm on the fields with antenna_x >
    BAD_ANTENNA_X (best mean, bad tail); 1.5: 7 cm + antenna_x (even); 2.0: 1 cm with a plant run over
    (infeasible). Reports the field it ran on (``field_antenna_x``) so a test can see which one it was."""
    la = scenario.pure_pursuit.lookahead
    ax = scenario.vehicle.antenna_x
    if la < 1.2:
        err, plants = 4.0 + (10.0 if ax > BAD_ANTENNA_X else 0.0), 0
    elif la < 1.7:
        err, plants = 7.0 + ax, 0
    else:
        err, plants = 1.0, 1
    metrics = {"lateral_error_mean_cm": err + 1e-3 * (scenario.seed % 7), "plants_run_over": plants, "field_antenna_x": ax}
    (out_dir / "metrics.json").write_text(json.dumps(metrics))
    return metrics
