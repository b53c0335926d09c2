"""Golden regression: the full ``metrics.json`` of a fixed set of short runs, frozen.

Written before the layout change (issue 10) so that moving code cannot move numbers: every
run below goes through the command line exactly as a user would, and its metrics — wall-clock
keys aside — must equal the stored ones *exactly*. A change that alters behaviour on purpose
regenerates the file in a commit of its own that says why::

    .venv/bin/python tests/project/test_golden.py        # rewrites tests/golden/metrics.json
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pandas as pd
import pytest

if __name__ == "__main__":  # run as a script: the helpers folder is not on sys.path yet (pytest puts it there)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "helpers"))
from cli_runs import optnav_subprocess  # noqa: E402
from repo_paths import GOLDEN as GOLDEN_DIR  # noqa: E402

GOLDEN = GOLDEN_DIR / "metrics.json"
SWEEP_TOML = GOLDEN_DIR / "sweep.toml"

SMALL = ["field.row_length=10.0", "experiment.plots=false", "sim.progress=false"]

# name -> (scenario, overrides); each is an `optnav run` of a few seconds.
RUNS: dict[str, tuple[str, list[str]]] = {
    "reference": ("default", [*SMALL, "route.n_paths=2"]),
    # sim.ideal: the paper-* scenarios carry the field error sources (issue 11); ideal gives the numbers of before
    "paper-gps": ("paper-gps", [*SMALL, "sim.ideal=true", "route.n_paths=2", "experiment.trials=2"]),
    "paper-vision": ("paper-vision", [*SMALL, "sim.ideal=true", "perception.mode=oracle", "experiment.trials=2"]),
    "paper-hybrid": ("paper-hybrid", [*SMALL, "sim.ideal=true", "perception.mode=oracle", "route.n_paths=2", "experiment.trials=1"]),
    "tracker-comparison": ("tracker-comparison", [*SMALL, "sim.ideal=true", "route.n_paths=2", "experiment.trials=1"]),
}

# Keys that measure the machine, not the robot: dropped before comparing.
WALL_KEYS = ("wall", "solve_ms", "solve_time", "_ms_", "fps", "per_step")
SWEEP_DROP = ["scenario_digest", "wall_s", "worker", "finished_at", "code_version"]
# Provenance, not results: the commit changes with every commit, and the scenario hash with any
# new config key (their own tests: tests/project/test_shareable_outputs.py).
PROVENANCE_KEYS = ("code_version", "scenario_hash")
# Results of iterative NLP / QP solves (casadi's fatrop and ipopt, OSQP) move by up to ~2e-5 (a max
# over the run; the means in the 7th digit) with the CPU's BLAS kernels (seen between two x86-64
# machines, same wheels, 2026-12-24: NMPC only): compared to this
# relative tolerance. Every other number must be equal exactly.
SOLVER_PATHS = ("tracker-comparison.nmpc", "tracker-comparison.ltv_mpc", "tracker-comparison.goal")
SOLVER_REL_TOL = 1e-4


def _is_wall(key: str) -> bool:
    k = f"_{key}_"
    return any(w in k for w in WALL_KEYS)


def strip_wall(obj):
    """``obj`` with every wall-clock key removed and floats made JSON-comparable (nan → 'nan')."""
    if isinstance(obj, dict):
        return {k: strip_wall(v) for k, v in obj.items() if not _is_wall(str(k)) and k not in PROVENANCE_KEYS}
    if isinstance(obj, list | tuple):
        return [strip_wall(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    return obj


def produce_run(name: str, tmp: Path) -> dict:
    scenario, overrides = RUNS[name]
    out = tmp / name
    sets = [a for o in overrides for a in ("--set", o)]
    optnav_subprocess("run", scenario, "--out", str(out), *sets, check=True)
    return strip_wall(json.loads((out / "metrics.json").read_text()))


def produce_sweep(tmp: Path) -> list[dict]:
    out = tmp / "sweep"
    optnav_subprocess("sweep", str(SWEEP_TOML), "--out", str(out), "--workers", "2", check=True)
    table = pd.read_parquet(out / "results.parquet").drop(columns=SWEEP_DROP, errors="ignore")
    table = table[[c for c in table.columns if not _is_wall(c)]].sort_values("run_id")
    return strip_wall(json.loads(table.to_json(orient="records", double_precision=15)))


def produce_all(tmp: Path) -> dict:
    out = {name: produce_run(name, tmp) for name in RUNS}
    out["sweep"] = produce_sweep(tmp)
    return out


def _golden() -> dict:
    return json.loads(GOLDEN.read_text())


def _rel_tol(path: str) -> float:
    return SOLVER_REL_TOL if path.startswith(SOLVER_PATHS) else 0.0


def _first_difference(a, b, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: only in {'golden' if k in a else 'new'}"
            d = _first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return ""
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} ≠ {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return ""
    if isinstance(a, float) and isinstance(b, float) and _rel_tol(path) > 0:
        return "" if math.isclose(a, b, rel_tol=_rel_tol(path)) else f"{path}: golden {a!r} ≠ new {b!r} (rel. tol. {_rel_tol(path)})"
    return "" if a == b else f"{path}: golden {a!r} ≠ new {b!r}"


@pytest.mark.parametrize("name", list(RUNS))
def test_run_metrics_identical(name, tmp_path):
    new = json.loads(json.dumps(produce_run(name, tmp_path)))
    old = _golden()[name]
    diff = _first_difference(old, new, name)
    assert not diff, diff


def test_sweep_table_identical(tmp_path):
    new = json.loads(json.dumps(produce_sweep(tmp_path)))
    old = _golden()["sweep"]
    diff = _first_difference(old, new, "sweep")
    assert not diff, diff


def test_only_solver_results_get_a_tolerance():
    g = {"nmpc": {"e": 8.758766}, "pure_pursuit": {"e": 8.758766}}
    n = {"nmpc": {"e": 8.758765}, "pure_pursuit": {"e": 8.758765}}
    assert _first_difference(g, n, "tracker-comparison").startswith("tracker-comparison.pure_pursuit.e")
    assert _first_difference({"e": 1.0}, {"e": 1.001}, "tracker-comparison.nmpc")  # 1e-3 is a change
    assert _first_difference(g["nmpc"], n["nmpc"], "paper-gps") != ""


def test_strip_wall_keeps_robot_keys():
    m = {"wall_time_s": 1.0, "sim_time_s": 2.0, "solve_ms_median": 3.0, "lateral_error_mean_cm": 4.0}
    assert strip_wall(m) == {"sim_time_s": 2.0, "lateral_error_mean_cm": 4.0}


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        data = produce_all(Path(d))
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
