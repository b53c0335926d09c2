"""Error budget: how many cm of each outcome each field error source explains.

    .venv/bin/python studies/error_budget.py [--out DIR] [--experiments paper-gps ...] [--workers N] [--seeds N]
        [--report docs/results/error_budget.md]

For each experiment of ``error_budget.toml`` the players — factor groups (recording, GNSS,
heading, actuation, terrain, perception) — are switched on and off over the ideal field
(``sim.ideal = true``). A group "on" takes its keys' values from the calibrated scenario
(``base``), "off" from ``sim.ideal`` (or the group's ``off`` table for keys ``sim.ideal`` does not
touch, e.g. ``navigation.recorder``). Every coalition is one variant of one sweep (the sweep
engine, Dask), all with the same seeds: common random numbers, so two cells of one seed differ
only by their sources.

**One outcome per game.** The measure is not a player: each experiment declares its outcomes as
measure × place (the paper's measure — logged GPS antenna track against the recorded path / the
ideal centre line — and the truth measure — true rear-axle track against the route; rows and
turns), and every (measure, place) is a game of its own whose every coalition reads that one
metric. The value of a coalition S in seed k, v_k(S), is that metric of the run; the Shapley
value of group i, φ_i = Σ_{S ⊆ N∖{i}} |S|! (n − |S| − 1)! / n! · (v(S ∪ {i}) − v(S)), splits
v(N) − v(∅) (calibrated − ideal) among the groups exactly (Shapley 1953). With
``permutations = K`` only the coalitions along K random orderings are run (Castro et al. 2009).

**Seeds and intervals.** v(S) is the mean of the game's metric over the cell's completed runs,
φ the Shapley value of those means, and its 95 % interval the jackknife over seeds with Student-t
quantiles (with every run complete: the t interval of the per-seed φ, which the common random
numbers make whole games).

**Runs that did not complete are reported, not averaged in.** A run completes when the
experiment's ``completed`` metric reaches its threshold (GPS/hybrid: the trial completed the route,
``trials_completed``: driven to its end, neither stopped nor stuck; vision: the camera lost the path
with <= 2 m of row left) and its status is ok. A run that did not complete is NaN in its cell (the cell's mean
is over the others) and listed in ``DIR/<experiment>_incomplete.csv`` and in the report.
Completion is not ``route_covered`` (≥ 98 % of the route within 0.4 m): that is a threshold on
the very error the budget splits, so dropping the runs it fails would select on the outcome and
bias the noisier cells' means down. The report counts those runs beside (averaged in).

Writes per experiment ``DIR/<experiment>/`` (the sweep), ``DIR/<experiment>_budget.{csv,md}``
(one block per game), ``DIR/<experiment>_budget.{pdf,png}`` (a panel per game: φ with its interval)
and ``DIR/<experiment>_incomplete.csv``; with ``--report`` a Markdown file
stamped with commit, scenario hash, date and machine.
"""

import argparse
import itertools
import math
import sys
import time
import tomllib
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from pydantic import Field, ValidationError, field_validator

from optnav.config import ConfigError, Section
from optnav.scenario import IDEAL, load_scenario
from optnav.sweep.design import SweepConfig, flatten_keys
from optnav.sweep.engine import run_sweep
from optnav.sweep.report import markdown
from optnav.sweep.table import METRIC_PREFIX

HERE = Path(__file__).resolve().parent
RESERVED = ("measure",)  # names a group may not take: the measure is an outcome, never a player


class Group(Section):
    """One factor group (player): dotted scenario keys switched together."""

    keys: list[str] = Field(default_factory=list, description="dotted keys; 'on' = the calibrated scenario's values")
    off: dict[str, Any] = Field(default_factory=dict, description="'off' values of keys sim.ideal does not set")


class Completed(Section):
    """When a run counts as completed: ``metric`` ≥ ``min``."""

    metric: str = Field("trials_completed", min_length=1)
    min: float = 1.0


class Experiment(Section):
    base: str = Field(..., min_length=1, description="the calibrated scenario (built-in name)")
    paper: dict[str, float] = Field(default_factory=dict, description="the paper's number per place [cm] (where it gives one)")
    measures: dict[str, dict[str, str]] = Field(..., min_length=1, description="measure → place → metric (one game each)")
    groups: list[str] = Field(..., min_length=1)
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key -> value in every cell")
    completed: Completed = Field(default_factory=Completed)

    @field_validator("groups")
    @classmethod
    def _no_measure_player(cls, v: list[str]) -> list[str]:
        bad = [g for g in v if g in RESERVED]
        if bad:
            raise ValueError(f"'{bad[0]}' cannot be a player: the measure is an outcome (give it under measures), not a group")
        if len(set(v)) != len(v):
            raise ValueError("a group is listed twice")
        return v


class Budget(Section):
    seeds: int = Field(4, ge=1, le=64)
    permutations: int = Field(0, ge=0, description="0: every coalition (exact); K: K sampled orderings")
    permutation_seed: int = 0
    groups: dict[str, Group]
    experiments: dict[str, Experiment]

    @field_validator("groups")
    @classmethod
    def _reserved(cls, v: dict[str, Group]) -> dict[str, Group]:
        bad = [g for g in v if g in RESERVED]
        if bad:
            raise ValueError(f"'{bad[0]}' cannot be a group: the measure is an outcome, not a player")
        return v


class Game(NamedTuple):
    """One cooperative game: one experiment, one measure, one place — one metric for every coalition."""

    experiment: str
    measure: str
    place: str
    metric: str


def games(name: str, exp: Experiment) -> list[Game]:
    """The experiment's games, one per (measure, place)."""
    return [Game(name, m, place, metric) for m, places in exp.measures.items() for place, metric in places.items()]


def load_budget(path: Path) -> Budget:
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: {exc}") from None
    for e in raw.get("experiments", {}).values():
        if isinstance(e.get("set"), dict):
            e["set"] = flatten_keys(e["set"])
    for g in raw.get("groups", {}).values():
        if isinstance(g.get("off"), dict):
            g["off"] = flatten_keys(g["off"])
    try:
        cfg = Budget.model_validate(raw)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise ConfigError(f"{path}: key '{'.'.join(map(str, e['loc']))}': {e['msg']}") from None
    for name, e in cfg.experiments.items():
        unknown = [g for g in e.groups if g not in cfg.groups]
        if unknown:
            raise ConfigError(f"experiment '{name}': unknown group '{unknown[0]}' (groups: {', '.join(cfg.groups)})")
    return cfg


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj.model_dump() if hasattr(obj, "model_dump") else obj


def _ideal_value(dotted: str) -> Any:
    node: Any = IDEAL
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def group_overrides(cfg: Budget, exp: Experiment) -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """Group name → (on, off) dotted overrides: on = the calibrated scenario's values."""
    cal = load_scenario(exp.base)
    out = {}
    for g in exp.groups:
        grp = cfg.groups[g]
        on = {k: _get(cal, k) for k in grp.keys}
        off = {}
        for k in grp.keys:
            v = grp.off[k] if k in grp.off else _ideal_value(k)
            if v is None:
                raise ConfigError(f"group '{g}': key '{k}' has no 'off' value (sim.ideal does not set it): give it in [groups.{g}.off]")
            off[k] = v
        out[g] = (on, off)
    return out


def coalitions(groups: list[str], permutations: int, seed: int) -> tuple[list[frozenset], list[list[str]]]:
    """The coalitions to run: all 2^n (exact), or the prefixes of ``permutations`` random orderings."""
    if not permutations:
        return [frozenset(c) for r in range(len(groups) + 1) for c in itertools.combinations(groups, r)], []
    rng = np.random.default_rng(seed)
    orders = [list(np.array(groups)[rng.permutation(len(groups))]) for _ in range(permutations)]
    need = {frozenset(o[:k]) for o in orders for k in range(len(groups) + 1)}
    return sorted(need, key=lambda s: (len(s), sorted(s))), orders


def shapley(value: dict[frozenset, float], groups: list[str], orders: list[list[str]] | None = None) -> dict[str, float]:
    """φ_i over ``groups`` from ``value`` (coalition → v): exact, or the mean marginal contribution along ``orders``."""
    n = len(groups)
    if orders:
        phi = dict.fromkeys(groups, 0.0)
        for o in orders:
            for k, g in enumerate(o):
                phi[g] += (value[frozenset(o[: k + 1])] - value[frozenset(o[:k])]) / len(orders)
        return phi
    phi = {}
    for g in groups:
        rest = [h for h in groups if h != g]
        phi[g] = sum(
            math.factorial(len(s)) * math.factorial(n - len(s) - 1) / math.factorial(n) * (value[frozenset(s) | {g}] - value[frozenset(s)])
            for r in range(n) for s in itertools.combinations(rest, r)
        )
    return phi


def variant_name(c: frozenset) -> str:
    return "+".join(sorted(c)) or "ideal"


def budget_sweep(cfg: Budget, name: str, exp: Experiment) -> tuple[SweepConfig, list[frozenset], list[list[str]], list[str]]:
    """The experiment's sweep (one variant per coalition) and what Shapley needs."""
    over = group_overrides(cfg, exp)
    groups = list(exp.groups)
    cs, orders = coalitions(groups, cfg.permutations, cfg.permutation_seed)
    variants = {}
    for c in cs:
        v: dict[str, Any] = {"sim.ideal": True}
        for g in groups:
            v.update(over[g][0] if g in c else over[g][1])
        variants[variant_name(c)] = v
    sweep = SweepConfig.model_validate({
        "name": f"error_budget_{name}", "base": exp.base, "seeds": cfg.seeds,
        "set": {"sim.progress": False, **exp.set}, "variants": variants,
    })
    return sweep, cs, orders, groups


def completed_mask(table: pd.DataFrame, exp: Experiment) -> pd.Series:
    """Runs that count: status ok and the experiment's completion metric at its threshold."""
    col = METRIC_PREFIX + exp.completed.metric
    got = pd.to_numeric(table[col], errors="coerce") if col in table else pd.Series(np.nan, index=table.index)
    return (table["status"] == "ok") & (got >= exp.completed.min)


def incomplete_runs(table: pd.DataFrame, exp: Experiment) -> pd.DataFrame:
    """The runs that did not complete (reported, never averaged in)."""
    col = METRIC_PREFIX + exp.completed.metric
    bad = table[~completed_mask(table, exp)]
    out = pd.DataFrame({"variant": bad["variant"], "seed": bad["seed"], "status": bad["status"],
                        exp.completed.metric: bad[col] if col in bad else np.nan, "error": bad.get("error")})
    return out.sort_values(["variant", "seed"]).reset_index(drop=True)


def seed_values(table: pd.DataFrame, exp: Experiment, game: Game, cs: list[frozenset]) -> pd.DataFrame:
    """v_k(S): the game's one metric per seed (rows) and coalition (columns); NaN where the run did not complete."""
    ok = table[completed_mask(table, exp)]
    col = METRIC_PREFIX + game.metric
    vals = pd.to_numeric(ok[col], errors="coerce") if col in ok else pd.Series(np.nan, index=ok.index)
    wide = pd.DataFrame({"seed": ok["seed"], "variant": ok["variant"], "v": vals}).pivot_table(index="seed", columns="variant", values="v", aggfunc="first")
    seeds = sorted(pd.unique(table["seed"]))
    return wide.reindex(index=seeds, columns=[variant_name(c) for c in cs])


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t interval of ``x`` (NaN bounds with fewer than 2 values)."""
    from scipy.stats import t

    x = np.asarray(x, float)
    m = float(np.mean(x)) if x.size else math.nan
    if x.size < 2:
        return m, math.nan, math.nan
    h = float(t.ppf(0.5 + level / 2, x.size - 1) * np.std(x, ddof=1) / math.sqrt(x.size))
    return m, m - h, m + h


def jackknife_interval(stat, seeds: list, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval (n − 1 df) from the jackknife over seeds of ``stat(seeds) -> float``
    around ``stat`` of all of them; with every run complete and ``stat`` a mean over seeds it is
    the ordinary t interval of the per-seed values. NaN bounds with < 2 seeds or an undefined replicate."""
    from scipy.stats import t

    n = len(seeds)
    full = stat(seeds)
    if n < 2:
        return math.nan, math.nan
    reps = np.array([stat([k for k in seeds if k != j]) for j in seeds], float)
    if not np.isfinite(reps).all():
        return math.nan, math.nan
    se = math.sqrt((n - 1) / n * float(np.sum((reps - reps.mean()) ** 2)))
    h = float(t.ppf(0.5 + level / 2, n - 1)) * se
    return full - h, full + h


def solve_game(values: pd.DataFrame, groups: list[str], cs: list[frozenset], orders: list[list[str]]) -> pd.DataFrame:
    """One game's table: the ideal value, each group's φ with its 95 % interval, added-alone /
    removed-alone effects, and the calibrated value. v(S) is the mean of the game's metric over the
    cell's completed runs (``n runs``; an incomplete run is NaN in ``values`` and not averaged in);
    φ = Shapley of those means; the interval: jackknife over seeds (:func:`jackknife_interval`)."""
    seeds = list(values.index)
    names = [variant_name(c) for c in cs]

    def value(ks: list) -> dict[frozenset, float]:
        m = values.loc[ks, names].mean(skipna=True)
        return {c: float(m[variant_name(c)]) for c in cs}

    v = value(seeds)
    phi = shapley(v, groups, orders) if all(np.isfinite(list(v.values()))) else dict.fromkeys(groups, math.nan)
    n_v = values.notna().sum()
    full, empty = frozenset(groups), frozenset()
    rows = [{"row": "ideal field", "value [cm]": v[empty], "n runs": int(n_v[variant_name(empty)])}]
    for g in groups:
        lo, hi = jackknife_interval(lambda ks, g=g: shapley(value(ks), groups, orders)[g], seeds)
        alone, rest = frozenset({g}), full - {g}
        rows.append({"row": g, "Shapley [cm]": phi[g], "95% lo": lo, "95% hi": hi,
                     "added alone [cm]": v.get(alone, math.nan) - v[empty], "removed alone [cm]": v[full] - v.get(rest, math.nan)})
    rows.append({"row": "calibrated field", "value [cm]": v[full], "n runs": int(n_v[variant_name(full)])})
    return pd.DataFrame(rows)


def budget_tables(table: pd.DataFrame, name: str, exp: Experiment, cs: list[frozenset], orders: list[list[str]]) -> dict[Game, pd.DataFrame]:
    return {g: solve_game(seed_values(table, exp, g, cs), list(exp.groups), cs, orders) for g in games(name, exp)}


def inaccurate_runs(table: pd.DataFrame, exp: Experiment) -> int:
    """Counted runs whose trial missed ``route_covered`` (the accuracy threshold), where completion is another metric."""
    col = METRIC_PREFIX + "trials_covered"
    if exp.completed.metric == "trials_covered" or col not in table:
        return 0
    return int((completed_mask(table, exp) & (pd.to_numeric(table[col], errors="coerce") < 1)).sum())


def report_block(name: str, exp: Experiment, tables: dict[Game, pd.DataFrame], incomplete: pd.DataFrame, n_runs: int,
                 work_min: float = math.nan, inaccurate: int = 0) -> str:
    out = [f"## {name} (base `{exp.base}`; {n_runs} runs, {work_min:.1f} worker-min)", ""]
    if len(incomplete):
        shown = ", ".join(f"{r.variant} seed {r.seed}" for r in incomplete.itertuples())
        out += [f"Runs that did not complete ({len(incomplete)} of {n_runs}; not averaged in): {shown}.", ""]
    else:
        out += [f"All {n_runs} runs completed.", ""]
    if inaccurate:
        out += [f"{inaccurate} of the counted runs completed the route with < 98 % of it within 0.4 m (`route_covered` "
                "false). They are averaged in: that threshold is on the error being split, so dropping them would select on the outcome.", ""]
    for g, df in tables.items():
        paper = exp.paper.get(g.place)
        head = f"### {g.measure} measure, {g.place} (`{g.metric}`)" + (f" — paper {paper} cm" if paper is not None and g.measure == "paper" else "")
        out += [head, "", markdown(df), ""]
    out += ["v(S): the mean over the cell's completed runs; φ: Shapley of those means; 95 % intervals: jackknife over seeds, "
            "Student-t. Where a cell lost runs, its mean is over fewer seeds (the common-random-number pairing is partial there).", ""]
    return "\n".join(out)


def plot_games(name: str, tables: dict[Game, pd.DataFrame], stem: Path) -> list[Path]:
    """One panel per game: each group's φ [cm] as a bar with its 95 % interval (where defined),
    the ideal and calibrated values in the panel's title."""
    from optnav.figures.style import label, new_figure, paper_style, save

    with paper_style():
        fig, axes = new_figure("page", aspect=0.3 * max(1, math.ceil(len(tables) / 2)), ncols=min(len(tables), 2),
                               nrows=math.ceil(len(tables) / 2))
        axes = np.atleast_1d(axes).ravel()
        for ax, (g, df) in zip(axes, tables.items()):
            rows = df[df["Shapley [cm]"].notna()]
            phi = rows["Shapley [cm]"].to_numpy(float)
            err = np.vstack([phi - rows["95% lo"].to_numpy(float), rows["95% hi"].to_numpy(float) - phi])
            ax.barh(rows["row"], phi, xerr=np.where(np.isfinite(err), err, 0.0), color="0.5", edgecolor="k", linewidth=0.3)
            ax.axvline(0.0, color="k", lw=0.5)
            d = df.set_index("row")
            ax.set_title(f"{g.measure}, {g.place}: ideal {d.loc['ideal field', 'value [cm]']:.2f} → calibrated "
                         f"{d.loc['calibrated field', 'value [cm]']:.2f} cm", fontsize="small")
            ax.set_xlabel(label("Shapley value", "cm"))
        for ax in axes[len(tables):]:
            ax.set_visible(False)
        fig.suptitle(name)
        return save(fig, stem)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="studies/error_budget.py", description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(HERE / "error_budget.toml"))
    p.add_argument("--out", default="results/studies/error_budget")
    p.add_argument("--experiments", nargs="*", default=None, help="a subset of the config's experiments")
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--permutations", type=int, default=None, help="sampled orderings instead of every coalition")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scheduler", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override for every experiment's cells (e.g. a reduced field: --set field.n_plots=1); the report says so")
    p.add_argument("--report", default=None, help="write the stamped Markdown report here (e.g. docs/results/error_budget.md)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        cfg = load_budget(Path(args.config))
        upd = {k: v for k, v in (("seeds", args.seeds), ("permutations", args.permutations)) if v is not None}
        if upd:
            cfg = Budget.model_validate({**cfg.model_dump(), **upd})
        if args.overrides:
            from optnav.config import parse_override

            extra = {}
            for item in args.overrides:
                path, value = parse_override(item)
                extra[".".join(path)] = value
            cfg = cfg.model_copy(update={"experiments": {n: e.model_copy(update={"set": {**e.set, **extra}}) for n, e in cfg.experiments.items()}})
        names = args.experiments or list(cfg.experiments)
        bad = [n for n in names if n not in cfg.experiments]
        if bad:
            raise ConfigError(f"--experiments: unknown '{bad[0]}' (known: {', '.join(cfg.experiments)})")
        if args.report:
            from optnav.files import check_out_file

            check_out_file(args.report, "--report")
        started, t0 = datetime.now(timezone.utc), time.perf_counter()
        blocks, hashes = [], {}
        for name in names:
            exp = cfg.experiments[name]
            sweep, cs, orders, groups = budget_sweep(cfg, name, exp)
            table, summary = run_sweep(sweep, out / name, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress)
            print(f"{name}: {summary.line()}")
            tables = budget_tables(table, name, exp, cs, orders)
            inc = incomplete_runs(table, exp)
            inc.to_csv(out / f"{name}_incomplete.csv", index=False)
            long = pd.concat([df.assign(measure=g.measure, place=g.place, metric=g.metric) for g, df in tables.items()], ignore_index=True)
            long.to_csv(out / f"{name}_budget.csv", index=False)
            block = report_block(name, exp, tables, inc, len(table), pd.to_numeric(table["wall_s"], errors="coerce").sum() / 60,
                                 inaccurate_runs(table, exp))
            (out / f"{name}_budget.md").write_text(block + "\n")
            figs = plot_games(name, tables, out / f"{name}_budget")
            print(f"figure: {', '.join(map(str, figs))}")
            print(f"\n{block}")
            blocks.append(block)
            from optnav.sweep.stamp import scenario_stamp

            hashes[name] = scenario_stamp(exp.base, exp.set)
        if args.report:
            from optnav.files import write_text
            from optnav.sweep.stamp import stamp_lines

            head = ["# Error budget (studies/error_budget.py)", "",
                    f"`{' '.join(['.venv/bin/python', 'studies/error_budget.py', *(argv if argv is not None else sys.argv[1:])])}`", "",
                    stamp_lines(hashes, started, time.perf_counter() - t0), "",
                    f"{cfg.seeds} seeds per cell, {'exact Shapley' if not cfg.permutations else f'{cfg.permutations} sampled orderings'}; "
                    "one game per measure × place (the measure is never a player). Base scenario hashes are of the calibrated "
                    "scenario with the experiment's `set`."
                    + (f" **Reduced field / overrides on every cell: {', '.join(args.overrides)}** (not the full field)." if args.overrides else ""), ""]
            write_text(Path(args.report), "\n".join(head + blocks) + "\n")
            print(f"report: {args.report}")
    except ConfigError as exc:
        print(f"error_budget: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
