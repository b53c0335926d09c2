"""The ``optnav`` console script.

Sub-commands: ``run`` (one scenario → results folder), ``scenarios`` (list / show built-ins),
``bench`` (speed benchmarks), plus those registered by later modules (``perception``,
``sweep``, ``tune``, ``plot``) when present. Bad input — unknown key, wrong type, out-of-range value,
unknown scenario, missing or malformed TOML / waypoint file — prints exactly one line
``optnav: error: ...`` on stderr and exits with code 2, before anything is written.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from optnav.config import ConfigError

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

EXIT_BAD_INPUT = 2
# what an optional dependency gives and how to install it (pyproject.toml [project.optional-dependencies])
OPTIONAL_MODULES = {
    "torch": "the U-Net needs PyTorch: pip install 'optnav[vision]' (or run with perception.mode = \"oracle\")",
    "onnx": "exporting the U-Net for the onnx / opencv backends needs it: pip install 'optnav[vision]' (or --backend torch)",
    "onnxruntime": "perception.backend = \"onnx\" needs ONNX Runtime: pip install 'optnav[vision]' (or --backend torch)",
    "albumentations": "U-Net training augmentation needs it: pip install 'optnav[vision]'",
}
log = logging.getLogger("optnav.cli")

# optional sub-command modules: each has register(subparsers) adding its own parser(s),
# whose handler is set with parser.set_defaults(func=callable(args) -> int | None)
PLUGINS = ("optnav.cli.perception", "optnav.cli.sweep", "optnav.cli.tune", "optnav.cli.plot", "optnav.cli.recording", "optnav.cli.export")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump), exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        _fail(f"{message} (see `{self.prog} --help`)")


def add_verbosity(parser: argparse.ArgumentParser, default: Any = 0) -> None:
    """``-v`` / ``-q`` on ``parser``. The top-level parser counts from 0; every sub-command's
    parser gets them too with ``default=SUPPRESS``, so ``optnav -q run …`` and ``optnav run … -q``
    both work (a sub-command's own ``--quiet`` keeps its long name; ``-q`` stays the global one)."""
    parser.add_argument("-v", "--verbose", action="count", default=default, dest="log_verbose", help="more messages (debug)")
    parser.add_argument("-q", "--quiet", action="count", default=default, dest="log_quiet",
                        help="fewer messages: no status lines or progress bars (-qq: errors only)")


class _SubParser(_Parser):
    """A sub-command's parser: the global ``-v`` / ``-q`` accepted after the sub-command too."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("conflict_handler", "resolve")  # a sub-command's own --quiet wins its long name
        super().__init__(*args, **kwargs)
        add_verbosity(self, argparse.SUPPRESS)


class _ConsoleHandler(logging.Handler):
    """optnav's log records on the console: INFO and DEBUG on stdout as they are, WARNING and
    above on stderr as ``optnav: warning: …``. The streams are looked up at each record, so
    a redirected or captured ``sys.stdout`` gets them."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            msg = record.getMessage()
            if record.exc_info:  # a plug-in's traceback (optnav.experiments.boundary), shown with -v
                import traceback

                msg += "\n" + "".join(traceback.format_exception(*record.exc_info)).rstrip()
            if record.levelno >= logging.WARNING:
                if not msg.startswith("optnav"):
                    msg = f"optnav: {record.levelname.lower()}: {msg}"
                stream = sys.stderr
            else:
                stream = sys.stdout
            stream.write(msg + "\n")
            stream.flush()
        except BrokenPipeError:
            raise
        except Exception:
            self.handleError(record)


def verbosity_level(verbose: int, quiet: int) -> int:
    """The ``optnav`` logger's level for ``-v`` / ``-q`` counts: INFO by default, ``-v`` DEBUG,
    ``-q`` WARNING (no progress bars or status lines), ``-qq`` ERROR."""
    return {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO}.get(max(min(verbose - quiet, 1), -2), logging.DEBUG)


def configure_logging(verbose: int = 0, quiet: int = 0) -> None:
    """Send the ``optnav`` loggers to the console at the level of ``-v`` / ``-q`` (one handler,
    however often it is called). The library itself only logs: without this, its INFO lines
    are silent, as for any library."""
    root = logging.getLogger("optnav")
    for h in [h for h in root.handlers if isinstance(h, _ConsoleHandler)]:
        root.removeHandler(h)
    root.addHandler(_ConsoleHandler())
    root.setLevel(verbosity_level(verbose, quiet))


class _Version(argparse.Action):
    """``--version``: computed only when asked (it may run git)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from optnav.provenance import code_version

        print(f"optnav {code_version()}")
        parser.exit(0)


def _fail(message: str) -> None:
    first = " ".join(str(message).split())  # one line, whatever the message held
    print(f"optnav: error: {first}", file=sys.stderr)
    raise SystemExit(EXIT_BAD_INPUT)


# --------------------------------------------------------------------------- run


def _load(args) -> Any:
    from optnav.scenario import load_scenario

    overrides = list(args.set or [])
    if getattr(args, "seed", None) is not None:
        overrides.append(f"seed={args.seed}")
    return load_scenario(args.scenario, overrides)


def cmd_run(args) -> int:
    from optnav.navigators import controller_factory
    from optnav.experiments import check_waypoints, get_experiment, run_experiment
    from optnav.files import check_out_dir

    scenario = _load(args)
    get_experiment(scenario.experiment.kind)
    controller_factory(scenario.controller.kind)  # import errors before any output
    waypoints = None
    if args.waypoints is not None:
        from optnav.files import read_waypoints_csv

        waypoints = read_waypoints_csv(args.waypoints)
        check_waypoints(scenario, waypoints, f"--waypoints '{args.waypoints}'")
    out = Path(args.out) if args.out is not None else Path("results") / Path(args.scenario).stem  # README's shorthand
    check_out_dir(out, "--out")
    if args.field_set is not None:
        return _run_field_set(args, out, waypoints)

    progress = scenario.sim.progress and not args.no_progress and log.isEnabledFor(logging.INFO)
    # all or nothing: written beside --out and moved into place at the end (optnav.experiments)
    metrics = run_experiment(scenario, out, progress, waypoints=waypoints, force=args.force)
    _print_summary(scenario, out, metrics)
    return 0


FIELD_SET_KEYS = ("paper_measure_mean_cm", "paper_measure_rows_mean_cm", "paper_measure_turns_mean_cm",
                  "paper_measure_weighted_mean_cm", "plants_run_over", "trials_completed", "trials_covered")


def _run_field_set(args, out: Path, waypoints) -> int:
    """``optnav run SCENARIO --field-set``: one run per candidate of the field set, then the spread."""
    import numpy as np

    from optnav.experiments import run_experiment
    from optnav.field_set import as_overrides, candidate_values, feasible, load_field_set
    from optnav.metrics import fmt_value
    from optnav.scenario import load_scenario

    data = load_field_set(args.field_set or None)
    base = list(args.set or []) + ([f"seed={args.seed}"] if args.seed is not None else [])
    # every candidate's scenario is built (and refused, one line) before anything runs
    scenarios = [(c["candidate"], load_scenario(args.scenario, as_overrides(candidate_values(data, c)) + base)) for c in feasible(data, args.field_set)]
    rows = []
    for k, sc in scenarios:
        m = run_experiment(sc, out / f"candidate_{k}", False, waypoints=waypoints, force=args.force)
        rows.append({"candidate": k, **{key: m.get(key) for key in FIELD_SET_KEYS}})
        log.info(f"  candidate {k}: " + ", ".join(f"{key} {fmt_value(m.get(key), missing='n/a')}" for key in FIELD_SET_KEYS))
    log.info(f"across the field set ({len(rows)} candidates, {args.scenario}): 5 / 50 / 95 % over candidates")
    for key in FIELD_SET_KEYS:
        v = np.array([r[key] for r in rows if isinstance(r[key], (int, float))], float)
        if len(v):
            q = np.percentile(v, [5, 50, 95])
            log.info(f"  {key:30s} {q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f}")
    from optnav.files import write_json

    write_json(out / "field_set_runs.json", {"field_set": str(args.field_set or "shipped"), "runs": rows})
    return 0


def _print_summary(scenario: Scenario, out: Path, metrics: dict[str, Any]) -> None:
    from optnav.metrics import fmt_value

    keys = (
        "paper_measure_mean_cm", "paper_measure_rows_mean_cm", "paper_measure_turns_mean_cm",
        "paper_measure_weighted_mean_cm", "true_vs_recording_mean_cm",
        "lateral_error_mean_cm", "lateral_error_rows_mean_cm", "lateral_error_turns_mean_cm",
        "lateral_error_max_cm", "crop_contacts", "plants_touched", "plants_run_over", "route_completed", "route_covered", "distance_m", "sim_time_s", "wall_time_s",
    )
    # the controller's own name (a plug-in's `name`, not the file it came from)
    log.info(f"scenario '{scenario.name}' (seed {scenario.seed}, controller {metrics.get('controller') or scenario.controller.kind})")
    for k in keys:
        if k in metrics:
            log.info(f"  {k:30s} {fmt_value(metrics[k], missing='n/a')}")
    files = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
    log.info(f"results written to {out.resolve()}/ ({', '.join(files)})")


# --------------------------------------------------------------------------- scenarios


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, (list, tuple)):
        if any(isinstance(x, dict) for x in v):
            return "[" + ", ".join("{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in d.items()) + " }" for d in v) + "]"
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def scenario_toml(scenario: Scenario) -> str:
    """Every key of ``scenario`` with its value, as TOML with each key's description as a comment.

    Keys whose value is unset (None) are written commented out, since TOML has no null.
    """
    from pydantic import BaseModel

    lines: list[str] = []

    def emit(model: BaseModel, prefix: str) -> None:
        fields = type(model).model_fields
        subs = []
        for name, info in fields.items():
            value = getattr(model, name)
            if isinstance(value, BaseModel):
                subs.append((name, value))
                continue
            dumped = model.model_dump(mode="json", include={name})[name]
            comment = f"  # {info.description}" if info.description else ""
            if dumped is None:
                lines.append(f"# {name} = (unset){comment}")
            else:
                lines.append(f"{name} = {_toml_value(dumped)}{comment}")
        for name, sub in subs:
            key = f"{prefix}.{name}" if prefix else name
            lines.append("")
            lines.append(f"[{key}]")
            emit(sub, key)

    emit(scenario, "")
    return "\n".join(lines) + "\n"


def cmd_scenarios(args) -> int:
    from optnav.scenario import builtin_dict, builtin_names, load_scenario

    if args.show:
        print(scenario_toml(load_scenario(args.show, list(args.set or []))), end="")
        return 0
    names = builtin_names()
    width = max((len(n) for n in names), default=0)
    for n in names:
        desc = builtin_dict(n).get("description", "")
        print(f"{n:{width}s}  {desc}")
    return 0


# --------------------------------------------------------------------------- bench


def cmd_bench(args) -> int:
    from optnav.bench import BENCHES, DESCRIPTIONS
    from optnav.metrics import fmt_value

    if args.name not in BENCHES:
        raise ConfigError(f"unknown benchmark '{args.name}'; valid: {', '.join(BENCHES)}")
    if importlib.util.find_spec(BENCHES[args.name]) is None:
        raise ConfigError(f"benchmark '{args.name}' is not available yet (module {BENCHES[args.name]} is missing)")
    mod = importlib.import_module(BENCHES[args.name])
    p = _Parser(prog=f"optnav bench {args.name}", description=DESCRIPTIONS.get(args.name, ""))
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    mod.add_arguments(p)
    bargs = p.parse_args(args.bench_args)
    result = mod.run(bargs)
    if bargs.json:
        from optnav.files import jsonable

        print(json.dumps(jsonable(result), sort_keys=True))
    else:
        for k, v in result.items():
            print(f"{k:28s} {fmt_value(v, missing='n/a')}")
    return 0


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    from optnav.bench import BENCHES, DESCRIPTIONS

    parser = _Parser(
        prog="optnav",
        description="Optimization-centric navigation of Ackermann robots between crop rows "
        "(Mwitta & Rains 2024 reproduced and extended).",
        epilog="Bad input exits with code 2 and one line on stderr. `optnav COMMAND --help` for details.",
    )
    parser.add_argument("--version", action=_Version, help="print the version (package + git commit) and exit")
    # own dests: sub-commands have options named --quiet of their own
    add_verbosity(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_SubParser)

    p = sub.add_parser(
        "run",
        help="run a scenario (built-in name or TOML file) and write metrics, log and plots to --out",
        description="Run SCENARIO's experiment (scenario.experiment.kind, default 'single': one episode) and "
        "write DIR/metrics.json, DIR/log.parquet (per tick), DIR/trajectory.png/.pdf and, for the "
        "reference driver, DIR/waypoints.csv.",
    )
    p.add_argument("scenario", help="built-in scenario name (see `optnav scenarios`) or path to a .toml file")
    p.add_argument("--out", default=None, metavar="DIR", help="results folder: new or empty (the run is written beside it and moved into place when it finishes; default results/SCENARIO, the name or the TOML file's stem)")
    p.add_argument("--force", action="store_true", help="replace an earlier run in --out (kept until the new run has finished)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override any key, e.g. --set field.row_length=8 (repeatable)")
    p.add_argument("--seed", type=int, default=None, help="override the scenario seed")
    p.add_argument("--waypoints", default=None, metavar="CSV", help="recorded waypoint file (time,lat,lon,fix_quality) for GPS navigators")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--field-set", nargs="?", const="", default=None, metavar="JSON",
                   help="run across the calibrated field set: once per candidate (its values over the scenario and --set) into "
                        "--out/candidate_<k>/, then the spread of the headline numbers (default file: optnav/scenarios/field_set.json)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios, or --show NAME to print every key with its value",
        description="List built-in scenarios with their descriptions. --show NAME prints the merged scenario "
        "(defaults ← TOML ← --set) as TOML, every key with its description.",
    )
    p.add_argument("--show", metavar="NAME", default=None, help="built-in name or .toml path to print in full")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override before showing")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser(
        "bench",
        help=f"speed benchmarks ({', '.join(BENCHES)}); `optnav bench NAME --help` for options",
        description="Benchmarks: " + "; ".join(f"{k}: {v}" for k, v in DESCRIPTIONS.items())
        + ". Options after NAME go to the benchmark (e.g. --json).",
    )
    p.add_argument("name", metavar="NAME", help=f"one of: {', '.join(BENCHES)}")
    p.add_argument("bench_args", nargs=argparse.REMAINDER, help="benchmark options, e.g. --json")
    p.set_defaults(func=cmd_bench)

    for modname in PLUGINS:
        try:
            present = importlib.util.find_spec(modname) is not None
        except ModuleNotFoundError:  # a parent package is missing
            present = False
        if present:
            importlib.import_module(modname).register(sub)
    return parser


def os_error_line(exc: OSError) -> str:
    """One line for an OS error at the command line: ``cannot write 'PATH': No space left on
    device`` (ENOSPC, EROFS, EACCES, ELOOP, ENAMETOOLONG, …). The path is shown with any byte
    that is not UTF-8 escaped (a name from a foreign file system prints as ``\\xe9``)."""
    import errno
    import os

    what = "cannot write" if exc.errno in (errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EFBIG) else "cannot access"
    # the C library's words for the errno (pyarrow's strerror wraps them: "Error writing bytes … [errno 28] …")
    why = os.strerror(exc.errno) if exc.errno else (exc.strerror or str(exc) or type(exc).__name__)
    name = exc.filename if exc.filename is not None else ""
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    shown = str(name).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace") if name else ""
    return f"{what} '{shown}': {why}" if shown else f"{why} ({type(exc).__name__})"


def _sigterm(signum, frame) -> None:  # noqa: ARG001 - the signal module's signature
    """SIGTERM (a scheduler's stop, `kill PID`) ends the run as Ctrl-C does: the staged folder
    is removed, the earlier output kept, ``optnav: interrupted`` and exit code 143."""
    raise _Terminated()


class _Terminated(KeyboardInterrupt):
    """The KeyboardInterrupt that SIGTERM raises (exit code 128 + 15)."""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _sigterm)
    else:  # signal handlers are the main thread's; a caller in another thread keeps its own
        previous = None
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str]) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        configure_logging(args.log_verbose, args.log_quiet)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return EXIT_BAD_INPUT
        rc = args.func(args)
        return int(rc or 0)
    except ConfigError as exc:
        _fail(str(exc))
    except ModuleNotFoundError as exc:
        if exc.name not in OPTIONAL_MODULES:
            raise
        _fail(f"this needs {exc.name}, which is not installed: {OPTIONAL_MODULES[exc.name]}")
    except KeyboardInterrupt as exc:
        print("optnav: interrupted" + (" (SIGTERM)" if isinstance(exc, _Terminated) else ""), file=sys.stderr)
        return 143 if isinstance(exc, _Terminated) else 130
    except BrokenPipeError:  # `optnav ... | head`: the reader left; results are already on disk
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a full or read-only disk, no permission, a symlink loop: one line, exit 2
        log.debug("OS error", exc_info=True)
        _fail(os_error_line(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
