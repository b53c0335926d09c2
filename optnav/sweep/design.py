"""A sweep: one base scenario, a design over dotted scenario keys, and seeds (validated).

A sweep file (TOML) looks like::

    name = "pp-gains"
    base = "paper-gps"               # built-in scenario name or a .toml path (relative to this file)
    seeds = [0, 1, 2]                # or seeds = 3 (meaning 0, 1, 2)

    [set]                            # overrides applied to every run
    "field.n_plots" = 1

    [grid]                           # full factorial over these keys ...
    "pure_pursuit.lookahead" = [1.0, 1.5, 2.0]

    [random]                         # ... or a seeded random design (not both)
    n = 20
    seed = 0
    sampler = "lhs"                  # optional: uniform (default) | lhs | sobol | halton (scipy.stats.qmc)
    params."dwa.critics.heading.weight" = { low = 0.1, high = 1.0 }
    params."perception.mode" = { choices = ["unet", "oracle"] }

    [[point]]                        # ... or an explicit list of design points (one of the three)
    "pure_pursuit.lookahead" = 1.2

    [variants.nmpc]                  # optional named methods, crossed with the design
    "controller.kind" = "nmpc"
    [variants.vision]                # a variant may start from another scenario
    base = "paper-vision"

What every run shares (base, ``[set]``, seeds, how a run's scenario is built) is :class:`RunSet`,
which a tuning study (:class:`optnav.sweep.study.TuneConfig`) shares too. Every design point's
scenario is built and validated before anything runs
(:meth:`SweepConfig.validate_points`), so a misspelt key or an out-of-range value stops the
sweep at once with a one-line :class:`~optnav.config.ConfigError`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

import numpy as np
from pydantic import Field, field_validator, model_validator

from optnav.config import ConfigError, Section, check_choice, check_range_or_set, load_toml, validate
from optnav.config import set_dotted as _set_dotted

MAX_SEED = 2**31 - 1
MAX_RUNS = 50_000
"""Runs a sweep may have (design points × seeds × variants): validating a design point takes ≈ 1 ms,
a run seconds to minutes, so 50,000 is ≈ 1 min of validation and days of work on a cluster."""


def flatten_keys(data: Mapping[str, Any], prefix: str = "", stop_at_lists: bool = False) -> dict[str, Any]:
    """``{"a": {"b": 1}, "c.d": 2}`` → ``{"a.b": 1, "c.d": 2}`` (TOML dotted or quoted keys alike)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(flatten_keys(v, key, stop_at_lists))
        else:
            out[key] = v
    return out


def _value_key(x: Any) -> str:
    """What makes two design values the same: numbers by value (2 == 2.0), the rest by JSON text."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"number {float(x)!r}"
    return json.dumps(x, sort_keys=True, default=str)


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data["a"]["b"] = value`` for ``key = "a.b"`` (creating sections as needed)."""
    _set_dotted(data, key, value, label=f"sweep key '{key}'")


def flatten_params(node: Mapping[str, Any], leaf_fields: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": {"low": 1}}, "c.d": {...}}`` → ``{"a.b": {"low": 1}, "c.d": {...}}``: the tables
    holding any of ``leaf_fields`` are the leaves (distributions), the path above them is the key."""
    out: dict[str, Any] = {}
    for k, sub in node.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(sub, Mapping) and not (set(sub) & set(leaf_fields)):
            out.update(flatten_params(sub, leaf_fields, key))
        else:
            out[key] = sub
    return out


class RandomParam(Section):
    """One randomly drawn key: uniform in [low, high] (log-uniform with ``log``), or one of ``choices``."""

    low: float | None = Field(None, description="lower bound (inclusive)")
    high: float | None = Field(None, description="upper bound (inclusive)")
    log: bool = Field(False, description="draw uniformly in log space (low, high > 0)")
    integer: bool = Field(False, description="round the draw to an integer")
    choices: list[Any] | None = Field(None, min_length=1, description="draw one of these values")

    @model_validator(mode="after")
    def _range(self) -> "RandomParam":
        check_range_or_set(self.low, self.high, self.choices, "choices")
        if self.choices is not None:
            return self
        if self.log and self.low <= 0.0:
            raise ValueError(f"log = true needs low > 0, got low={self.low}")
        return self

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        if self.choices is not None:
            return [self.choices[i] for i in rng.integers(0, len(self.choices), size=n)]
        if self.log:
            vals = np.exp(rng.uniform(np.log(self.low), np.log(self.high), size=n))
        else:
            vals = rng.uniform(self.low, self.high, size=n)
        if self.integer:
            return [int(round(v)) for v in vals]
        return [float(v) for v in vals]

    def from_unit(self, u: np.ndarray) -> list[Any]:
        """Values for points ``u`` ∈ [0, 1) of a space-filling design (one column of it)."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, np.nextafter(1.0, 0.0))
        if self.choices is not None:
            return [self.choices[i] for i in (u * len(self.choices)).astype(int)]
        if self.log:
            vals = np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        else:
            vals = self.low + u * (self.high - self.low)
        if self.integer:
            return [int(round(v)) for v in vals]
        return [float(v) for v in vals]


SAMPLERS = ("uniform", "lhs", "sobol", "halton")


class RandomDesign(Section):
    """``n`` points drawn independently (``sampler = "uniform"``) or as a space-filling design
    of ``scipy.stats.qmc``: Latin hypercube (``"lhs"``), scrambled Sobol' (``"sobol"``; n a power
    of 2 keeps its balance) or scrambled Halton (``"halton"``), each key one column."""

    n: int = Field(..., ge=1, le=MAX_RUNS, description="number of design points")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the design draw (not of the runs)")
    sampler: str = Field("uniform", description="uniform | lhs | sobol | halton (scipy.stats.qmc)")
    params: dict[str, RandomParam] = Field(..., min_length=1, description="dotted scenario key → distribution")

    @field_validator("sampler")
    @classmethod
    def _sampler(cls, v: str) -> str:
        return check_choice(v, SAMPLERS, "sampler")

    def points(self) -> list[dict[str, Any]]:
        """The design's points (key → value), in draw order."""
        if self.sampler == "uniform":
            rng = np.random.default_rng(self.seed)
            cols = {k: p.draw(rng, self.n) for k, p in self.params.items()}
        else:
            from scipy.stats import qmc

            d = len(self.params)
            engine = {"lhs": qmc.LatinHypercube, "sobol": qmc.Sobol, "halton": qmc.Halton}[self.sampler](d=d, seed=self.seed)
            with warnings.catch_warnings():  # Sobol' balance warning for n not a power of 2: the caller's choice
                warnings.simplefilter("ignore", UserWarning)
                u = engine.random(self.n)
            cols = {k: p.from_unit(u[:, j]) for j, (k, p) in enumerate(self.params.items())}
        return [{k: cols[k][i] for k in cols} for i in range(self.n)]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a design point (variant + swept values) and a seed."""

    index: int
    run_id: str
    variant: str | None
    values: dict[str, Any]
    seed: int
    scenario: dict[str, Any]  # raw (unvalidated) scenario dict, JSON-able
    trial: int | None = None  # the tuning candidate it belongs to (optnav.sweep.tune); None in a sweep

    @property
    def scenario_digest(self) -> str:
        """16 hex digits of the run's whole scenario dict: a finished run is reused only while this
        matches (the run id names the point and seed, not what the base scenario said then)."""
        return hashlib.sha1(json.dumps(self.scenario, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_id_for(variant: str | None, values: Mapping[str, Any], seed: int, trial: int | None = None) -> str:
    """Stable 16-hex id of a design point + seed (independent of design order and Python run);
    a tuning candidate's runs also hash its ``trial`` number (two candidates may draw the same values)."""
    key: dict[str, Any] = {"variant": variant, "values": dict(values), "seed": int(seed)}
    if trial is not None:
        key["trial"] = int(trial)
    key = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha1(key.encode()).hexdigest()[:16]


class RunSet(Section):
    """What every run of a sweep or a tuning study shares: the base scenario, [set], the seeds."""

    KIND: ClassVar[str] = "sweep"  # how messages name the study ...
    POINT: ClassVar[str] = "design point"  # ... and one point of it

    name: str = Field("sweep", min_length=1)
    description: str = ""
    base: str | None = Field(None, min_length=1, description="base scenario: built-in name or .toml path (or one per variant)")
    seeds: list[int] = Field(..., min_length=1, description="run seeds (or a count n → 0..n-1)")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key → value for every run")
    keep_artifacts: bool = Field(True, description="keep each run's output folder under DIR/artifacts/")
    one_trial_per_run: bool = Field(True, description="set experiment.trials = 1 unless the sweep sets it")
    run_plots: bool = Field(False, description="let each run draw its own figures (experiment.plots); off: cheaper runs")

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        if isinstance(v, bool):
            raise ValueError("seeds must be a count or a list of integers")
        if isinstance(v, int):
            if not 1 <= v <= MAX_RUNS:
                raise ValueError(f"a seed count must be 1 to {MAX_RUNS:,}: at most {MAX_RUNS:,} runs are allowed")
            return list(range(v))
        if isinstance(v, list) and len(v) > MAX_RUNS:
            raise ValueError(f"at most {MAX_RUNS:,} seeds are allowed, got {len(v):,}")
        return v

    @field_validator("seeds")
    @classmethod
    def _seed_range(cls, v: list[int]) -> list[int]:
        bad = [s for s in v if not 0 <= s <= MAX_SEED]
        if bad:
            raise ValueError(f"seeds must lie in 0..{MAX_SEED}, got {bad[0]}")
        if len(set(v)) != len(v):
            raise ValueError("seeds must not repeat")
        return v

    @field_validator("set", mode="before")
    @classmethod
    def _flatten_set(cls, v: Any) -> Any:
        return flatten_keys(v) if isinstance(v, Mapping) else v

    def overridden(self, base_dict: Mapping[str, Any], overrides: Mapping[str, Any], seed: int) -> dict[str, Any]:
        """Raw scenario dict of one run: base ← [set] ← ``overrides`` ← seed (one trial, no figures unless set)."""
        data = json.loads(json.dumps(base_dict))  # deep copy, and proves it is JSON-able
        merged: dict[str, Any] = {**self.set, **overrides}
        if self.one_trial_per_run and "experiment.trials" not in merged:
            merged["experiment.trials"] = 1
        if "experiment.plots" not in merged:
            merged["experiment.plots"] = bool(self.run_plots)
        for key, value in merged.items():
            set_dotted(data, key, value)
        from optnav.scenario import apply_ideal

        ideal = apply_ideal(data)
        if ideal is not data:  # sim.ideal: every field error source off, then these keys again on top
            data = ideal
            for key, value in merged.items():
                set_dotted(data, key, value)
        data["seed"] = int(seed)
        return data


class SweepConfig(RunSet):
    """A validated sweep description; see the module docstring for the file format."""

    grid: dict[str, list[Any]] = Field(default_factory=dict, description="dotted key → values (full factorial)")
    random: RandomDesign | None = None
    point: list[dict[str, Any]] = Field(default_factory=list, description="explicit design ([[point]] tables): one table (dotted key → value) per design point, every point the same keys (a design made elsewhere, e.g. a history-matching wave)")
    variants: dict[str, dict[str, Any]] = Field(default_factory=dict, description="named override sets (methods)")

    @field_validator("variants", mode="before")
    @classmethod
    def _flatten_variants(cls, v: Any) -> Any:
        if not isinstance(v, Mapping):
            return v
        return {name: flatten_keys(o) if isinstance(o, Mapping) else o for name, o in v.items()}

    @field_validator("grid", mode="before")
    @classmethod
    def _flatten_grid(cls, v: Any) -> Any:
        return flatten_keys(v) if isinstance(v, Mapping) else v

    @field_validator("grid")
    @classmethod
    def _grid_nonempty(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for k, vals in v.items():
            if not vals:
                raise ValueError(f"grid key '{k}' has no values")
            seen: dict[str, Any] = {}
            for x in vals:
                if _value_key(x) in seen:
                    # refused, not merged: the user asked for a number of runs and would get fewer
                    same = seen[_value_key(x)]
                    twice = f"{x!r} twice" if repr(same) == repr(x) else f"{same!r} and {x!r} (the same value)"
                    raise ValueError(f"grid key '{k}' lists {twice}: each run would be made twice; give each value once")
                seen[_value_key(x)] = x
        return v

    @field_validator("point", mode="before")
    @classmethod
    def _flatten_points(cls, v: Any) -> Any:
        if isinstance(v, list):
            return [flatten_keys(p) if isinstance(p, Mapping) else p for p in v]
        return v

    @field_validator("random", mode="before")
    @classmethod
    def _flatten_random(cls, v: Any) -> Any:
        if isinstance(v, Mapping) and isinstance(v.get("params"), Mapping):
            # params."a.b" = {low=..}: the leaf tables are the distributions, the path is the key
            return {**v, "params": flatten_params(v["params"], RandomParam.model_fields)}
        return v

    @model_validator(mode="after")
    def _design(self) -> "SweepConfig":
        if sum(bool(d) for d in (self.grid, self.random is not None, self.point)) > 1:
            raise ValueError("give one of [grid], [random] or [[point]], not several")
        if self.point:
            keys = list(self.point[0])
            odd = next((i for i, p in enumerate(self.point) if list(p) != keys), None)
            if odd is not None:
                raise ValueError(f"point {odd} has keys {sorted(self.point[odd])}, point 0 {sorted(keys)}: every point needs the same keys")
        sizes = [len(v) for v in self.grid.values()] if self.random is None else [self.random.n]
        if self.point:
            sizes = [len(self.point)]
        sizes += [len(self.seeds)] + ([len(self.variants)] if self.variants else [])
        if math.prod(sizes) > MAX_RUNS:  # before any run is built: a design of millions would hang
            parts = [f"{n:,} {w}" for n, w in zip(sizes, self._size_words())]
            raise ValueError(f"the sweep has {' × '.join(parts)} = {math.prod(sizes):,} runs; at most {MAX_RUNS:,} are allowed")
        swept = set(self.grid) | (set(self.random.params) if self.random else set()) | (set(self.point[0]) if self.point else set())
        fixed = set(self.set)
        both = sorted(swept & fixed)
        if both:
            raise ValueError(f"key '{both[0]}' is both swept and fixed in [set]")
        for name, over in self.variants.items():
            clash = sorted(swept & set(over))
            if clash:
                raise ValueError(f"variant '{name}' sets swept key '{clash[0]}'")
            if "base" in over and not isinstance(over["base"], str):
                raise ValueError(f"variant '{name}': base must be a scenario name or .toml path")
        if self.base is None and (not self.variants or any("base" not in o for o in self.variants.values())):
            raise ValueError("needs a base scenario (top-level base, or base in every variant)")
        return self

    def _size_words(self) -> list[str]:
        words = [f"values of '{k}'" for k in self.grid] if self.random is None else ["random.n points"]
        if self.point:
            words = ["[[point]] tables"]
        return words + ["seeds"] + (["variants"] if self.variants else [])

    # ---- the design -------------------------------------------------------------------------

    @property
    def swept_keys(self) -> list[str]:
        """Dotted keys the design varies, in file order."""
        if self.random is not None:
            return list(self.random.params)
        if self.point:
            return list(self.point[0])
        return list(self.grid)

    def points(self) -> list[dict[str, Any]]:
        """Design points (swept key → value), without variants and seeds."""
        if self.random is not None:
            return self.random.points()
        if self.point:
            return [dict(p) for p in self.point]
        if not self.grid:
            return [{}]
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]

    def variant_names(self) -> list[str | None]:
        return list(self.variants) if self.variants else [None]

    def scenario_dict(self, base_dict: Mapping[str, Any], variant: str | None, values: Mapping[str, Any], seed: int) -> dict[str, Any]:
        """Raw scenario dict of one run: base ← [set] ← variant ← design values ← seed."""
        overrides: dict[str, Any] = {}
        if variant is not None:
            overrides.update({k: v for k, v in self.variants[variant].items() if k != "base"})
        overrides.update(values)
        return self.overridden(base_dict, overrides, seed)

    def base_name(self, variant: str | None) -> str:
        """The base scenario of ``variant`` (its own ``base``, else the sweep's)."""
        own = self.variants.get(variant, {}).get("base") if variant is not None else None
        return own or self.base  # type: ignore[return-value]

    def runs(self, root: Path | None = None) -> list[RunSpec]:
        """Every run (variant × point × seed) in design order; ``root`` resolves relative .toml bases."""
        specs: list[RunSpec] = []
        points = self.points()
        for variant in self.variant_names():
            base_dict = base_dict_for(self.base_name(variant), root)
            for values in points:
                for seed in self.seeds:
                    specs.append(
                        RunSpec(
                            index=len(specs),
                            run_id=run_id_for(variant, values, seed),
                            variant=variant,
                            values=dict(values),
                            seed=seed,
                            scenario=self.scenario_dict(base_dict, variant, values, seed),
                        )
                    )
        ids = [s.run_id for s in specs]
        if len(set(ids)) != len(ids):
            raise ConfigError("the design repeats a point (two runs with the same values and seed)")
        return specs

    def fingerprint(self) -> str:
        """Hash of what every run shares (base and [set]); a results folder belongs to one fingerprint."""
        bases = {v: self.base_name(v) for v in self.variant_names() if v is not None and self.base_name(v) != self.base}
        key = {"base": self.base, "set": self.set, "one_trial": self.one_trial_per_run}
        if bases:
            key["variant_bases"] = bases
        key = json.dumps(key, sort_keys=True, default=str)
        return hashlib.sha1(key.encode()).hexdigest()[:16]


def across_field_set(cfg: SweepConfig, data: Mapping[str, Any]) -> SweepConfig:
    """``cfg`` crossed with every candidate of a field set (:mod:`optnav.field_set`): each
    variant (or the plain design) once per candidate, named ``<variant>@candidate_<k>`` (or
    ``candidate_<k>``), the candidate's values under the variant's own. The sweep's own choices
    win: a key it sweeps or sets in [set] is not taken from the candidate."""
    from optnav.field_set import candidate_values, feasible

    own_keys = set(cfg.swept_keys) | set(cfg.set)
    variants: dict[str, dict[str, Any]] = {}
    for name in cfg.variant_names():
        own = dict(cfg.variants.get(name, {})) if name is not None else {}
        for cand in feasible(dict(data)):
            vals = {k: v for k, v in candidate_values(dict(data), cand).items() if k not in own_keys and k not in own}
            label = f"candidate_{cand['candidate']}"
            variants[f"{name}@{label}" if name is not None else label] = {**vals, **own}
    return cfg.model_copy(update={"variants": variants})


def validate_points(cfg: RunSet, specs: list[RunSpec]) -> None:
    """Build and validate the scenario of every design point (each distinct variant + values).

    Raises :class:`ConfigError` naming the point, before any run starts.
    """
    from optnav.scenario import scenario_from_dict

    seen: set[tuple[str | None, str]] = set()
    for spec in specs:
        key = (spec.variant, json.dumps(spec.values, sort_keys=True, default=str))
        if key in seen:
            continue
        seen.add(key)
        try:
            scenario_from_dict(spec.scenario)
        except ConfigError as exc:
            where = ", ".join(f"{k}={v!r}" for k, v in spec.values.items())
            if spec.variant is not None:
                where = f"variant '{spec.variant}'" + (f", {where}" if where else "")
            raise ConfigError(f"{cfg.KIND} '{cfg.name}' {cfg.POINT} [{where or 'base'}]: {exc}") from None


def load_sweep(path: str | Path) -> tuple[SweepConfig, Path]:
    """Read and validate a sweep TOML; returns the config and the file's folder (for relative bases)."""
    p = Path(path)
    data = load_toml(p, what="sweep file")
    return validate(SweepConfig, data, prefix=""), p.resolve().parent


def base_dict_for(base: str, root: Path | None = None) -> dict[str, Any]:
    """Raw dict of a base scenario (a built-in name, or a TOML path relative to ``root``)."""
    from optnav.scenario import scenario_dict

    src = base
    if src.endswith(".toml") or "/" in src:
        p = Path(src)
        if not p.is_absolute() and root is not None and not p.exists():
            p = root / p
        src = str(p)
    return scenario_dict(src)
