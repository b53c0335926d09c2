"""Kill a study with SIGKILL at random moments, restart it, and check that every run is in its
table exactly once and that it asked what an uninterrupted study asks.

    .venv/bin/python studies/tune_kill_resume.py [STUDY.toml] [--n-trials N] [--kills 3] [--out DIR]

Runs ``optnav tune STUDY --out DIR/killed`` in its own process group and kills the whole group
(client, scheduler, workers) with SIGKILL at a random moment of its work — once the start has
written its first run, after a further delay uniform in [0, ``--max-delay``] s — ``--kills``
times, restarting it each time; the last start runs to the end. Then the same study runs uninterrupted into
``DIR/reference``. Checks: ``(n_trials − repeats) × seeds`` rows (a candidate repeating an earlier one's parameters runs
nothing), unique run ids, each (trial, seed) once,
the parts in ``runs/`` = the rows, and (with ``parallel = 1``) the same candidates and values as
the uninterrupted study. Prints one line per kill and the verdict; exit 1 if a check fails.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from optnav.sweep.report import STUDIES_DIR
from optnav.sweep.table import RESULTS_FILE, RUNS_DIR
from optnav.sweep.study import load_tune
from optnav.sweep.optuna_study import open_study


def tune_cmd(study: Path, out: Path, n_trials: int | None, workers: int) -> list[str]:
    cmd = [sys.executable, "-m", "optnav.cli", "tune", str(study), "--out", str(out), "--workers", str(workers), "--no-progress"]
    return cmd + (["--n-trials", str(n_trials)] if n_trials else [])


def told(out: Path, cfg) -> tuple[int, int]:
    """(candidates told, candidates asked and not told) in the folder's journal."""
    if not (out / "study.journal").exists():
        return 0, 0
    trials = open_study(out, cfg, create=False).get_trials(deepcopy=False)
    return sum(t.state.is_finished() for t in trials), sum(t.state.name == "RUNNING" for t in trials)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="studies/tune_kill_resume.py", description=__doc__.splitlines()[0])
    p.add_argument("study", nargs="?", default=str(STUDIES_DIR / "tune_pure_pursuit.toml"))
    p.add_argument("--n-trials", type=int, default=None, help="override the study's n_trials")
    p.add_argument("--kills", type=int, default=3)
    p.add_argument("--max-delay", type=float, default=15.0, help="latest kill after a start's first run [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill delays")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="results/studies/tune_kill_resume")
    args = p.parse_args(argv)
    study, out = Path(args.study), Path(args.out)
    cfg, _ = load_tune(study)
    if args.n_trials:
        cfg = cfg.model_copy(update={"n_trials": args.n_trials})
    killed = out / "killed"
    rng = np.random.default_rng(args.seed)
    t_start = time.perf_counter()
    def n_parts() -> int:
        return len(list((killed / RUNS_DIR).glob("*.parquet"))) if (killed / RUNS_DIR).is_dir() else 0

    for i in range(args.kills):
        delay = float(rng.uniform(0.0, args.max_delay))
        before = n_parts()
        t0 = time.perf_counter()
        proc = subprocess.Popen(tune_cmd(study, killed, args.n_trials, args.workers), start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None and n_parts() == before:  # the start is at work once it wrote a run
            time.sleep(0.05)
        try:
            proc.wait(timeout=delay)
            print(f"start {i + 1}: finished before its kill")
            break
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        n_told, n_running = told(killed, cfg)
        print(
            f"kill {i + 1}: SIGKILL {time.perf_counter() - t0:.1f} s after its start ({delay:.1f} s after its first run): "
            f"{n_parts()} runs in runs/ ({n_parts() - before} new), {n_told} candidates told, {n_running} asked and not told"
        )
    r = subprocess.run(tune_cmd(study, killed, args.n_trials, args.workers), capture_output=True, text=True)
    print(f"restart: rc {r.returncode}: {r.stdout.splitlines()[0] if r.stdout else r.stderr[-500:]}")
    wall_killed = time.perf_counter() - t_start
    t0 = time.perf_counter()
    ref = subprocess.run(tune_cmd(study, out / "reference", args.n_trials, args.workers), capture_output=True, text=True)
    print(f"uninterrupted: rc {ref.returncode}: {ref.stdout.splitlines()[0] if ref.stdout else ref.stderr[-500:]}")
    wall_ref = time.perf_counter() - t0

    table = pd.read_parquet(killed / RESULTS_FILE)
    k = len(cfg.seeds)
    a, b = pd.read_csv(killed / "trials.csv"), pd.read_csv(out / "reference" / "trials.csv")
    repeats = int(a["repeat_of"].notna().sum())  # candidates told from an earlier one's runs: no run of their own
    checks = {
        f"rows = (n_trials - {repeats} repeats) x seeds = {(cfg.n_trials - repeats) * k}": len(table) == (cfg.n_trials - repeats) * k,
        "run ids unique": bool(table["run_id"].is_unique),
        "each (trial, seed) once": not table.duplicated(["trial", "seed"]).any(),
        "every run ok": bool((table["status"] == "ok").all()),
        "parts in runs/ = rows": len(list((killed / RUNS_DIR).glob("*.parquet"))) == len(table),
    }
    # in order of asking (a kill inside an ask leaves a gap in the trial numbers, nothing else)
    for t in (a, b):  # a repeat's earlier candidate by its place in the asking order, not its number
        t["repeat_of_asked"] = t["repeat_of"].map({n: i for i, n in enumerate(t["trial"])})
    cols = ["state", "value", *cfg.space, "repeat_of_asked", "runs"]
    checks["candidates numbered in asking order"] = bool(a["trial"].is_monotonic_increasing) and len(a) == cfg.n_trials
    if (cfg.parallel or 1) == 1:
        checks["same candidates and values as uninterrupted"] = a[cols].reset_index(drop=True).equals(b[cols].reset_index(drop=True))
    for name, ok in checks.items():
        print(f"  {'ok  ' if ok else 'FAIL'} {name}")
    print(f"wall: killed + restarted {wall_killed:.1f} s, uninterrupted {wall_ref:.1f} s")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
