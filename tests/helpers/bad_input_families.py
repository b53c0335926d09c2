"""Generated families of bad inputs for the campaign (``tests/helpers/bad_input_campaign.py``): built from
the code's own declarations, not typed case by case, so that a new key or option is covered the
day it is added.

* every scenario key (the pydantic :class:`~optnav.scenario.Scenario` model, walked leaf by leaf):
  the wrong type, empty, NaN, ±inf, just below / above its declared bounds, a huge number, a
  value for a section, an unknown key in every section;
* every key of a sweep file and a tuning-study file (:class:`~optnav.sweep.design.SweepConfig`,
  :class:`~optnav.sweep.study.TuneConfig`): the wrong type and out-of-range values, written as
  TOML files;
* every numeric and choice option of every command and benchmark (the argparse parsers,
  ``bounded`` types read for their bounds): not a number, empty, NaN, ±inf, a fraction for an
  integer, 5,000 digits, out of range, not a choice;
* every file a command reads (its options and positionals, listed in :data:`INPUTS`): missing,
  a folder, empty, binary garbage, under a file (ENOTDIR), a name too long (ENAMETOOLONG; the
  campaign runs as root, which reads any file whatever its mode);
* every folder or file a command writes (:data:`OUTPUTS`): under a file, a symlink loop, a
  name that is not UTF-8, read-only (``/sys``), a name too long.

Each generated case expects a refusal (exit 2, one line naming the key or option), or, where
the value is legal (an infinite gate, a huge route start: ``expect="either"``), either a clean
refusal or a run that ends with exit 0; never a traceback, a hang or a damaged file.
"""

from __future__ import annotations

import argparse
import math
import typing
from typing import Any, Iterator

from bad_input_cases import Case, _c

# a fast, valid base for the scenario-key cases: a bad value comes last and wins
SMALL_RUN = ("run", "default", "--out", "{OUT}", "--no-progress", "--set", "experiment.plots=false",
             "--set", "field.row_length=5", "--set", "route.n_paths=1")
LONG = "n" * 300  # one path component over NAME_MAX (255)


# ---------------------------------------------------------------------------------------- scenario keys


def _leaves(model: Any, prefix: str = "") -> Iterator[tuple[str, Any, Any]]:
    from pydantic import BaseModel

    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _leaves(ann, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", ann, info


def _sections(model: Any, prefix: str = "") -> Iterator[str]:
    from pydantic import BaseModel

    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield f"{prefix}{name}"
            yield from _sections(ann, f"{prefix}{name}.")


def _bounds(info: Any) -> dict[str, float]:
    out = {}
    for m in info.metadata:
        for k in ("ge", "gt", "le", "lt"):
            if getattr(m, k, None) is not None:
                out[k] = getattr(m, k)
    return out


def _scalar(ann: Any) -> tuple[Any, bool]:
    """The annotation's scalar type and whether None is allowed (``float | None`` → float, True)."""
    args = [a for a in typing.get_args(ann) if a is not type(None)]
    if typing.get_origin(ann) in (typing.Union, getattr(__import__("types"), "UnionType", None)) and len(args) == 1:
        return args[0], True
    return ann, False


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(v)


def _below_above(kind: type, b: dict[str, float]) -> list[tuple[str, Any]]:
    out = []
    for k, side in (("ge", -1), ("gt", 0), ("le", 1), ("lt", 0)):
        if k not in b:
            continue
        v = b[k]
        if kind is int:
            v = int(v) + side
        elif side:
            v = float(v) + side * max(abs(float(v)), 1.0) * 1e-3
        else:
            v = float(v)
        out.append(("below" if k in ("ge", "gt") else "above", v))
    return out


def value_family(ann: Any, info: Any) -> list[tuple[str, str, str]]:
    """(family, TOML value, expect) for a field annotated ``ann``; [] for one it cannot reason about."""
    kind, optional = _scalar(ann)
    b = _bounds(info)
    fam: list[tuple[str, str, str]] = []
    if kind is float or kind is int:
        fam += [("type", '"abc"', "refuse"), ("type-bool", "true", "refuse"), ("empty", '""', "refuse")]
        if kind is float:
            fam.append(("nan", "nan", "refuse"))
            fam.append(("inf", "inf", "refuse" if {"le", "lt"} & set(b) else "either"))
            fam.append(("-inf", "-inf", "refuse" if {"ge", "gt"} & set(b) else "either"))
        else:
            fam.append(("fraction", "1.5", "refuse"))
            fam.append(("huge", "1" + "0" * 30, "refuse" if {"le", "lt"} & set(b) else "either"))
        fam += [(side, _toml(v), "refuse") for side, v in _below_above(kind, b)]
    elif kind is bool:
        fam += [("type-int", "1", "refuse"), ("type", '"yes"', "refuse")]
    elif typing.get_origin(kind) is typing.Literal:
        fam += [("choice", '"no-such-choice"', "refuse"), ("empty", '""', "refuse"), ("type", "3", "refuse")]
    elif kind is str:
        fam += [("type", "3", "refuse"), ("type-list", '["a"]', "refuse")]
    elif typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        if args and all(a in (int, float) for a in args if a is not Ellipsis):
            fam += [("type-scalar", "3", "refuse"), ("type-element", '["abc"]', "refuse")]
    return fam


def scenario_key_cases() -> list[Case]:
    from optnav.scenario import Scenario

    cases = []
    for key, ann, info in _leaves(Scenario):
        for fam, value, expect in value_family(ann, info):
            cases.append(_c(f"key-{key}-{fam}", f"gen-key-{fam}", [*SMALL_RUN, "--set", f"{key}={value}"], key,
                            timeout=120, expect=expect))
    for sec in _sections(Scenario):
        cases.append(_c(f"key-{sec}-unknown", "gen-key-unknown", [*SMALL_RUN, "--set", f"{sec}.no_such_key=1"], f"{sec}.no_such_key"))
        cases.append(_c(f"key-{sec}-as-value", "gen-key-section-value", [*SMALL_RUN, "--set", f"{sec}=3"], sec))
    cases.append(_c("key-top-unknown", "gen-key-unknown", [*SMALL_RUN, "--set", "no_such_section.x=1"], "no_such_section"))
    return cases


# ---------------------------------------------------------------------------------------- sweep / study files

SWEEP_OK = {"name": '"bad"', "base": '"default"', "seeds": "1"}
TUNE_OK = {"name": '"bad"', "base": '"default"', "seeds": "1", "n_trials": "2"}
TUNE_TABLES = '[space]\n"pure_pursuit.lookahead" = {low = 0.5, high = 2.0}\n[objective]\nmetric = "lateral_error_mean_cm"\n'
SWEEP_SET = '[set]\n"route.n_paths" = 1\n"field.row_length" = 5\n'


def study_file_cases() -> list[tuple[Case, str]]:
    """(case, TOML text) for every scalar key of a sweep and a tuning study; the campaign writes the
    text to the case's ``{study_toml}``."""
    from optnav.sweep.design import SweepConfig
    from optnav.sweep.study import TuneConfig

    out = []
    for model, ok, tables, argv in (
        (SweepConfig, SWEEP_OK, SWEEP_SET, ("sweep", "{study_toml}", "--out", "{OUT}", "--no-progress", "--dry-run")),
        (TuneConfig, TUNE_OK, SWEEP_SET + TUNE_TABLES, ("tune", "{study_toml}", "--dry-run")),
    ):
        what = model.KIND
        for name, info in model.model_fields.items():
            for fam, value, expect in value_family(info.annotation, info):
                if expect != "refuse":
                    continue
                body = {**ok, name: value}
                text = "\n".join(f"{k} = {v}" for k, v in body.items()) + "\n" + tables
                out.append((_c(f"{what}-{name}-{fam}", f"gen-{what}-file", argv, name, timeout=120), text))
        # a bad scenario key in the study's [set], and an unknown top-level key
        for label, text, needle in (
            ("set-bad-value", "\n".join(f"{k} = {v}" for k, v in ok.items()) + '\n[set]\n"field.row_length" = -1\n'
             + (TUNE_TABLES if model is TuneConfig else ""), "field.row_length"),
            ("set-unknown-key", "\n".join(f"{k} = {v}" for k, v in ok.items()) + '\n[set]\n"field.no_such_key" = 1\n'
             + (TUNE_TABLES if model is TuneConfig else ""), "field.no_such_key"),
            ("unknown-top-key", "\n".join(f"{k} = {v}" for k, v in ok.items()) + "\nno_such_key = 1\n" + tables, "no_such_key"),
        ):
            out.append((_c(f"{what}-{label}", f"gen-{what}-file", argv, needle, timeout=120), text))
    return out


# ---------------------------------------------------------------------------------------- command options


def _parsers() -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every (command path, parser): the commands, their sub-commands and each benchmark's own."""
    import importlib

    from optnav.bench import BENCHES
    from optnav.cli import _Parser, build_parser

    def walk(p: argparse.ArgumentParser, path: tuple[str, ...]) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
        yield path, p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    yield from walk(sp, (*path, name))

    yield from walk(build_parser(), ())
    for name, mod in BENCHES.items():
        bp = _Parser(prog=f"optnav bench {name}")
        importlib.import_module(mod).add_arguments(bp)
        yield ("bench", name), bp


def _numeric(action: argparse.Action) -> tuple[type, dict[str, float]] | None:
    """(int or float, bounds) of an option typed ``int``, ``float`` or :func:`optnav.config.bounded`."""
    t = action.type
    if t in (int, float):
        return t, {}  # type: ignore[return-value]
    cells = getattr(t, "__closure__", None)
    if not cells:
        return None
    env = dict(zip(t.__code__.co_freevars, (c.cell_contents for c in cells)))  # type: ignore[union-attr]
    if env.get("kind") not in (int, float):
        return None
    return env["kind"], {k: env[k] for k in ("ge", "gt", "le") if env.get(k) is not None}


def option_cases() -> list[Case]:
    cases = []
    for path, parser in _parsers():
        for a in parser._actions:
            if not a.option_strings or isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            opt = max(a.option_strings, key=len)
            stem = "-".join((*path, opt.lstrip("-"))) or "top"
            num = _numeric(a)
            values: list[tuple[str, str]] = []
            if num is not None:
                kind, b = num
                values += [("type", "abc"), ("empty", ""), ("nan", "nan"), ("inf", "inf"), ("digits-5000", "9" * 5000)]
                values += [("-inf", "-inf")] if kind is float else [("fraction", "1.5")]
                values += [(side, repr(v) if kind is float else str(v)) for side, v in _below_above(kind, b)]
            elif a.choices is not None and not isinstance(a, argparse._SubParsersAction):
                values += [("choice", "no-such-choice"), ("empty", "")]
            elif a.type is not None:  # a parser of its own (``--size WxH``)
                values += [("type", "abc"), ("empty", ""), ("digits-5000", "9" * 5000)]
            for fam, v in values:
                cases.append(_c(f"opt-{stem}-{fam}", f"gen-option-{fam}", [*path, f"{opt}={v}"], opt, timeout=60))
    return cases


# ---------------------------------------------------------------------------------------- files read and written

# (command path, argv with {FILE} where the file goes, what the message must name); the fixture
# placeholders are those of bad_input_cases.make_fixtures
INPUTS: list[tuple[str, tuple[str, ...], str]] = [
    ("run-scenario", ("run", "{FILE}", "--out", "{OUT}", "--no-progress"), ""),
    ("run-waypoints", ("run", "paper-gps", "--out", "{OUT}", "--no-progress", "--set", "experiment.trials=1",
                       "--set", "route.n_paths=1", "--waypoints", "{FILE}"), "--waypoints"),
    ("run-field-set", ("run", "default", "--out", "{OUT}", "--no-progress", "--field-set", "{FILE}"), ""),
    ("scenarios-show", ("scenarios", "--show", "{FILE}"), ""),
    ("sweep-file", ("sweep", "{FILE}", "--out", "{OUT}", "--no-progress"), ""),
    ("sweep-field-set", ("sweep", "{sweep_ok_toml}", "--out", "{OUT}", "--no-progress", "--field-set", "{FILE}"), ""),
    ("tune-file", ("tune", "{FILE}", "--dry-run"), ""),
    ("plot-dir", ("plot", "{FILE}"), ""),
    ("export-run", ("export", "{FILE}", "--mcap", "--out", "{OUT}.mcap"), ""),
    ("import-recording-bag", ("import-recording", "{FILE}", "--out", "{OUT}.csv"), ""),
    ("perception-eval-dir", ("perception", "eval", "{FILE}"), ""),
    ("perception-eval-weights", ("perception", "eval", "{dataset}", "--weights", "{FILE}"), ""),
    ("perception-train-data", ("perception", "train", "--data", "{FILE}", "--val", "{dataset}", "--out", "{OUT}.pt", "--quiet", "--epochs", "1"), ""),
    ("perception-train-val", ("perception", "train", "--data", "{dataset}", "--val", "{FILE}", "--out", "{OUT}.pt", "--quiet", "--epochs", "1"), ""),
    ("perception-train-mix", ("perception", "train", "--dataset", "crdld", "--mix", "{FILE}", "--out", "{OUT}.pt",
                              "--quiet", "--epochs", "1"), ""),
    ("perception-train-data-root", ("perception", "train", "--dataset", "crdld", "--data-root", "{FILE}", "--out", "{OUT}.pt", "--quiet",
                                    "--epochs", "1"), ""),
    ("perception-error-model-model", ("perception", "error-model", "--model", "{FILE}"), ""),
    ("perception-segment-image", ("perception", "segment", "{FILE}", "--out", "{OUT}"), ""),
    ("perception-segment-weights", ("perception", "segment", "{an_image}", "--out", "{OUT}", "--weights", "{FILE}"), ""),
    ("perception-segment-scenario", ("perception", "segment", "{an_image}", "--out", "{OUT}", "--scenario", "{FILE}"), ""),
    ("bench-perception-weights", ("bench", "perception", "--frames", "2", "--weights", "{FILE}"), ""),
]

# (command path, argv with {DEST} where the output goes)
OUTPUTS: list[tuple[str, tuple[str, ...]]] = [
    ("run-out", ("run", "default", "--no-progress", "--set", "field.row_length=5", "--set", "route.n_paths=1", "--out", "{DEST}")),
    ("sweep-out", ("sweep", "{sweep_ok_toml}", "--no-progress", "--out", "{DEST}")),
    ("tune-out", ("tune", "{tune_ok_toml}", "--no-progress", "--out", "{DEST}")),
    ("perception-dataset-out", ("perception", "dataset", "--n", "2", "--quiet", "--out", "{DEST}")),
    ("perception-train-out", ("perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--quiet", "--epochs", "1",
                              "--depth", "1", "--width", "2", "--out", "{DEST}")),
    ("perception-segment-out", ("perception", "segment", "{an_image}", "--out", "{DEST}")),
    ("export-out", ("export", "{a_run}", "--mcap", "--out", "{DEST}")),
    ("bench-episode-out", ("bench", "episode", "--no-cold", "--scenario", "paper-gps", "--set", "field.row_length=5",
                           "--set", "route.n_paths=1", "--out", "{DEST}")),
]

# (family, the bad path as a fixture expression, what the message names, expect)
BAD_INPUT_FILES = [
    ("missing", "{tmp}/missing-file.toml", "missing-file"),
    ("folder", "{a_folder}", "a_folder"),
    ("empty", "{empty_file}", "empty_file"),
    ("garbage", "{garbage_file}", "garbage_file"),
    ("under-a-file", "{a_file}/x.toml", "a_file"),
    ("name-too-long", "{tmp}/" + LONG + ".toml", "File name too long|" + LONG[:40]),
]
BAD_OUTPUTS = [
    ("under-a-file", "{a_file}/sub", "a_file"),
    ("symlink-loop", "{symlink_loop}", "symlink loop|loop_a"),
    ("not-utf8", "{not_utf8}", "not valid UTF-8"),
    ("read-only", "/sys/optnav-out", "/sys"),
    ("name-too-long", "{tmp}/" + LONG, "File name too long|" + LONG[:40]),
]

NEEDS = {"perception": ("dataset",), "bench-perception": ("torch",)}


def path_cases() -> list[Case]:
    cases = []
    for name, argv, _ in INPUTS:
        needs = ("dataset",) if any("{dataset}" in a or "{an_image}" in a for a in argv) or name.startswith("perception-eval") else ()
        for fam, path, needle in BAD_INPUT_FILES:
            cases.append(_c(f"in-{name}-{fam}", f"gen-input-{fam}", [a.replace("{FILE}", path) for a in argv], needle, needs, timeout=120))
    for name, argv in OUTPUTS:
        needs = ("dataset",) if any("{dataset}" in a or "{an_image}" in a for a in argv) else ()
        for fam, path, needle in BAD_OUTPUTS:
            cases.append(_c(f"out-{name}-{fam}", f"gen-output-{fam}", [a.replace("{DEST}", path) for a in argv], needle, needs, timeout=180))
    return cases


def generated_cases() -> tuple[list[Case], dict[str, str]]:
    """Every generated case, and the TOML text of those that read a generated study file
    (case id → text, written to the case's ``{study_toml}``)."""
    studies = study_file_cases()
    cases = [*scenario_key_cases(), *[c for c, _ in studies], *option_cases(), *path_cases()]
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)), "generated case ids must be unique"
    return cases, {c.id: text for c, text in studies}
