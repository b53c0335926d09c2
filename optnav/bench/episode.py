"""The real work's speed: one recording and one trial of the calibrated scenarios, old and new code side by side.

For each ``--scenario`` (``paper-gps``; ``paper-vision`` and ``paper-hybrid`` with the
error-model camera; ``paper-hybrid-unet``: paper-hybrid with ``perception.mode = unet``):

* **setup**: the field build (field, route, terrain, pymunk world: one :class:`Episode`);
  the imports are timed once in a fresh interpreter (``import optnav.scenario`` and the
  experiment modules; which heavy libraries that pulled in);
* **recording** (the GPS and hybrid experiments): the recorder's episode, wall and CPU;
* **trial**: the scenario's controller on that recording (seed + 1), once per ``--backends``
  entry: ``numpy`` = the old code, every reference path (``ekf.backend = "numpy"``: the NumPy
  EKF and path projection; ``physics.backend = "python"``: the world's Python force code and
  ground sampling; the camera's colour render even for a mask perception; ``dwa.backend = "jax"``;
  ``perception.fit_backend = "numpy"``), ``numba`` = the compiled kernels of all four (with pure
  pursuit's goal compiled and the logged estimate's frame conversion deferred to the episode's end)
  and the mask-only camera; changes that need no backend switch (the DWA step's goal and obstacles
  built only on a planning tick, ``polyfit2``, one OpenCV thread, the camera's compiled row query,
  the perception's Horner steps and one-pass perturbation) run in both, so the ratio understates them; interleaved in one process under
  one load so their ratio is the speed-up. Each backend runs the trial twice: plain, for the
  real-time factor (simulated s / loop s, in CPU time — ``process_time``, one process — and
  in wall time), and instrumented, for the per-tick split (world, sensors, camera, estimator +
  path tracking, perception, the rest of the controller, logging): ``perf_counter`` timers
  around those calls (≈ 0.2 µs a call each; wall µs a tick, and the same scaled by the
  instrumented loop's CPU / wall ratio as the CPU estimate); ``estimator_us_median`` is the
  median of :meth:`GPSPathTracking.update` per tick (``…_gps_ticks`` / ``…_other_ticks``: of the
  ticks with a GPS fix and the others, the two populations it sits between). Both runs give the
  same numbers (the metrics are compared).
* **output**: writing the trial's folder (:func:`optnav.experiments.trials.write_episode`),
  without and with its figure;
* ``cold_run_s``: ``optnav run SCENARIO --set experiment.trials=1`` in a fresh process
  (``--cold``; paper-gps by default), wall.

The load average (1 min) is printed at the start and the end: on a shared machine read the
CPU-time factors, the wall ones measure the neighbours too.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

SCENARIOS = {
    "paper-gps": ("paper-gps", []),
    "paper-vision": ("paper-vision", []),
    "paper-hybrid": ("paper-hybrid", []),
    "paper-hybrid-unet": ("paper-hybrid", ["perception.mode=unet"]),
}
TARGETS = {"paper-gps": 500.0, "paper-hybrid": 150.0, "paper-hybrid-unet": 40.0}  # CPU real-time factor
TARGET_ESTIMATOR_US = 25.0
BACKENDS = ("numpy", "numba")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", action="append", choices=list(SCENARIOS), default=None,
                        help="scenario to time (repeatable; default paper-gps, paper-vision, paper-hybrid)")
    parser.add_argument("--backends", default="numpy,numba", help="ekf.backend values timed side by side (default numpy,numba)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override (all scenarios)")
    parser.add_argument("--cold", action="append", default=None, choices=list(SCENARIOS),
                        help="time a cold `optnav run S --set experiment.trials=1` (repeatable; default: paper-gps)")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold run")
    parser.add_argument("--out", default=None, metavar="FILE", help="also write the JSON result to FILE")
    parser.add_argument("--markdown", default=None, metavar="FILE",
                        help="also write the Markdown summary (stamped with commit, date, command, load) to FILE")
    parser.add_argument("--table", default=None, metavar="FILE",
                        help="print the Markdown summary of a JSON result written earlier with --out, and exit")


class _Timers:
    """Accumulated seconds per part, and each call's duration for the estimator."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.estimator: list[float] = []
        self.estimator_gps: list[bool] = []  # whether that tick's observation carried a GPS fix

    def wrap(self, cls: type, name: str, part: str, keep: bool = False):
        original = getattr(cls, name)
        perf = time.perf_counter
        total, calls, each, gps = self.total, self.calls, self.estimator, self.estimator_gps
        total.setdefault(part, 0.0)
        calls.setdefault(part, 0)

        def timed(*a, **k):
            t0 = perf()
            out = original(*a, **k)
            dt = perf() - t0
            total[part] += dt
            calls[part] += 1
            if keep:
                each.append(dt)
                gps.append(len(a) > 1 and getattr(a[1], "gps", None) is not None)
            return out

        setattr(cls, name, timed)
        return cls, name, original


def _instrumented(timers: _Timers):
    """Patch the per-tick calls with timers; returns the list to restore."""
    from optnav.experiments.episode import _EpisodeLog
    from optnav.navigators.common import Perception
    from optnav.navigators.path_tracking import GPSPathTracking
    from optnav.sim2d.sensors import SensorSuite
    from optnav.sim2d.world import World

    patches = [
        timers.wrap(World, "step", "world"),
        timers.wrap(SensorSuite, "readings", "sensors"),
        timers.wrap(GPSPathTracking, "update", "estimator", keep=True),
        timers.wrap(Perception, "__call__", "perception"),
        timers.wrap(_EpisodeLog, "tick", "logging"),
    ]
    try:
        from optnav.sim2d.camera import SyntheticCamera

        patches.append(timers.wrap(SyntheticCamera, "frame", "camera"))
    except ImportError:  # pragma: no cover - a camera class of another name
        pass
    return patches


def _restore(patches) -> None:
    for cls, name, original in reversed(patches):
        setattr(cls, name, original)


PHYSICS_BACKEND = {"numpy": "python", "numba": "numba"}  # the old / new world tick with the old / new EKF
DWA_BACKEND = {"numpy": "jax", "numba": "numba"}  # the old / new DWA (the JAX planner / the compiled one)
FIT_BACKEND = {"numpy": "numpy", "numba": "compiled"}  # the old / new mask → path fit


def _with_backend(scenario, backend: str):
    """``scenario`` on the old (``numpy``) or the new (``numba``) code: ``ekf.backend``, ``physics.backend``,
    ``dwa.backend`` and ``perception.fit_backend``."""
    return scenario.model_copy(update={"ekf": scenario.ekf.model_copy(update={"backend": backend}),
                                       "physics": scenario.physics.model_copy(update={"backend": PHYSICS_BACKEND[backend]}),
                                       "dwa": scenario.dwa.model_copy(update={"backend": DWA_BACKEND[backend]}),
                                       "perception": scenario.perception.model_copy(update={"fit_backend": FIT_BACKEND[backend]})})


def _controller(scenario, backend: str):
    """The scenario's controller; on the old code (``numpy``) with the camera's full colour render even
    for a mask perception (the mask-only camera is new code too; the masks are the same)."""
    from optnav.navigators import make_controller

    ctrl = make_controller(scenario.controller.kind, scenario)
    if backend == "numpy" and hasattr(ctrl, "needs_image"):
        ctrl.needs_image = True
    return ctrl


def _plain(scenario, seed: int, waypoints, backend: str) -> dict[str, Any]:
    """One timed episode without instrumentation: the real-time factor."""
    from optnav.experiments.episode import run_episode

    res = run_episode(scenario, controller=_controller(scenario, backend), seed=seed, waypoints=waypoints)
    sim = float(res.metrics["sim_time_s"])
    cpu, wall = res.extras["loop_cpu_s"], res.extras["loop_wall_s"]
    ticks = max(int(res.metrics["ticks"]), 1)
    return {"sim_time_s": sim, "ticks": ticks, "loop_cpu_s": cpu, "loop_wall_s": wall,
            "rtf_cpu": sim / cpu if cpu > 0 else None, "rtf_wall": sim / wall if wall > 0 else None,
            "us_per_tick_cpu": 1e6 * cpu / ticks, "setup_wall_s": res.extras["setup_wall_s"], "_result": res,
            "metrics": {k: res.metrics.get(k) for k in METRIC_KEYS}}


ESTIMATOR_KEYS = ("estimator_us_median", "estimator_us_p90", "estimator_us_median_gps_ticks", "estimator_us_median_other_ticks")
# one episode's own metrics (the paper's measure is a trial set's, made by the trial experiments)
METRIC_KEYS = ("lateral_error_mean_cm", "plants_touched", "route_completed", "stop_reason")


def _trial(scenario, seed: int, waypoints, backend: str) -> dict[str, Any]:
    """One timed, instrumented episode of the scenario's controller."""
    from optnav.experiments.episode import run_episode

    ctrl = _controller(scenario, backend)
    timers = _Timers()
    patches = _instrumented(timers)
    cls = type(ctrl)
    patches.append(timers.wrap(cls, "step", "controller_total"))
    try:
        res = run_episode(scenario, controller=ctrl, seed=seed, waypoints=waypoints)
    finally:
        _restore(patches)
    ticks = max(int(res.metrics["ticks"]), 1)
    sim = float(res.metrics["sim_time_s"])
    cpu, wall = res.extras["loop_cpu_s"], res.extras["loop_wall_s"]
    tot = dict(timers.total)
    ctrl_total = tot.pop("controller_total", 0.0)
    inner = tot.get("estimator", 0.0) + tot.get("perception", 0.0)
    split = {k: 1e6 * v / ticks for k, v in tot.items()}
    split["controller_rest"] = 1e6 * max(ctrl_total - inner, 0.0) / ticks
    split["runner_rest"] = max(1e6 * wall / ticks - sum(split.values()), 0.0)  # the loop outside the timed calls
    est = timers.estimator
    share = cpu / wall if wall > 0 else 1.0
    return {
        "split_us_per_tick_cpu_est": {k: v * share for k, v in split.items()},
        "sim_time_s": sim,
        "ticks": ticks,
        "loop_cpu_s": cpu,
        "loop_wall_s": wall,
        "rtf_cpu": sim / cpu if cpu > 0 else None,
        "rtf_wall": sim / wall if wall > 0 else None,
        "us_per_tick_cpu": 1e6 * cpu / ticks,
        "split_us_per_tick_wall": split,
        "estimator_us_median": 1e6 * statistics.median(est) if est else None,
        "estimator_us_p90": 1e6 * sorted(est)[int(0.9 * (len(est) - 1))] if est else None,
        # the two populations the median sits between: the ticks with a GPS fix (its pyproj conversion and
        # position update) and those without
        "estimator_us_median_gps_ticks": _median_us([d for d, g in zip(est, timers.estimator_gps) if g]),
        "estimator_us_median_other_ticks": _median_us([d for d, g in zip(est, timers.estimator_gps) if not g]),
        "setup_wall_s": res.extras["setup_wall_s"],
        "metrics": {k: res.metrics.get(k) for k in METRIC_KEYS},
        "_result": res,
    }


def _median_us(seconds: list[float]) -> float | None:
    return 1e6 * statistics.median(seconds) if seconds else None


def _imports() -> dict[str, Any]:
    code = ("import sys, time; t = time.perf_counter(); import optnav.scenario, optnav.experiments, optnav.navigators.gps; "
            "d = time.perf_counter() - t; import json; print(json.dumps({'import_s': d, 'heavy': sorted(m for m in "
            "('torch', 'jax', 'casadi', 'matplotlib', 'cv2', 'numba') if m in sys.modules)}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    import json

    return json.loads(out.stdout.strip().splitlines()[-1])


def _cold(name: str) -> dict[str, Any]:
    scen, extra = SCENARIOS[name]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(Path(sys.executable).with_name("optnav")), "-q", "run", scen, "--out", str(Path(tmp) / "run"), "--no-progress",
               "--set", "experiment.trials=1", *[a for s in extra for a in ("--set", s)]]
        t0 = time.perf_counter()
        c0 = os.times()
        subprocess.run(cmd, check=True, capture_output=True)
        c1 = os.times()
        return {"command": " ".join(["optnav", *cmd[1:]]), "wall_s": time.perf_counter() - t0,
                "cpu_s": (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)}


def _split(t: dict[str, Any]) -> str:
    """' (GPS ticks a / others b)' for a result that has the two medians, else ''."""
    a, b = t.get("estimator_us_median_gps_ticks"), t.get("estimator_us_median_other_ticks")
    return "" if a is None or b is None else f" ({a:.1f} / {b:.1f})"


def _rtf(rec: dict[str, Any] | None) -> str:
    return "—" if rec is None else f"{rec['rtf_cpu']:.0f}×"


def table(result: dict[str, Any]) -> str:
    """A Markdown summary of a result of :func:`run`: per scenario and backend the CPU and wall
    real-time factors, µs a tick, the estimator's median, and the per-tick split."""
    lines = []
    if result.get("code_version"):  # the stamp of a results page (tests/project/test_docs.py reads it)
        lines += [f"- commit: `{result['code_version']}`", f"- date: {result.get('date', '')}",
                  f"- machine: {result.get('machine', '')}", f"- command: `{result.get('command', '')}`"]
        lines += [f"- scenario `{n}`: hash `{r['scenario_hash']}`" for n, r in result["scenarios"].items() if r.get("scenario_hash")]
        lines.append("")
    lines += [f"load average (1 min) {result['load_avg_start']:.1f} → {result['load_avg_end']:.1f} on {result['cpu_count']} cores; "
              f"imports {result['imports']['import_s']:.2f} s (heavy modules loaded: {', '.join(result['imports']['heavy']) or 'none'})", "",
              "numpy = the old code (ekf.backend = numpy, physics.backend = python, dwa.backend = jax, perception.fit_backend = numpy, "
              "the camera's colour render for every perception; "
              "changes that need no backend switch run in both: the DWA's goal and obstacles only on a planning tick, "
              "polyfit2, one OpenCV thread, the camera's row query), numba = the compiled kernels (the EKF and the path projection in one "
              "call, pure pursuit's goal, the logged estimate converted once at the end, the DWA, the mask fit) and the mask-only camera "
              "of a mask perception; "
              "RTF = simulated s / loop s of a plain run; the split is µs a tick of an instrumented run (wall × its CPU / wall ratio)", "",
              "| scenario | backend | sim s | ticks | CPU s | RTF CPU | RTF wall | µs/tick CPU | estimator µs median (wall; GPS ticks / others) | "
              "world | sensors | camera | estimator | perception | controller rest | logging | runner rest |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in result["scenarios"].items():
        for b, t in r["trial"].items():
            sp = t.get("split_us_per_tick_cpu_est", t["split_us_per_tick_wall"])
            est = t["estimator_us_median"]
            lines.append(
                f"| {name} | {b} | {t['sim_time_s']:.1f} | {t['ticks']} | {t['loop_cpu_s']:.2f} | {t['rtf_cpu']:.0f}× | {t['rtf_wall']:.0f}× | "
                f"{t['us_per_tick_cpu']:.0f} | {'—' if est is None else f'{est:.1f}'}{_split(t)} | "
                + " | ".join(f"{sp.get(k, 0.0):.0f}" for k in ("world", "sensors", "camera", "estimator", "perception", "controller_rest",
                                                              "logging", "runner_rest"))
                + " |")
    lines += ["", "| scenario | field build s | recording RTF CPU | speed-up CPU (numpy / numba) | estimator speed-up | same metrics | "
              "output s (no figures / with figure) | target RTF CPU | met | estimator target µs | met |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in result["scenarios"].items():
        rec = r.get("recording")
        lines.append(
            f"| {name} | {r['field_build_s']:.2f} | {_rtf(rec)} | "
            f"{r.get('speedup_cpu', float('nan')):.2f} | {r.get('estimator_speedup', float('nan')):.1f} | {r.get('same_metrics_backends', '—')} | "
            f"{r['output_no_figures_s']:.2f} / {r['output_with_figure_s']:.2f} | {r.get('target_rtf_cpu', '—')} | {r.get('meets_target', '—')} | "
            f"{result.get('target_estimator_us', '—') if r.get('meets_estimator_target') is not None else '—'} | {r.get('meets_estimator_target', '—')} |")
    for c in (result.get("cold_runs") or {}).values():
        lines += ["", f"cold `{c['command']}`: {c['wall_s']:.1f} s wall, {c['cpu_s']:.1f} s CPU"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.table:
        import json

        print(table(json.loads(Path(args.table).read_text())))
        raise SystemExit(0)
    from optnav.experiments.episode import Episode
    from optnav.experiments.trials import record
    from optnav.files import check_out_file
    from optnav.scenario import load_scenario

    for path, label in ((args.out, "--out"), (args.markdown, "--markdown")):
        if path:
            check_out_file(path, label)  # before minutes of measuring: a bad name is told at once
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    for b in backends:
        if b not in BACKENDS:
            from optnav.config import ConfigError

            raise ConfigError(f"--backends: unknown backend '{b}'; valid: {', '.join(BACKENDS)}")
    names = args.scenario or ["paper-gps", "paper-vision", "paper-hybrid"]
    from datetime import datetime, timezone

    from optnav.provenance import code_version

    out: dict[str, Any] = {"code_version": code_version(), "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                           "command": " ".join(["optnav", *sys.argv[1:]]),
                           "machine": f"{platform.node()}, {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                           "load_avg_start": os.getloadavg()[0], "cpu_count": os.cpu_count(), "backends": backends,
                           "targets_rtf_cpu": TARGETS, "target_estimator_us": TARGET_ESTIMATOR_US}
    out["imports"] = _imports()
    results: dict[str, Any] = {}
    for name in names:
        scen, extra = SCENARIOS[name]
        sc = load_scenario(scen, [*extra, *args.set])
        r: dict[str, Any] = {"scenario": scen, "overrides": [*extra, *args.set]}
        from optnav.provenance import scenario_hash

        r["scenario_hash"] = scenario_hash(sc.to_json_dict())
        t0 = time.perf_counter()
        ep = Episode(sc, sc.seed, needs_camera=False)
        r["field_build_s"] = time.perf_counter() - t0
        del ep
        waypoints = None
        if sc.experiment.kind in ("gps_trials", "hybrid_trials", "tracker_comparison"):
            c0, w0 = time.process_time(), time.perf_counter()
            rec = record(sc)
            r["recording"] = {"sim_time_s": rec.metrics["sim_time_s"], "wall_s": time.perf_counter() - w0,
                              "cpu_s": time.process_time() - c0, "loop_cpu_s": rec.extras["loop_cpu_s"],
                              "rtf_cpu": rec.metrics["sim_time_s"] / max(rec.extras["loop_cpu_s"], 1e-9)}
            waypoints = rec.waypoints
        seed = sc.seed + 1
        # warm-up (not timed): JIT caches (numba, the DWA's JAX), the U-Net's first call
        from optnav.experiments.episode import run_episode

        for b in backends:
            run_episode(_with_backend(sc, b), seed=seed, waypoints=waypoints, max_time=5.0)
        trials = {}
        for b in backends:  # interleaved: plain (the real-time factor), then instrumented (the split)
            sb = _with_backend(sc, b)
            plain = _plain(sb, seed, waypoints, b)
            inst = _trial(sb, seed, waypoints, b)
            inst.pop("_result")
            plain["instrumented"] = inst
            plain["split_us_per_tick_wall"] = inst["split_us_per_tick_wall"]
            plain["split_us_per_tick_cpu_est"] = inst["split_us_per_tick_cpu_est"]
            for k in ESTIMATOR_KEYS:
                plain[k] = inst[k]
            plain["same_metrics_instrumented"] = plain["metrics"] == inst["metrics"]
            trials[b] = plain
        res = trials[backends[-1]].pop("_result")
        for b in backends[:-1]:
            trials[b].pop("_result")
        r["trial"] = trials
        if len(backends) > 1:
            a, z = trials[backends[0]], trials[backends[-1]]
            r["speedup_cpu"] = a["loop_cpu_s"] / z["loop_cpu_s"]
            r["same_metrics_backends"] = a["metrics"] == z["metrics"]
            if a["estimator_us_median"] and z["estimator_us_median"]:
                r["estimator_speedup"] = a["estimator_us_median"] / z["estimator_us_median"]
        r.update(_output_times(res))
        est_new = trials[backends[-1]]["estimator_us_median"]
        if est_new is not None:
            r["meets_estimator_target"] = bool(est_new <= TARGET_ESTIMATOR_US)
        if name in TARGETS:
            got = trials[backends[-1]]["rtf_cpu"]
            r["target_rtf_cpu"] = TARGETS[name]
            r["meets_target"] = bool(got is not None and got >= TARGETS[name])
        results[name] = r
        out["scenarios"] = results
        _write(args.out, out)  # after each scenario: a long run keeps what it measured
    out["scenarios"] = results
    cold = [] if args.no_cold else (args.cold or ["paper-gps"])
    out["cold_runs"] = {c: _cold(c) for c in cold}
    out["load_avg_end"] = os.getloadavg()[0]
    _write(args.out, out)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text("# `optnav bench episode`\n\nGenerated by the command below; do not edit.\n\n" + table(out) + "\n")
    return out


def _output_times(res) -> dict[str, float]:
    """Wall time [s] to write one trial's outputs without and with its figures."""
    from optnav.experiments.trials import write_episode

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, plots in (("output_no_figures_s", False), ("output_with_figure_s", True)):
            res.scenario = res.scenario.model_copy(update={"experiment": res.scenario.experiment.model_copy(update={"plots": plots})})
            t0 = time.perf_counter()
            write_episode(res, Path(tmp) / key)
            out[key] = time.perf_counter() - t0
    return out


def _write(path: str | None, out: dict[str, Any]) -> None:
    if not path:
        return
    import json

    from optnav.files import jsonable

    out = {**out, "load_avg_end": out.get("load_avg_end", os.getloadavg()[0])}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(jsonable(out), indent=1, sort_keys=True) + "\n")
