"""The experiments ``optnav run`` runs, by ``scenario.experiment.kind`` (the table: :data:`optnav.scenario.EXPERIMENTS`).

:func:`run_experiment` is how a run reaches its folder, whichever the experiment: all or
nothing. The experiment writes into a fresh folder beside ``out_dir``
(:func:`optnav.files.staged_dir`), which becomes ``out_dir`` only when the experiment has
finished. A run that fails, is interrupted or is killed leaves the earlier ``out_dir`` exactly
as it was, and no file of a new run ever sits beside an old run's metrics (stale ``trial_*`` or
``recording/`` of a longer earlier run included). A folder holding another run is refused
unless ``force``; one holding anything else — a run beside files no run wrote (a ``notes.txt``),
named in the message — is refused always: ``force`` replaces only the files the earlier run lists
in its manifest (:data:`RUN_MANIFEST`), never another file. Two runs into one folder: the second is refused with the first one's pid.
"""

from __future__ import annotations

import inspect
import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.config import ConfigError
from optnav.files import METRIC_DIGITS, exclusive_lock, stale_stages, staged_dir, write_json
from optnav.provenance import code_version, scenario_hash
from optnav.scenario import EXPERIMENTS

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

MAX_RECORDING_OFFSET = 100.0
"""How far [m] beyond the field's headlands a given recording may reach (multipath jumps are metres)."""
RUN_MARKER = "metrics.json"  # every experiment writes it last, at the top of its folder


def get_experiment(kind: str):
    from optnav.navigators import resolve

    return resolve(EXPERIMENTS, kind, "experiment")


def check_waypoints(scenario: Scenario, waypoints, source: str = "--waypoints") -> None:
    """Refuse (ConfigError naming ``source``) a recording that ``scenario`` would not follow — its
    experiment takes none, or (``single``) its controller follows none — or one that lies more
    than :data:`MAX_RECORDING_OFFSET` from its field (after the path builder's own checks).
    ``waypoints``: a table with lat, lon [deg]."""
    from optnav.navigators import controller_factory
    from optnav.sim2d.field import field_geometry

    kind = scenario.experiment.kind
    if "waypoints" not in inspect.signature(get_experiment(kind)).parameters:
        raise ConfigError(f"{source}: scenario '{scenario.name}' runs experiment '{kind}', which follows no recorded path")
    if kind == "single":  # the experiment that hands the recording to scenario.controller
        ctrl = scenario.controller.kind
        if not getattr(controller_factory(ctrl), "follows_waypoints", False):
            raise ConfigError(
                f"{source}: controller '{ctrl}' of scenario '{scenario.name}' follows no recorded path "
                "(the GPS ones do: gps, stanley, hybrid, nmpc, ltv_mpc)"
            )
    from optnav.planners.global_path import GlobalPath

    field = field_geometry(scenario.field)
    GlobalPath.from_waypoints(waypoints, field.geo, scenario.navigation.path)  # the recording's own faults first
    latlon = np.column_stack([np.asarray(waypoints["lat"], float), np.asarray(waypoints["lon"], float)])
    off = field.distance_from(latlon)
    i = int(np.argmax(off))
    if off[i] > MAX_RECORDING_OFFSET:
        far = f"{off[i] / 1000:,.1f} km" if off[i] >= 1000 else f"{off[i]:.0f} m"
        raise ConfigError(
            f"{source}: fix {i + 1} ({latlon[i, 0]:.6f}, {latlon[i, 1]:.6f}) lies {far} outside the field at "
            f"({scenario.field.origin_lat:.6f}, {scenario.field.origin_lon:.6f}); a recording must stay within "
            f"{MAX_RECORDING_OFFSET:.0f} m of it (wrong file, or wrong field.origin_lat/lon?)"
        )


RUN_MANIFEST = ".optnav-run.json"
"""Written last into every run folder: the relative path of every file the run wrote. What
``--force`` may replace is exactly this list; anything else in the folder is the user's."""
# what a run of an optnav without the manifest wrote at the top of its folder (the experiments' names)
LEGACY_RUN_NAMES = frozenset({
    RUN_MARKER, "log.parquet", "events.json", "scenario.json", "trajectory.png", "trajectory.pdf", "waypoints.csv",
    "recording", "recording_check.json", "table.md", "table.csv", "plants_touched.json",
})
LEGACY_RUN_GLOBS = ("trial_*", "figure1[23]*", "gps*", "tracker_lateral_error*")


def run_files(folder: str | Path) -> list[str]:
    """Every file under ``folder`` as a POSIX path relative to it (the manifest's entries)."""
    root = Path(folder)
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() or p.is_symlink())


def foreign_entries(out_dir: str | Path) -> list[str]:
    """What in the run folder ``out_dir`` optnav did not write, relative to it.

    With the run's manifest (:data:`RUN_MANIFEST`): every file it does not list. An earlier
    run without one: every top-level entry that is not an experiment's name
    (:data:`LEGACY_RUN_NAMES`, :data:`LEGACY_RUN_GLOBS`) or a folder of trials (one holding a
    ``metrics.json``). A manifest that cannot be read lists nothing: every file is foreign.
    """
    import fnmatch

    out = Path(out_dir)
    manifest = out / RUN_MANIFEST
    if manifest.is_file():
        try:
            listed = set(json.loads(manifest.read_text()).get("files", []))
        except (OSError, ValueError, AttributeError):
            listed = set()
        return [f for f in run_files(out) if f != RUN_MANIFEST and f not in listed]
    foreign = []
    for p in sorted(out.iterdir()):
        if p.name in LEGACY_RUN_NAMES or any(fnmatch.fnmatch(p.name, g) for g in LEGACY_RUN_GLOBS):
            continue
        if p.is_dir() and not p.is_symlink() and next(p.rglob(RUN_MARKER), None) is not None:
            continue  # a tracker's arm folder (out/<tracker>/trial_<i>/metrics.json)
        foreign.append(p.name)
    return foreign


def _shown(names: list[str], n: int = 3) -> str:
    return ", ".join(names[:n]) + (f", … ({len(names)} in all)" if len(names) > n else "")


def check_out_folder(out_dir: str | Path, force: bool = False) -> None:
    """Refuse (:class:`ConfigError`) an ``out_dir`` that holds a run, unless ``force``, or holds
    anything that is not a run, or a run beside files that no run wrote (named in the message:
    ``force`` replaces only what optnav wrote); a missing or empty folder is fine."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out '{out}' exists and is not a directory")
    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:  # the run replaces its folder whole
        raise ConfigError(f"--out '{out}' is the current folder or holds it; choose a folder inside it, e.g. --out results/run")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if not entries:
        return
    if RUN_MARKER not in entries:
        raise ConfigError(
            f"--out '{out}' holds files that are not an optnav run ({_shown(entries)}); "
            "choose a new or empty folder (--force replaces only an earlier run)"
        )
    foreign = foreign_entries(out)
    if foreign:
        raise ConfigError(
            f"--out '{out}' holds an earlier run and files no optnav run wrote ({_shown(foreign)}); "
            "move them out or choose another folder (--force replaces only what optnav wrote)"
        )
    if not force:
        raise ConfigError(
            f"--out '{out}' holds an earlier run ({RUN_MARKER}, {len(entries)} entries); "
            "choose another folder, or --force to replace it (the new run replaces it only when it finishes)"
        )


def run_experiment(scenario: Scenario, out_dir: str | Path, progress: bool = False, *, waypoints=None, force: bool = False) -> dict[str, Any]:
    """Run ``scenario.experiment.kind`` for ``scenario`` into ``out_dir``, all or nothing; returns its metrics.

    ``force`` replaces a folder that holds an earlier run (see the module docstring). The
    folder is locked for the run (``.<name>.lock`` beside it); stale staged folders of killed
    runs into the same folder are deleted under that lock.
    """
    from optnav.figures.background import drawing

    out = Path(out_dir)
    experiment = get_experiment(scenario.experiment.kind)
    kwargs = {"waypoints": waypoints} if waypoints is not None else {}
    check_out_folder(out, force)  # before the lock file is made: a refused run writes nothing
    real = out.resolve()  # a symlinked --out: stage and rename beside the folder it names
    with exclusive_lock(real.parent / f".{real.name}.lock", f"--out '{out}'"):
        check_out_folder(out, force)  # again: another run may have finished into it meanwhile
        for stale in stale_stages(real):  # under the lock no live run owns them
            shutil.rmtree(stale, ignore_errors=True)
        with staged_dir(real, replace=force) as stage:
            # the figures drawn in a worker beside the simulation, all finished when this closes
            with drawing(bool(scenario.experiment.plots)):
                experiment(scenario, stage, progress, **kwargs)
            metrics = finish_metrics(scenario, stage)
            write_json(stage / RUN_MANIFEST, {"files": run_files(stage)})  # last: what --force may replace
            check_out_folder(out, force)  # a file put into --out during the run is not replaced with it
    return metrics


def finish_metrics(scenario: Scenario, out_dir: str | Path) -> dict[str, Any]:
    """The last step of every run: each ``metrics.json`` under ``out_dir`` rewritten with floats to
    :data:`~optnav.files.METRIC_DIGITS` significant digits, the top one with ``code_version`` and
    ``scenario_hash`` (:mod:`optnav.provenance`) and ``seed`` = the run's scenario seed (what
    ``--seed`` and a sweep table's ``seed`` say; each trial's own seed stays in its file, never a
    mean of seeds); returns the top one as written.

    Here, not in each experiment, so every key any experiment writes is treated alike.
    """
    out = Path(out_dir)
    top = out / RUN_MARKER
    for path in sorted(out.rglob(RUN_MARKER), key=lambda p: len(p.parts), reverse=True):  # the top one last
        data = json.loads(path.read_text())
        if path == top:
            data["code_version"] = code_version()
            data["scenario_hash"] = scenario_hash(scenario.to_json_dict())
            data["seed"] = int(scenario.seed)
        write_json(path, data, digits=METRIC_DIGITS)
    return json.loads(top.read_text())
