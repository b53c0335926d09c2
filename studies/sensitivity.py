"""Global sensitivity analysis: Sobol indices of GPS rows, GPS turns and vision
over the prior ranges of the field's unknowns.

    .venv/bin/python studies/sensitivity.py [--config studies/sensitivity.toml] [--out DIR] [--n N]
        [--experiments gps vision] [--workers 2] [--report docs/results/sensitivity.md]

The unknowns and their ranges come from ``studies/priors.toml`` (one table per dotted scenario
key: ``low``/``high`` or ``values``, ``source``; :mod:`optnav.sweep.priors`) when that file exists,
else from the ``[priors]`` table of the config. Each experiment names the unknowns it varies, the
metrics it reports (one Sobol analysis per metric) and what counts as a completed run.

Design: Saltelli's extension of a scrambled Sobol' sequence (``SALib.sample.sobol``, N base points,
first and total order: N (D + 2) runs); a discrete unknown (declination ∈ {0, −5.4°}) is drawn as
U(0, 1) and binned. Every run has the same seed (common random numbers: the points differ only by
the unknowns). The runs go through the sweep engine (Dask), one variant per design point.

Analysis: SALib's estimators (``SALib.analyze.sobol.first_order`` / ``total_order``: Saltelli
2010, Jansen) with bootstrap 95 % half-widths. Runs that did not complete are reported and not
averaged in: the design comes in blocks of D + 2 runs per base point (A, the D mixes AB_i, B);
unknown i's indices use the base points whose A, B and AB_i all completed, so an incomplete run
leaves only the indices it enters.

Writes ``DIR/<experiment>/`` (the sweep), ``DIR/<experiment>_sobol.csv`` and, with ``--report``,
a Markdown file stamped with commit, scenario hash, date and machine.
"""

import argparse
import math
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import Field, field_validator

from optnav.config import ConfigError, Section, load_toml, validate
from optnav.sweep.design import SweepConfig, flatten_keys
from optnav.sweep.priors import Prior, check_against, load_priors_and_set, parse_priors
from optnav.sweep.report import markdown
from optnav.sweep.table import METRIC_PREFIX

HERE = Path(__file__).resolve().parent


class Completed(Section):
    metric: str = Field("trials_completed", min_length=1)
    min: float = 1.0


class SAExperiment(Section):
    base: str = Field(..., min_length=1, description="scenario the unknowns are varied around")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key → value in every run")
    unknowns: list[str] = Field(..., min_length=2, description="prior keys this experiment varies")
    outputs: dict[str, str] = Field(..., min_length=1, description="output name → metric")
    completed: Completed = Field(default_factory=Completed)

    @field_validator("set", mode="before")
    @classmethod
    def _flat(cls, v: Any) -> Any:
        return flatten_keys(v) if isinstance(v, dict) else v


class Sensitivity(Section):
    priors_file: str = Field("priors.toml", description="priors file (relative to this config); used when it exists")
    priors: dict[str, Any] = Field(default_factory=dict, description="the study's own copy of the priors")
    n: int = Field(8, ge=2, le=4096, description="Saltelli base sample size N (a power of 2)")
    sample_seed: int = Field(0, ge=0, description="scramble seed of the Sobol' sequence")
    run_seed: int = Field(0, ge=0, description="the scenario seed of every run (common random numbers)")
    resamples: int = Field(1000, ge=100, le=100_000, description="bootstrap resamples for the intervals")
    experiments: dict[str, SAExperiment] = Field(..., min_length=1)

    @field_validator("n")
    @classmethod
    def _pow2(cls, v: int) -> int:
        if v & (v - 1):
            raise ValueError(f"n must be a power of 2 (Sobol' sequence balance), got {v}")
        return v


def load_config(path: Path) -> tuple[Sensitivity, dict[str, Prior], str]:
    """The study config, its priors and where they came from (the priors file, or the config's copy)."""
    cfg = validate(Sensitivity, load_toml(path, what="sensitivity config"), prefix="")
    pf = (path.parent / cfg.priors_file) if cfg.priors_file else None
    if pf is not None and pf.is_file():
        # the calibration's file: its [set] (the paper's fixed look-ahead, the linear actuator, …)
        # holds in every run, under each experiment's own set
        priors, shared = load_priors_and_set(pf)
        # the page names the file as the repository does, not this checkout's absolute path
        src = str(pf.resolve().relative_to(HERE.parent)) if pf.resolve().is_relative_to(HERE.parent) else str(pf)
        cfg = cfg.model_copy(update={"experiments": {
            n: e.model_copy(update={"set": {**shared, **e.set}}) for n, e in cfg.experiments.items()}})
    elif cfg.priors:
        priors, src = parse_priors(cfg.priors, where=f"{path} [priors]"), f"{path} [priors]"
    else:
        raise ConfigError(f"{path}: no priors ('{cfg.priors_file}' does not exist and [priors] is empty)")
    for name, e in cfg.experiments.items():
        missing = [u for u in e.unknowns if u not in priors]
        if missing:
            raise ConfigError(f"experiment '{name}': unknown '{missing[0]}' has no prior in {src}")
    return cfg, priors, src


def problem(priors: dict[str, Prior], unknowns: list[str]) -> dict[str, Any]:
    """The SALib problem over ``unknowns``."""
    return {"num_vars": len(unknowns), "names": list(unknowns), "bounds": [priors[u].bounds() for u in unknowns]}


def design(priors: dict[str, Prior], unknowns: list[str], n: int, seed: int) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """The Saltelli sample (N (D + 2) rows, SALib coordinates) and each row's scenario overrides."""
    from SALib.sample import sobol as sobol_sample

    X = sobol_sample.sample(problem(priors, unknowns), n, calc_second_order=False, scramble=True, seed=seed)
    cols = {u: priors[u].from_bounds(X[:, j]) for j, u in enumerate(unknowns)}
    points = []
    for i in range(len(X)):
        over: dict[str, Any] = {}
        for u in unknowns:
            over.update(priors[u].overrides(u, cols[u][i]))
        points.append(over)
    return X, points


def point_name(i: int) -> str:
    return f"p{i:05d}"


def study_sweep(cfg: Sensitivity, name: str, exp: SAExperiment, points: list[dict[str, Any]]) -> SweepConfig:
    return SweepConfig.model_validate({
        "name": f"sensitivity_{name}", "base": exp.base, "seeds": [cfg.run_seed],
        "set": {"sim.progress": False, **exp.set}, "variants": {point_name(i): p for i, p in enumerate(points)},
    })


def outputs(table: pd.DataFrame, exp: SAExperiment, n_points: int) -> tuple[pd.DataFrame, np.ndarray]:
    """Per design point (in design order): each output metric, and whether the run completed."""
    by = table.set_index("variant").reindex([point_name(i) for i in range(n_points)])
    col = METRIC_PREFIX + exp.completed.metric
    done = (by["status"] == "ok") & (pd.to_numeric(by[col], errors="coerce") >= exp.completed.min) if col in by else pd.Series(False, index=by.index)
    Y = pd.DataFrame({o: pd.to_numeric(by[METRIC_PREFIX + m], errors="coerce") if METRIC_PREFIX + m in by else np.nan
                      for o, m in exp.outputs.items()}, index=by.index)
    return Y, done.to_numpy(bool)


def split_blocks(y: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SALib's Saltelli layout (blocks of D + 2 runs: A, the D mixes AB_i, B) → (A (N,), AB (N, D), B (N,))."""
    Y = np.asarray(y).reshape(-1, d + 2)
    return Y[:, 0], Y[:, 1:-1], Y[:, -1]


def sobol_indices(prob: dict[str, Any], y: np.ndarray, valid: np.ndarray, resamples: int, seed: int) -> pd.DataFrame:
    """First- and total-order indices (SALib's estimators, ``SALib.analyze.sobol.first_order`` /
    ``total_order``: Saltelli 2010, Jansen) with 95 % bootstrap half-widths as SALib computes them
    (1.96 × the std over resampled base points). Unknown i uses the base points whose A, B and AB_i
    runs all completed (``blocks`` in the table): an incomplete run drops out of the indices it
    enters, not the whole Saltelli block."""
    from scipy.stats import norm
    from SALib.analyze.sobol import first_order, total_order

    d = prob["num_vars"]
    A, AB, B = split_blocks(y, d)
    vA, vAB, vB = split_blocks(valid, d)
    rng = np.random.default_rng(seed)
    z = float(norm.ppf(0.975))
    rows = []
    for i, name in enumerate(prob["names"]):
        k = np.nonzero(vA & vB & vAB[:, i])[0]
        row = {"unknown": name, "S1": math.nan, "S1 ±95%": math.nan, "ST": math.nan, "ST ±95%": math.nan, "blocks": int(k.size)}
        if k.size >= 2:
            a, ab, b = A[k], AB[k, i], B[k]
            r = rng.integers(k.size, size=(k.size, resamples))
            row.update({"S1": float(first_order(a, ab, b)), "S1 ±95%": z * float(first_order(a[r], ab[r], b[r]).std(ddof=1)),
                        "ST": float(total_order(a, ab, b)), "ST ±95%": z * float(total_order(a[r], ab[r], b[r]).std(ddof=1))})
        rows.append(row)
    return pd.DataFrame(rows)


def prior_table(priors: dict[str, Prior], keys: list[str]) -> pd.DataFrame:
    rows = []
    for k in keys:
        p = priors[k]
        rng = " / ".join(map(str, p.values)) if p.discrete else f"{p.low:g} – {p.high:g}"
        rows.append({"unknown": k + (f" (+ {', '.join(p.also)})" if p.also else ""), "range": rng, "source": p.source})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="studies/sensitivity.py", description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(HERE / "sensitivity.toml"))
    p.add_argument("--out", default="results/studies/sensitivity")
    p.add_argument("--experiments", nargs="*", default=None)
    p.add_argument("--n", type=int, default=None, help="Saltelli base sample size (power of 2)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scheduler", default=None)
    p.add_argument("--report", default=None, help="stamped Markdown report (e.g. docs/results/sensitivity.md)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        cfg, priors, src = load_config(Path(args.config))
        if args.n is not None:
            cfg = validate(Sensitivity, {**cfg.model_dump(), "n": args.n}, prefix="--n ")
        names = args.experiments or list(cfg.experiments)
        bad = [n for n in names if n not in cfg.experiments]
        if bad:
            raise ConfigError(f"--experiments: unknown '{bad[0]}' (known: {', '.join(cfg.experiments)})")
        if args.report:
            from optnav.files import check_out_file

            check_out_file(args.report, "--report")
        for name in names:  # every prior end builds a valid scenario before anything runs
            e = cfg.experiments[name]
            check_against({u: priors[u] for u in e.unknowns}, e.base, e.set)
        from optnav.sweep.engine import run_sweep
        from optnav.sweep.stamp import scenario_stamp

        started, t0 = datetime.now(timezone.utc), time.perf_counter()
        blocks, hashes = [], {}
        for name in names:
            e = cfg.experiments[name]
            X, points = design(priors, e.unknowns, cfg.n, cfg.sample_seed)
            t1 = time.perf_counter()
            table, summary = run_sweep(study_sweep(cfg, name, e, points), out / name, scheduler=args.scheduler,
                                       workers=args.workers, progress=not args.no_progress)
            wall = time.perf_counter() - t1
            print(f"{name}: {summary.line()} ({wall / 60:.1f} min)")
            Y, done = outputs(table, e, len(points))
            prob = problem(priors, e.unknowns)
            work = pd.to_numeric(table["wall_s"], errors="coerce").sum() / 60
            lines = [f"## {name} (base `{e.base}`; {len(points)} runs = N {cfg.n} × (D {prob['num_vars']} + 2); "
                     f"{work:.1f} worker-min over all invocations, this one {wall / 60:.1f} min)", ""]
            n_inc = int((~done).sum())
            if n_inc:
                bad = np.nonzero(~done)[0]
                lines += [f"Runs that did not complete: {n_inc} of {len(points)}, not averaged in: "
                          + ", ".join(point_name(i) for i in bad) + f" (their values: `{out / f'{name}_outputs.csv'}`).", ""]
            else:
                lines += [f"All {len(points)} runs completed.", ""]
            frames = []
            for o, metric in e.outputs.items():
                y = Y[o].to_numpy(float)
                valid = done & np.isfinite(y)
                df = sobol_indices(prob, np.where(valid, y, 0.0), valid, cfg.resamples, cfg.sample_seed)
                ok = y[valid]
                lines += [f"### {o} (`{metric}`): mean {np.mean(ok):.2f} cm, 5–95 % {np.percentile(ok, 5):.2f} – {np.percentile(ok, 95):.2f} cm "
                          f"over {valid.sum()} completed runs; `blocks`: base points (of {cfg.n}) whose A, B and AB_i runs completed",
                          "", markdown(df, floatfmt=".2f"), ""]
                frames.append(df.assign(experiment=name, output=o, metric=metric))
            # completion itself is an outcome every run has (0/1): which unknowns decide whether a run completes
            ran = (table.set_index("variant").reindex([point_name(i) for i in range(len(points))])["status"] == "ok").to_numpy(bool)
            df = sobol_indices(prob, done.astype(float), ran, cfg.resamples, cfg.sample_seed)
            lines += [f"### completed (1 if `{e.completed.metric}` ≥ {e.completed.min:g}, else 0): {done.mean():.0%} of {len(points)} runs", "",
                      markdown(df, floatfmt=".2f"), ""]
            frames.append(df.assign(experiment=name, output="completed", metric=e.completed.metric))
            pd.concat(frames).to_csv(out / f"{name}_sobol.csv", index=False)
            pd.concat([Y.assign(completed=done), pd.DataFrame(points, index=Y.index)[e.unknowns]], axis=1).to_csv(out / f"{name}_outputs.csv")
            blocks.append("\n".join(lines))
            print("\n".join(lines))
            hashes[name] = scenario_stamp(e.base, e.set)
        if args.report:
            from optnav.files import write_text
            from optnav.sweep.stamp import stamp_lines

            used = sorted({u for n in names for u in cfg.experiments[n].unknowns}, key=list(priors).index)
            head = ["# Global sensitivity: Sobol indices over the prior ranges (studies/sensitivity.py)", "",
                    f"`{' '.join(['.venv/bin/python', 'studies/sensitivity.py', *(argv if argv is not None else sys.argv[1:])])}`", "",
                    stamp_lines(hashes, started, time.perf_counter() - t0), f"- priors: `{src}`", "",
                    "S1: first-order index (share of the output's variance the unknown explains alone); ST: total order "
                    "(alone and with others). Intervals: SALib's bootstrap 95 %. A small N gives wide intervals: read the "
                    "ranking, not the digits. Each experiment's `set` (reduced field where it says so) is in studies/sensitivity.toml.", "",
                    "## Prior ranges", "", markdown(prior_table(priors, used)), ""]
            write_text(Path(args.report), "\n".join(head + blocks) + "\n")
            print(f"report: {args.report}")
    except ConfigError as exc:
        print(f"sensitivity: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
