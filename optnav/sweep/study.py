"""A tuning study's file and how a candidate is scored (``optnav tune``; :mod:`optnav.sweep.tune` runs it).

The study file (TOML, layout in :mod:`optnav.sweep.tune`) is a sweep's base, ``[set]`` and seeds
(:class:`~optnav.sweep.design.RunSet`) with a search space, one or two objectives and
constraints, validated like every other config; a candidate's value is the aggregate of its
runs' metric over the seeds, and it is feasible when every run meets every constraint.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import numpy as np
import pandas as pd
from pydantic import Field, field_validator, model_validator

from optnav.config import ConfigError, Section, load_toml, validate
from optnav.sweep.design import MAX_SEED, RandomParam, RunSet, RunSpec, flatten_keys, flatten_params, run_id_for, validate_points
from optnav.sweep.table import METRIC_PREFIX

SAMPLERS = ("tpe", "gp", "cmaes", "random")
DEFAULT_STARTUP = {"tpe": 10, "gp": 10, "cmaes": 1, "random": 0}  # Optuna's own defaults


# ---- the study file -------------------------------------------------------------------------


class SearchParam(RandomParam):
    """One searched key: a float or integer range (optionally log or stepped) or ``choices``."""

    step: float | None = Field(None, gt=0, description="grid step of the range (not with log)")

    @model_validator(mode="after")
    def _searchable(self) -> "SearchParam":
        if self.choices is not None:
            if len({json.dumps(c, sort_keys=True) for c in self.choices}) < 2:
                raise ValueError("needs at least two different choices (a single value belongs in [set])")
            bad = [c for c in self.choices if c is not None and not isinstance(c, (bool, int, float, str))]
            if bad:
                raise ValueError(f"choices must be numbers, strings or booleans, got {bad[0]!r}")
            return self
        if self.low is not None and self.low == self.high:
            raise ValueError(f"empty range: low = high = {self.low} (a single value belongs in [set])")
        if self.integer and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ValueError(f"an integer range needs integer bounds, got low={self.low}, high={self.high}")
        if self.step is not None and self.log:
            raise ValueError("give step or log, not both")
        return self

    def distribution(self) -> Any:
        """The Optuna distribution of this key."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.choices is not None:
            return CategoricalDistribution(self.choices)
        if self.integer:
            return IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return FloatDistribution(float(self.low), float(self.high), log=self.log, step=self.step)

    def contains(self, v: Any) -> bool:
        """Whether ``v`` is a value of this key's space."""
        if self.choices is not None:
            return any(json.dumps(v) == json.dumps(c) for c in self.choices)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not self.low <= v <= self.high:
            return False
        return float(v).is_integer() if self.integer else True

    def probe_values(self) -> list[Any]:
        """Values every scenario must accept: the range's ends, or every choice."""
        if self.choices is not None:
            return list(self.choices)
        return [int(self.low), int(self.high)] if self.integer else [float(self.low), float(self.high)]

    def describe(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        kind = "int" if self.integer else "float"
        extra = " log" if self.log else (f" step {self.step:g}" if self.step else "")
        return f"{kind} [{self.low:g}, {self.high:g}]{extra}"


def _numbers(xs: Sequence[Any]) -> np.ndarray:
    return np.asarray([float(x) for x in xs], dtype=float)


class Objective(Section):
    """What a candidate is scored by: a metric aggregated over its seeds, or its distance to a target."""

    metric: str = Field(..., min_length=1, description="metric key the runs report (dotted for nested ones)")
    direction: Literal["minimize", "maximize"] = "minimize"
    aggregate: Literal["mean", "median", "worst", "mean_plus_tail"] = Field(
        "mean", description="over the runs (seeds, × candidates of a [field_set]); worst = the run least in the direction's favour; "
        "mean_plus_tail = mean + tail_weight × the tail_quantile quantile (minimize only: a robust score that a few bad fields cannot hide behind a good mean)")
    tail_quantile: float = Field(0.9, gt=0.5, lt=1.0, description="aggregate 'mean_plus_tail': the quantile taken as the tail [-]")
    tail_weight: float = Field(1.0, gt=0.0, le=100.0, description="aggregate 'mean_plus_tail': weight of the tail beside the mean [-]")
    target: float | None = Field(None, description="score |aggregate − target| instead (minimised): calibration to a number")

    @model_validator(mode="after")
    def _target(self) -> "Objective":
        if self.aggregate == "mean_plus_tail" and self.direction != "minimize":
            raise ValueError("aggregate 'mean_plus_tail' scores a bad upper tail: direction must be 'minimize'")
        if self.aggregate == "mean_plus_tail" and self.target is not None:
            raise ValueError("aggregate 'mean_plus_tail' takes no target")
        if self.target is not None:
            if not math.isfinite(self.target):
                raise ValueError(f"target must be finite, got {self.target}")
            if self.direction != "minimize":
                raise ValueError("an objective with a target is a distance to it: direction must be 'minimize'")
        return self

    @property
    def column(self) -> str:
        return METRIC_PREFIX + self.metric

    def value(self, xs: Sequence[Any]) -> float:
        """The candidate's value from its runs' metric values (one per seed)."""
        x = _numbers(xs)
        if self.target is not None:
            if self.aggregate == "worst":
                return float(np.max(np.abs(x - self.target)))
            agg = np.mean(x) if self.aggregate == "mean" else np.median(x)
            return float(abs(agg - self.target))
        if self.aggregate == "mean":
            return float(np.mean(x))
        if self.aggregate == "median":
            return float(np.median(x))
        if self.aggregate == "mean_plus_tail":
            return float(np.mean(x) + self.tail_weight * np.quantile(x, self.tail_quantile))
        return float(np.max(x) if self.direction == "minimize" else np.min(x))

    def describe(self) -> str:
        if self.aggregate == "mean_plus_tail":
            w = "" if self.tail_weight == 1.0 else f"{self.tail_weight:g} × "
            return f"minimize mean + {w}{100 * self.tail_quantile:g}th percentile over the runs of {self.metric}"
        over = f"{self.aggregate} over seeds of {self.metric}"
        if self.target is not None:
            return f"minimize |{over} − {self.target:g}|" if self.aggregate != "worst" else f"minimize the worst seed's |{self.metric} − {self.target:g}|"
        return f"{self.direction} {over}"


class Constraint(Section):
    """A bound every seed's run must meet: ``min <= metric <= max`` (booleans count as 0 / 1)."""

    metric: str = Field(..., min_length=1, description="metric key the runs report")
    min: float | None = Field(None, description="lower bound (inclusive)")
    max: float | None = Field(None, description="upper bound (inclusive)")

    @model_validator(mode="after")
    def _bounds(self) -> "Constraint":
        if self.min is None and self.max is None:
            raise ValueError(f"constraint on '{self.metric}' needs min or max")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"constraint on '{self.metric}' needs min <= max, got min={self.min}, max={self.max}")
        return self

    @property
    def column(self) -> str:
        return METRIC_PREFIX + self.metric

    @property
    def name(self) -> str:
        lo = f"{self.min:g} <= " if self.min is not None else ""
        hi = f" <= {self.max:g}" if self.max is not None else ""
        return f"{lo}{self.metric}{hi}"

    def violation(self, xs: Sequence[Any]) -> float:
        """Worst excess over the seeds (<= 0: every run meets the bound), as Optuna's constraints."""
        x = _numbers(xs)
        worst = -math.inf
        if self.max is not None:
            worst = max(worst, float(np.max(x - self.max)))
        if self.min is not None:
            worst = max(worst, float(np.max(self.min - x)))
        return worst


class FieldSetSplit(Section):
    """Tuning across a field set (:mod:`optnav.field_set`; study table ``[field_set]``): every candidate
    is run on one half of the set's fields × the seeds, the other half is held out for the report.

    The split is deterministic and written into ``DIR/tune.json``: ``even`` tunes on the candidates at
    even positions of the file's list (0, 2, …) and holds out the odd ones, ``odd`` the other way round,
    ``seeded`` a random half (``split_seed``; the larger half when odd is the tuning one)."""

    file: str = Field("", description="field set JSON ('': the shipped optnav/scenarios/field_set.json; relative paths from the study file)")
    split: Literal["even", "odd", "seeded"] = Field("even", description="which half of the set's candidates the study tunes on")
    split_seed: int = Field(0, ge=0, le=MAX_SEED, description="split 'seeded': seed of the draw")
    holdout_seeds: list[int] = Field(default_factory=list, description="fresh run seeds for the report (none of the study's seeds)")
    report: bool = Field(True, description="after the study, run the best candidate on the held-out fields (the study's seeds and holdout_seeds) and on the tuning fields with holdout_seeds: DIR/holdout.{json,md}")
    report_base: bool = Field(False, description="report the base scenario's own values of the searched keys beside the best (needs start_from_base)")

    @field_validator("holdout_seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        return RunSet._seeds(v)

    @field_validator("holdout_seeds")
    @classmethod
    def _seed_range(cls, v: list[int]) -> list[int]:
        return RunSet._seed_range(v)


def split_field_set(cfg: FieldSetSplit, own_keys: set[str] | frozenset[str] = frozenset()) -> dict[str, Any]:
    """The split of ``cfg.file``'s candidates: ``tune`` and ``holdout`` lists of (label, values), values
    the candidate's dotted keys less ``own_keys`` (the study's searched and [set] keys win, as a sweep's
    do in :func:`optnav.sweep.design.across_field_set`), and ``tune_index`` / ``holdout_index`` (positions
    in the file's list). ConfigError (one line) for a set with fewer than two candidates."""
    from optnav.field_set import candidate_values, feasible, load_field_set

    data = load_field_set(cfg.file or None)
    cands = feasible(data, cfg.file or None)
    n = len(cands)
    if n < 2:
        raise ConfigError(f"field set '{cfg.file or 'shipped'}': {n} candidate; a tuning split needs at least 2 (one to tune on, one to hold out)")
    if cfg.split == "seeded":
        perm = np.random.default_rng(cfg.split_seed).permutation(n)
        tune = sorted(int(i) for i in perm[: (n + 1) // 2])
    else:
        tune = list(range(0 if cfg.split == "even" else 1, n, 2))
    hold = [i for i in range(n) if i not in set(tune)]

    def side(idx: list[int]) -> list[tuple[str, dict[str, Any]]]:
        return [(f"candidate_{cands[i].get('candidate', i)}", {k: v for k, v in candidate_values(data, cands[i]).items() if k not in own_keys})
                for i in idx]

    return {"tune": side(tune), "holdout": side(hold), "tune_index": tune, "holdout_index": hold, "n_candidates": n}


class TuneConfig(RunSet):
    """A validated tuning study; see the module docstring for the file format."""

    KIND = "study"
    POINT = "candidate"

    name: str = Field("tune", min_length=1)
    base: str = Field(..., min_length=1, description="base scenario: built-in name or .toml path")
    n_trials: int = Field(..., ge=1, le=100_000, description="candidates to evaluate (each on every seed)")
    sampler: Literal["tpe", "gp", "cmaes", "random"] = Field("tpe", description="Optuna sampler")
    sampler_seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the sampler (not of the runs)")
    n_startup: int | None = Field(None, ge=0, le=100_000, description="random candidates before the model (tpe, gp, cmaes); None: Optuna's default")
    deterministic_objective: bool = Field(
        False,
        description="sampler 'gp' only: the runs are deterministic given their seeds, so the GP models no noise "
        "(Optuna's GPSampler(deterministic_objective=True)): a point already told has no uncertainty left and is not worth asking again",
    )
    parallel: int | None = Field(None, ge=1, le=1024, description="candidates in flight at once (None: enough to keep the workers busy)")
    space: dict[str, SearchParam] = Field(..., min_length=1, description="dotted scenario key → distribution")
    objective: list[Objective] = Field(..., min_length=1, max_length=2, description="one objective, or two for a Pareto front")
    constraints: list[Constraint] = Field(default_factory=list, description="bounds every seed's run must meet")
    start_from_base: bool = Field(False, description="evaluate the base scenario's own values of the searched keys (the current tuning) first")
    field_set: FieldSetSplit | None = Field(None, description="tune across half a field set's candidates, report on the other half ([field_set] table)")
    enqueue: list[dict[str, Any]] = Field(default_factory=list, description="candidates to evaluate first (every searched key → a value)")

    @field_validator("space", mode="before")
    @classmethod
    def _flatten_space(cls, v: Any) -> Any:
        return flatten_params(v, SearchParam.model_fields) if isinstance(v, Mapping) else v

    @field_validator("objective", mode="before")
    @classmethod
    def _one_or_two(cls, v: Any) -> Any:
        return [v] if isinstance(v, Mapping) else v

    @field_validator("enqueue", mode="before")
    @classmethod
    def _flatten_enqueue(cls, v: Any) -> Any:
        return [flatten_keys(p) if isinstance(p, Mapping) else p for p in v] if isinstance(v, list) else v

    @model_validator(mode="after")
    def _study(self) -> "TuneConfig":
        both = sorted(set(self.space) & set(self.set))
        if both:
            raise ValueError(f"key '{both[0]}' is both searched in [space] and fixed in [set]")
        for i, point in enumerate(self.enqueue):
            if set(point) != set(self.space):
                odd = sorted(set(point) ^ set(self.space))[0]
                raise ValueError(f"enqueue[{i}] must give every searched key and no other; '{odd}' is {'not searched' if odd in point else 'missing'}")
            for key, v in point.items():
                if not self.space[key].contains(v):
                    raise ValueError(f"enqueue[{i}]: {key} = {v!r} is outside its space ({self.space[key].describe()})")
        if self.field_set is not None:
            fresh = sorted(set(self.field_set.holdout_seeds) & set(self.seeds))
            if fresh:
                raise ValueError(f"field_set.holdout_seeds must be fresh: seed {fresh[0]} is also one of the study's seeds")
            if self.field_set.report_base and not self.start_from_base:
                raise ValueError("field_set.report_base reports the base's values: it needs start_from_base = true")
            try:
                self.split()
            except ConfigError as exc:
                raise ValueError(str(exc)) from None
        if self.deterministic_objective and self.sampler != "gp":
            raise ValueError(f"deterministic_objective is a setting of the 'gp' sampler; this study's sampler is '{self.sampler}'")
        if self.sampler == "cmaes":
            import importlib.util

            if len(self.objective) > 1:
                raise ValueError("sampler 'cmaes' optimises one objective; use 'tpe' or 'gp' for two")
            if importlib.util.find_spec("cmaes") is None:
                raise ValueError("sampler 'cmaes' needs the Python package 'cmaes', which is not installed; use 'tpe', 'gp' or 'random'")
        return self

    def split(self) -> dict[str, Any] | None:
        """The field set's split (:func:`split_field_set`), or None without a ``[field_set]``."""
        if self.field_set is None:
            return None
        return split_field_set(self.field_set, set(self.space) | set(self.set))

    @property
    def runs_per_candidate(self) -> int:
        """Runs one candidate spends: its seeds, × the tuning half's fields with a ``[field_set]``."""
        sp = self.split()
        return len(self.seeds) * (len(sp["tune"]) if sp else 1)

    @property
    def directions(self) -> list[str]:
        return [o.direction for o in self.objective]

    @property
    def value_columns(self) -> list[str]:
        """Columns of the trials table holding the objective values."""
        return ["value"] if len(self.objective) == 1 else [f"value_{i}" for i in range(len(self.objective))]

    @property
    def startup(self) -> int:
        """Candidates drawn at random (independently of any result) before the sampler's model;
        enqueued candidates count among them (as Optuna counts them)."""
        return self.n_trials if self.sampler == "random" else (DEFAULT_STARTUP[self.sampler] if self.n_startup is None else self.n_startup)

    def first_points(self, base_dict: Mapping[str, Any]) -> list[dict[str, Any]]:
        """Candidates evaluated before the sampler's own: the base's values (``start_from_base``), then ``enqueue``."""
        points = []
        if self.start_from_base:
            from optnav.scenario import scenario_from_dict

            scenario = scenario_from_dict(self.overridden(base_dict, {}, self.seeds[0]))
            point = {key: _dotted_value(scenario, key) for key in self.space}
            for key, v in point.items():
                if not self.space[key].contains(v):
                    raise ConfigError(f"study '{self.name}': start_from_base: the base's {key} = {v!r} is outside its space ({self.space[key].describe()})")
            points.append(point)
        return points + [dict(p) for p in self.enqueue]

    def distributions(self) -> dict[str, Any]:
        return {k: p.distribution() for k, p in self.space.items()}

    def candidate_specs(self, trial: int, params: Mapping[str, Any], base_dict: Mapping[str, Any]) -> list[RunSpec]:
        """The runs of candidate ``trial``: its parameters on every seed (same seeds for every candidate),
        with a ``[field_set]`` on every field of the tuning half × every seed (variant: the field's label)."""
        sp = self.split()
        if sp is not None:
            return field_specs(self, sp["tune"], self.seeds, trial, params, base_dict)
        k = len(self.seeds)
        return [
            RunSpec(
                index=trial * k + j,
                run_id=run_id_for(None, params, seed, trial=trial),
                variant=None,
                values=dict(params),
                seed=seed,
                scenario=self.overridden(base_dict, params, seed),
                trial=trial,
            )
            for j, seed in enumerate(self.seeds)
        ]

    def probe_points(self) -> list[dict[str, Any]]:
        """Points every key's values are checked at before a run: all lows, all highs, and each
        key's other end / other choices with the rest at their lows."""
        lows = {k: p.probe_values()[0] for k, p in self.space.items()}
        points = [lows, {k: p.probe_values()[-1] for k, p in self.space.items()}]
        for k, p in self.space.items():
            points += [{**lows, k: v} for v in p.probe_values()[1:]]
        unique = {json.dumps(pt, sort_keys=True): pt for pt in points}
        return list(unique.values())

    def fingerprint(self) -> str:
        """Hash of what decides the candidates and their values (not n_trials, parallel, descriptions):
        a study folder belongs to one fingerprint."""
        exclude = {"n_trials", "parallel", "description", "keep_artifacts", "run_plots"}
        if not self.deterministic_objective:  # the default: folders of studies written before the key keep their fingerprint
            exclude.add("deterministic_objective")
        key = self.model_dump(mode="json", exclude=exclude)
        sp = self.split()
        if sp is not None:  # the tuning half's fields themselves (the file may be rewritten), not only its name
            key["field_set_tune"] = sp["tune"]
        return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def field_specs(cfg: RunSet, fields: Sequence[tuple[str, Mapping[str, Any]]], seeds: Sequence[int], trial: int,
                params: Mapping[str, Any], base_dict: Mapping[str, Any], tag: str = "") -> list[RunSpec]:
    """Runs of ``params`` on each of ``fields`` ((label, values)) × ``seeds``: the field's values, then the
    parameters, over the base and [set]; the variant is ``tag`` + the field's label (it names the run's field)."""
    specs: list[RunSpec] = []
    for label, values in fields:
        for seed in seeds:
            variant = f"{tag}{label}"
            specs.append(RunSpec(
                index=trial * len(fields) * len(seeds) + len(specs), run_id=run_id_for(variant, params, seed, trial=trial),
                variant=variant, values=dict(params), seed=seed, scenario=cfg.overridden(base_dict, {**values, **params}, seed), trial=trial,
            ))
    return specs


def _dotted_value(model: Any, key: str) -> Any:
    for part in key.split("."):
        model = model[part] if isinstance(model, Mapping) else getattr(model, part)
    return model


def load_tune(path: str | Path) -> tuple[TuneConfig, Path]:
    """Read and validate a study TOML; returns the config and the file's folder (for relative bases)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"study file '{p}' does not exist")
    data = load_toml(p, what="study file")
    fs = data.get("field_set")
    if isinstance(fs, dict) and isinstance(fs.get("file"), str) and fs["file"] and not Path(fs["file"]).is_absolute():
        data["field_set"] = {**fs, "file": str((p.resolve().parent / fs["file"]).resolve())}  # relative to the study file
    return validate(TuneConfig, data, prefix=""), p.resolve().parent


def validate_space(cfg: TuneConfig, base_dict: Mapping[str, Any]) -> None:
    """Build and validate the scenario at the space's probe points; :class:`ConfigError` names the key."""
    specs = [cfg.candidate_specs(0, pt, base_dict)[0] for pt in cfg.probe_points()]
    sp = cfg.split()
    if sp is not None:  # every field of the set, tuning and held-out, at the space's lows
        low = cfg.probe_points()[0]
        specs += field_specs(cfg, sp["tune"] + sp["holdout"], cfg.seeds[:1], 0, low, base_dict)
    validate_points(cfg, specs)


# ---- scoring a candidate --------------------------------------------------------------------


def _metrics_of(row: Mapping[str, Any]) -> list[str]:
    return sorted(k[len(METRIC_PREFIX) :] for k, v in row.items() if k.startswith(METRIC_PREFIX) and not _missing(v))


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def check_metrics(cfg: TuneConfig, row: Mapping[str, Any]) -> None:
    """Refuse an objective or constraint naming a metric the (first successful) run did not report."""
    reported = _metrics_of(row)
    wanted = [("objective", o.metric) for o in cfg.objective] + [("constraint", c.metric) for c in cfg.constraints]
    for what, m in wanted:
        v = row.get(METRIC_PREFIX + m)
        if _missing(v):
            close = difflib.get_close_matches(m, reported, n=3)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else f"; they report {len(reported)} metrics, e.g. {', '.join(reported[:6])}"
            raise ConfigError(f"study '{cfg.name}': {what} metric '{m}' is not reported by the runs{hint}")
        if isinstance(v, str):
            raise ConfigError(f"study '{cfg.name}': {what} metric '{m}' is not a number (the runs report {v!r})")


PROBE_SET = {"field.n_plots": 1, "field.row_length": 5.0, "route.n_paths": 2, "experiment.plots": False,
             "sim.progress": False}
"""What the metric probe of a dry run shrinks the base to: one plot, 5 m rows, one headland turn."""


def probe_metrics(cfg: TuneConfig, base_dict: Mapping[str, Any]) -> None:
    """Refuse, as a real study's first result would (:func:`check_metrics`), an objective or
    constraint metric that the study's runs do not report: one run of the base scenario at the
    space's lows, shrunk to :data:`PROBE_SET` (seconds, in a temporary folder). Only the
    metric names are checked (a shrunk run may leave a value unset). A probe that fails says so
    and checks nothing."""
    import tempfile

    from optnav.experiments import finish_metrics, get_experiment
    from optnav.scenario import scenario_from_dict
    from optnav.sweep.table import flatten_metrics

    spec = cfg.candidate_specs(0, cfg.probe_points()[0], base_dict)[0]
    d = json.loads(json.dumps(spec.scenario))
    for key, v in PROBE_SET.items():
        section, name = key.split(".")
        d.setdefault(section, {})[name] = v
    d.setdefault("experiment", {})["trials"] = 1
    try:
        sc = scenario_from_dict(d)
        with tempfile.TemporaryDirectory(prefix="optnav-probe-") as td:
            get_experiment(sc.experiment.kind)(sc, Path(td), False)
            metrics = finish_metrics(sc, td)
    except Exception as exc:  # the real study reports its own failures; a dry run only warns
        import logging

        logging.getLogger(__name__).warning(f"metric names not checked: the probe run failed ({type(exc).__name__}: {exc})")
        return
    row = {METRIC_PREFIX + k: (0.0 if _missing(v) else v) for k, v in flatten_metrics(metrics).items()}
    check_metrics(cfg, row)


def score(cfg: TuneConfig, rows: Sequence[Mapping[str, Any]]) -> tuple[list[float] | None, dict[str, float], str | None]:
    """(objective values, constraint violations, error) of a candidate from its runs' rows;
    values ``None`` with the error when a run failed or lacks a metric."""
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        return None, {}, f"run {failed[0]['run_id']} (seed {failed[0]['seed']}) failed: {failed[0].get('error')}"
    for o in [*cfg.objective, *cfg.constraints]:
        lacking = [r for r in rows if _missing(r.get(o.column)) or isinstance(r.get(o.column), str)]
        if lacking:
            return None, {}, f"run {lacking[0]['run_id']} (seed {lacking[0]['seed']}) reports no number for '{o.metric}'"
    values = [o.value([r[o.column] for r in rows]) for o in cfg.objective]
    if not all(math.isfinite(v) for v in values):
        return None, {}, f"objective value is not finite: {values}"
    violations = {c.name: c.violation([r[c.column] for r in rows]) for c in cfg.constraints}
    return values, violations, None


def score_table(cfg: TuneConfig, table: pd.DataFrame, by: Sequence[str] | None = None) -> pd.DataFrame:
    """Score the points of a sweep table (e.g. the grid a study replaces) with the study's objective
    and constraints: one row per point of ``by`` (default: the space's keys) with ``value``(s),
    ``feasible`` and ``runs``, best first."""
    by = list(by or cfg.space)
    out = []
    for key, g in table.groupby(by, sort=False, dropna=False):
        rows = g.to_dict("records")
        values, violations, error = score(cfg, rows)
        point = dict(zip(by, key if isinstance(key, tuple) else (key,)))
        vals = dict(zip(cfg.value_columns, values)) if values is not None else {c: math.nan for c in cfg.value_columns}
        out.append({**point, **vals, "feasible": values is not None and all(v <= 0 for v in violations.values()), "runs": len(rows), "error": error})
    df = pd.DataFrame(out)
    sign = 1.0 if cfg.objective[0].direction == "minimize" else -1.0
    return df.assign(_k=sign * df[cfg.value_columns[0]]).sort_values(["feasible", "_k"], ascending=[False, True]).drop(columns="_k").reset_index(drop=True)
