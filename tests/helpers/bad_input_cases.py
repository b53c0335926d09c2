"""The bad-input campaigns of issues 15 and 30 as data: every case is a command line that must be
refused with exit code 2 and one line ``optnav: error: …`` naming the key or option, before
anything is written (or, for a fault mid-run, with every earlier file intact). Used by ``tests/cli/test_bad_input.py`` (in-process) and by
``tests/helpers/bad_input_campaign.py`` (subprocess, the before → after table).

``make_fixtures(tmp)`` writes the input files the cases read; placeholders ``{name}`` in a
case's argv are replaced by ``str(fixtures[name])``. ``OUT`` is the folder/file a case would
write to: it must not exist afterwards. A case's ``fault`` names an injector of :data:`FAULTS`
(a full disk at a writer, a missing optional module), applied in the process before the command
runs (:func:`injected`).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from repo_paths import CRDLD

CRDLD_VAL = CRDLD / "val"


@dataclass(frozen=True)
class Case:
    id: str
    cls: str  # the class of case (one parametrised test each)
    argv: tuple[str, ...]
    needle: str  # the key / option the one-line message must name
    needs: tuple[str, ...] = ()  # fixtures beyond the cheap ones ("dataset", "crdld", "torch")
    timeout: float = 120.0  # subprocess limit for the campaign's "before" runs
    expect: str = "refuse"  # or "accept": the input is fine once read right (tested on its own)
    fault: str = ""  # a FAULTS injector applied before the command runs
    signal: str = ""  # "TERM": the command is sent SIGTERM once its staged folder appears
    expect_rc: int = 2  # the exit code of a clean refusal (143: SIGTERM)
    may_leave: str = ""  # a folder (relative to the campaign's) the case may leave files in: a sweep's resume point


def _c(id, cls, argv, needle, needs=(), timeout=120.0, expect="refuse", fault="", signal="", expect_rc=2, may_leave=""):
    return Case(id, cls, tuple(argv), needle, tuple(needs), timeout, expect, fault, signal, expect_rc, may_leave)


RUN = ("run", "default", "--out", "{OUT}", "--no-progress")
SHOW = ("scenarios", "--show", "default")
BIG_FIELD = ("--set", "field.n_plots=500", "--set", "field.rows_per_plot=64", "--set", "field.row_length=2000")
MID_FIELD = ("--set", "field.n_plots=48", "--set", "field.row_length=500", "--set", "route.n_paths=191")

CASES: list[Case] = [
    # ---- scenario keys: strict types (no str → number, bool → int coercion) ------------------------
    _c("set-str-as-number", "types", [*RUN, "--set", 'field.row_length="10"'], "field.row_length"),
    _c("toml-str-as-number", "types", ["run", "{str_number_toml}", "--out", "{OUT}"], "field.row_length"),
    _c("set-bool-as-int", "types", [*RUN, "--set", "field.n_plots=true", "--set", "route.n_paths=2"], "field.n_plots"),
    _c("set-bool-as-float", "types", [*RUN, "--set", "terrain.roughness=true"], "terrain.roughness"),
    _c("set-int-as-bool", "types", [*RUN, "--set", "sim.progress=1"], "sim.progress"),
    _c("set-float-as-int", "types", [*RUN, "--set", "field.n_plots=2.0"], "field.n_plots"),
    _c("set-str-in-tuple", "types", [*RUN, "--set", 'ekf.gps.fix_qualities=["4"]'], "ekf.gps.fix_qualities"),
    _c("set-section-empty-table", "types", [*RUN, "--set", "field={}"], "field"),
    _c("set-section-table", "types", [*RUN, "--set", "field={row_length=50}"], "field"),
    _c("set-max-time-inf", "types", [*RUN, "--set", "sim.max_time=inf"], "sim.max_time"),
    _c("set-max-time-nan", "types", [*RUN, "--set", "sim.max_time=nan"], "sim.max_time"),
    _c("seed-too-big", "types", [*RUN, "--seed", "99999999999"], "seed"),
    # ---- scenario / sweep files: encoding and nesting ---------------------------------------------
    _c("toml-not-utf8", "files", ["run", "{latin1_toml}", "--out", "{OUT}"], "UTF-8"),
    _c("toml-deep-arrays", "files", ["run", "{deep_array_toml}", "--out", "{OUT}"], "nested"),
    _c("toml-deep-tables", "files", ["run", "{deep_table_toml}", "--out", "{OUT}"], "nested"),
    _c("set-deep-value", "files", [*RUN, "--set", "x=" + "[" * 3000 + "]" * 3000], "nested"),
    _c("toml-is-a-folder", "files", ["run", "{folder_toml}", "--out", "{OUT}"], "folder_toml.toml"),
    _c("sweep-not-utf8", "files", ["sweep", "{latin1_toml}", "--out", "{OUT}", "--no-progress"], "UTF-8"),
    # ---- sizes a scenario or sweep gives (bound in the message) -----------------------------------
    _c("field-too-large", "sizes", [*RUN, *BIG_FIELD], "field.n_plots", timeout=60),
    _c("route-samples", "sizes", [*RUN, *MID_FIELD, "--set", "route.resolution=0.002"], "route.resolution", timeout=60),
    _c("plants", "sizes", [*RUN, *MID_FIELD, "--set", "field.plant_spacing=0.011"], "field.plant_spacing", timeout=60),
    _c("weeds", "sizes", [*RUN, *MID_FIELD, "--set", "field.weed_density=200"], "field.weed_density", timeout=60),
    _c("dwa-candidates", "sizes", [*RUN, "--set", "dwa.v_samples=4096", "--set", "dwa.steer_samples=65536"], "dwa.steer_samples"),
    _c("sweep-seeds-huge", "sizes", ["sweep", "{sweep_seeds_toml}", "--out", "{OUT}", "--no-progress"], "seeds", timeout=60),
    _c("sweep-random-huge", "sizes", ["sweep", "{sweep_random_toml}", "--out", "{OUT}", "--no-progress"], "random.n", timeout=60),
    _c("sweep-grid-huge", "sizes", ["sweep", "{sweep_grid_toml}", "--out", "{OUT}", "--no-progress"], "runs", timeout=60),
    _c("sweep-grid-duplicate", "sizes", ["sweep", "{sweep_dup_toml}", "--out", "{OUT}", "--no-progress"], "pure_pursuit.lookahead"),
    _c("sweep-workers-0", "sizes", ["sweep", "{sweep_ok_toml}", "--out", "{OUT}", "--workers", "0"], "--workers"),
    _c("sweep-workers-huge", "sizes", ["sweep", "{sweep_ok_toml}", "--out", "{OUT}", "--workers", "100000"], "--workers", timeout=60),
    # ---- optnav run --waypoints ---------------------------------------------------------------------
    _c("waypoints-vision", "waypoints", ["run", "paper-vision", "--out", "{OUT}", "--waypoints", "{good_csv}", "--no-progress"], "--waypoints"),
    _c("waypoints-unused", "waypoints", [*RUN, "--waypoints", "{good_csv}"], "--waypoints"),
    _c("waypoints-far", "waypoints", ["run", "paper-gps", "--out", "{OUT}", "--waypoints", "{far_csv}", "--no-progress",
                                      "--set", "experiment.trials=1", "--set", "route.n_paths=1"], "km", timeout=60),
    # ---- optnav sweep: --out and --scheduler --------------------------------------------------------
    _c("sweep-out-is-file", "sweep", ["sweep", "{sweep_ok_toml}", "--out", "{a_file}", "--no-progress"], "--out"),
    _c("sweep-out-under-file", "sweep", ["sweep", "{sweep_ok_toml}", "--out", "{a_file}/sub", "--no-progress"], "--out"),
    _c("sweep-out-read-only", "sweep", ["sweep", "{sweep_ok_toml}", "--out", "{read_only}/out", "--no-progress"], "--out"),
    _c("sweep-scheduler-malformed", "sweep", ["sweep", "{sweep_ok_toml}", "--out", "{OUT}", "--scheduler", "tcp://no port here", "--no-progress"], "--scheduler", timeout=60),
    _c("sweep-scheduler-unreachable", "sweep", ["sweep", "{sweep_ok_toml}", "--out", "{OUT}", "--scheduler", "tcp://127.0.0.1:9", "--no-progress"], "--scheduler", timeout=60),
    _c("run-out-under-file", "sweep", [*RUN[:3], "{a_file}/sub"], "--out"),
    # ---- optnav perception train ---------------------------------------------------------------------
    _c("train-batch-0", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--batch", "0", "--quiet"], "--batch", ("dataset",)),
    _c("train-threads-0", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--threads", "0", "--quiet"], "--threads", ("dataset",)),
    _c("train-size-0x0", "train", ["perception", "train", "--dataset", "crdld", "--out", "{OUT}.pt", "--size", "0x0", "--quiet"], "--size"),
    _c("train-size-odd", "train", ["perception", "train", "--dataset", "crdld", "--out", "{OUT}.pt", "--size", "100x100", "--depth", "4", "--quiet"], "--size"),
    _c("train-min-scale-0", "train", ["perception", "train", "--dataset", "crdld", "--out", "{OUT}.pt", "--min-scale", "0", "--quiet"], "--min-scale"),
    _c("train-aug-masks-lines-synthetic", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--aug-masks", "lines", "--quiet", "--epochs", "1"], "--aug-masks", ("dataset",)),
    _c("train-centre-without-lines", "train", ["perception", "train", "--dataset", "crdld", "--out", "{OUT}.pt", "--centre", "0.3", "--quiet"], "--centre"),
    _c("train-centre-above-1", "train", ["perception", "train", "--dataset", "crdld", "--out", "{OUT}.pt", "--aug-masks", "lines", "--centre", "2", "--quiet"], "--centre"),
    _c("train-patience-negative", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--patience", "-1", "--quiet", "--epochs", "1"], "--patience", ("dataset",)),
    _c("train-epochs-0", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--epochs", "0", "--quiet"], "--epochs", ("dataset",)),
    _c("train-lr-0", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--lr", "0", "--quiet", "--epochs", "1"], "--lr", ("dataset",)),
    _c("train-out-unwritable", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{a_file}/w.pt", "--quiet", "--epochs", "1"], "--out", ("dataset",)),
    _c("train-out-is-folder", "train", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{a_folder}", "--quiet", "--epochs", "1"], "--out", ("dataset",)),
    _c("dataset-n-huge", "train", ["perception", "dataset", "--out", "{OUT}", "--n", "1000000000", "--quiet"], "--n", timeout=30),
    # ---- optnav perception eval: the data it reads ---------------------------------------------------
    _c("eval-bad-dataset-json", "eval", ["perception", "eval", "{bad_json_dataset}"], "dataset.json", ("dataset",)),
    _c("eval-checkpoint-missing-keys", "eval", ["perception", "eval", "{dataset}", "--weights", "{keyless_ckpt}"], "keyless.pt", ("dataset", "torch")),
    _c("eval-limit-negative", "eval", ["perception", "eval", "{dataset}", "--limit", "-1"], "--limit", ("dataset",)),
    _c("eval-limit-0", "eval", ["perception", "eval", "{dataset}", "--limit", "0"], "--limit", ("dataset",)),
    _c("eval-mask-grey", "eval", ["perception", "eval", "{grey_mask_dataset}"], "mask", ("dataset",)),
    _c("eval-mask-0-1", "eval", ["perception", "eval", "{mixed_mask_dataset}"], "mask", ("dataset",), expect="accept"),
    _c("eval-truncated-jpeg", "eval", ["perception", "eval", "{truncated_crdld}", "--dataset", "crdld"], "truncated", ("crdld",), expect="accept"),
    _c("eval-more-images", "eval", ["perception", "eval", "{extra_images_dataset}"], "dataset.json", ("dataset",)),
    # ---- optnav bench: every size bounded -----------------------------------------------------------
    _c("bench-mpc-rows-0", "bench", ["bench", "mpc", "--rows", "0"], "--rows"),
    _c("bench-mpc-control-dt-negative", "bench", ["bench", "mpc", "--control-dt", "-1"], "--control-dt", timeout=30),
    _c("bench-mpc-horizon-0", "bench", ["bench", "mpc", "--horizon", "0"], "--horizon"),
    _c("bench-mpc-row-length-huge", "bench", ["bench", "mpc", "--row-length", "1e9"], "--row-length", timeout=30),
    _c("bench-perception-threads-negative", "bench", ["bench", "perception", "--threads", "-1"], "--threads"),
    _c("bench-perception-frames-huge", "bench", ["bench", "perception", "--frames", "1000000000"], "--frames", timeout=30),
    _c("bench-dwa-obstacles-huge", "bench", ["bench", "dwa", "--obstacles", "1000000000"], "--obstacles", timeout=60),
    _c("bench-dwa-samples-huge", "bench", ["bench", "dwa", "--samples", "1000000000"], "--samples", timeout=60),
    _c("bench-dwa-horizon-negative", "bench", ["bench", "dwa", "--horizon", "-1"], "--horizon"),
    _c("bench-sim-row-length-negative", "bench", ["bench", "sim", "--row-length", "-5"], "--row-length"),
    _c("bench-sim-repeats-0", "bench", ["bench", "sim", "--repeats", "0"], "--repeats"),
    # ---- issue 30: nothing a user keeps is touched ---------------------------------------------------
    _c("run-force-notes", "keep", [*RUN[:3], "{run_with_notes}", "--force", "--no-progress"], "notes.txt"),
    _c("run-force-sweep-results", "keep", [*RUN[:3], "{run_with_sweep}", "--force", "--no-progress"], "results.parquet"),
    _c("sweep-into-run", "keep", ["sweep", "{sweep_ok_toml}", "--out", "{a_run}", "--no-progress"], "holds an optnav run"),
    _c("dataset-into-dataset", "keep", ["perception", "dataset", "--out", "{dataset}", "--n", "2", "--quiet"], "is not empty", ("dataset",)),
    # ---- issue 30: a full disk, one line, earlier output intact (simulated at the writer) ------------
    _c("full-disk-run", "disk", [*RUN], "': No space left on device", fault="enospc-parquet"),
    _c("full-disk-run-force", "disk", [*RUN[:3], "{a_run}", "--force", "--no-progress"], "': No space left on device", fault="enospc-parquet"),
    _c("full-disk-train", "disk", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{a_checkpoint}",
                                   "--epochs", "1", "--depth", "1", "--width", "2", "--quiet"], "': No space left on device", ("dataset",),
       fault="enospc-torch-save"),
    _c("full-disk-dataset", "disk", ["perception", "dataset", "--out", "{OUT}", "--n", "4", "--quiet"], "': No space left on device",
       fault="enospc-third-image"),
    # ---- issue 30: paths the OS refuses --------------------------------------------------------------
    _c("out-symlink-loop", "paths", [*RUN[:3], "{symlink_loop}", "--no-progress"], "symlink loop"),
    _c("out-under-symlink-loop", "paths", [*RUN[:3], "{symlink_loop}/sub", "--no-progress"], "symlink loop"),
    _c("out-not-utf8", "paths", [*RUN[:3], "{not_utf8}", "--no-progress"], "not valid UTF-8"),
    _c("plot-read-only", "paths", ["plot", "{read_only}"], "DIR/figures"),
    _c("set-5000-digits", "paths", [*RUN, "--set", "field.n_plots=" + "9" * 5000], "cannot be read"),
    # ---- issue 30: the plug-in boundary --------------------------------------------------------------
    *[_c(f"plugin-{name.lower()}", "plugin", [*RUN, "--set", f"controller.kind={{badctl}}:{name}"], needle)
      for name, needle in (
          ("NanSteer", "Action.steer = nan"), ("NanSpeed", "Action.speed = nan"), ("InfMotor", "Action.motor = inf"),
          ("InfSteer", "Action.steer = -inf"), ("Nothing", "returned NoneType None"), ("Dict", "returned dict"),
          ("Tup", "returned tuple"), ("StrSpeed", "Action.speed = 'fast'"), ("Boom", "raised at tick 3"),
          ("Ctor", "failed to build"), ("Odd", "config_model must be a subclass of optnav.config.Section"),
      )],
    # ---- issue 30: checked at load -------------------------------------------------------------------
    _c("weights-not-a-checkpoint", "load", ["run", "paper-vision", "--out", "{OUT}", "--no-progress", "--set", "perception.mode=unet",
                                            "--set", "perception.weights={a_file}"], "perception.weights"),
    _c("weights-missing", "load", ["run", "paper-vision", "--out", "{OUT}", "--no-progress", "--set", "perception.weights=/no/such.pt"], "perception.weights"),
    _c("error-model-not-json", "load", ["run", "paper-vision", "--out", "{OUT}", "--no-progress", "--set", "perception.error_model={a_file}"], "perception.error_model"),
    _c("tune-dry-run-bad-metric", "load", ["tune", "{tune_bad_metric_toml}", "--dry-run"], "lateral_eror_mean_cm", timeout=120),
    _c("perception-alone", "load", ["perception"], "perception needs a command"),
    _c("bench-perception-no-onnx", "load", ["bench", "perception", "--frames", "2"], "optnav[vision]", ("torch",), fault="no-onnx", timeout=300),
    _c("eval-pickled-object", "load", ["perception", "eval", "{dataset}", "--weights", "{pickled_ckpt}"], "pickled.pt", ("dataset", "torch")),
    # ---- issue 30, second pass: the lost-fix wait's keys, the perception modes' registry, a removed key
    _c("lost-fix-negative-wait", "load", [*RUN, "--set", "navigation.lost_fix.wait_timeout=-1"], "navigation.lost_fix.wait_timeout"),
    _c("lost-fix-bad-policy", "load", [*RUN, "--set", 'navigation.lost_fix.policy="stop"'], "navigation.lost_fix.policy"),
    _c("lost-fix-zero-gps-timeout", "load", [*RUN, "--set", "navigation.lost_fix.gps_timeout=0"], "navigation.lost_fix.gps_timeout"),
    _c("perception-mode-unknown", "load", [*RUN, "--set", 'perception.mode="lidar"'], "perception.mode"),
    _c("reference-lookahead-gain-removed", "load", [*RUN, "--set", "reference.lookahead_gain=0.5"], "reference.lookahead_gain"),
    # ---- issue 30, third pass: the rest of the audit's list ------------------------------------------
    _c("bench-perception-no-torch", "no-extra", ["bench", "perception", "--frames", "2"], "optnav[vision]", fault="no-torch", timeout=120),
    _c("train-no-torch", "no-extra", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{OUT}.pt", "--quiet",
                                  "--epochs", "1"], "optnav[vision]", ("dataset",), fault="no-torch"),
    _c("gpx-far-library", "library", ["--library", "gpx-far"], "km from the field"),
    _c("gpx-not-xml-library", "library", ["--library", "gpx-not-xml"], "is not valid XML"),
    _c("waypoints-csv-far-library", "library", ["--library", "csv-far"], "km"),
    _c("sigterm-run-staged", "signal", [*RUN[:3], "{OUT}", "--no-progress", "--set", "field.row_length=30", "--set", "route.n_paths=4"],
       "interrupted (SIGTERM)", signal="TERM", expect_rc=143, timeout=180),
    _c("sigterm-run-force-staged", "signal", [*RUN[:3], "{a_run_copy}", "--force", "--no-progress", "--set", "field.row_length=30",
                                              "--set", "route.n_paths=4"], "interrupted (SIGTERM)", signal="TERM", expect_rc=143, timeout=180),
    # a real full disk (a tmpfs the campaign mounts in its own mount namespace; skipped where it cannot)
    _c("tmpfs-run", "tmpfs", [*RUN[:3], "{full}/new_run", "--no-progress", "--set", "experiment.plots=false"], "': No space left on device"),
    _c("tmpfs-run-force", "tmpfs", [*RUN[:3], "{full}/a_run", "--force", "--no-progress", "--set", "field.row_length=30",
                                    "--set", "route.n_paths=4", "--set", "experiment.plots=false"], "': No space left on device"),
    _c("tmpfs-train", "tmpfs", ["perception", "train", "--data", "{dataset}", "--val", "{dataset}", "--out", "{full}/earlier.pt", "--force",
                                "--epochs", "1", "--depth", "2", "--width", "8", "--quiet"], "': No space left on device", ("dataset",)),
    _c("tmpfs-dataset", "tmpfs", ["perception", "dataset", "--out", "{full}/new_dataset", "--n", "40", "--quiet"], "': No space left on device"),
    _c("tmpfs-sweep-every-run-fails", "tmpfs", ["sweep", "{sweep_ok_toml}", "--out", "{full}/sweep", "--no-progress", "--workers", "1"],
       "': No space left on device", timeout=300, may_leave="full/sweep/"),
]


# ---------------------------------------------------------------------------------------- fixtures


def _write_csv(path: Path, latlon: np.ndarray) -> Path:
    lines = ["time,lat,lon,fix_quality"]
    lines += [f"{0.1 * i:.3f},{la:.10f},{lo:.10f},4" for i, (la, lo) in enumerate(latlon)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _tune_toml(name: str, n_paths: int, metric: str) -> str:
    """A small pure-pursuit tuning study on the default scenario (``metric`` its objective)."""
    return (f'name = "{name}"\nbase = "default"\nseeds = 1\nn_trials = 2\n[set]\n"route.n_paths" = {n_paths}\n"field.row_length" = 5\n'
            f'[space]\n"pure_pursuit.lookahead" = {{low = 0.5, high = 2.0}}\n[objective]\nmetric = "{metric}"\n')


def _sweep(path: Path, body: str) -> Path:
    path.write_text('name = "bad"\nbase = "default"\n' + body)
    return path


BAD_CONTROLLERS = '''
"""Plug-in controllers that break the boundary (issue 30's campaign)."""
import math
from optnav.messages import Action, Controller

class Base(Controller):
    name = "bad"
    needs_camera = False
    waypoints = None
    def __init__(self, scenario): self.k = 0
    def reset(self, ctx): self.k = 0

class NanSteer(Base):
    def step(self, obs): return Action(speed=0.5, steer=math.nan)
class NanSpeed(Base):
    def step(self, obs): return Action(speed=math.nan, steer=0.0)
class InfMotor(Base):
    def step(self, obs): return Action(motor=math.inf, steer=0.0)
class InfSteer(Base):
    def step(self, obs): return Action(motor=0.2, steer=-math.inf)
class Nothing(Base):
    def step(self, obs): return None
class Dict(Base):
    def step(self, obs): return {"speed": 1.0, "steer": 0.0}
class Tup(Base):
    def step(self, obs): return (0.5, 0.0)
class StrSpeed(Base):
    def step(self, obs): return Action(speed="fast", steer=0.0)
class Boom(Base):
    def step(self, obs):
        self.k += 1
        return Action(speed=0.5, steer=0.0) if self.k < 4 else 1 / 0
class Ctor(Base):
    def __init__(self, scenario): raise KeyError("gain")
class NotASection:
    pass
class Odd(Base):
    config_model = NotASection
    def step(self, obs): return Action(speed=0.5, steer=0.0)
'''


def _enospc(*_a, **_k):
    import errno
    import os

    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write() on a full disk: no file name


def _fault_parquet(patch) -> None:
    import pyarrow.parquet as pq

    patch(pq, "write_table", _enospc)


def _fault_torch_save(patch) -> None:
    import torch

    patch(torch, "save", _enospc)


def _fault_third_image(patch) -> None:
    import optnav.sim2d.datasets as ds

    real, n = ds._png, [0]

    def png(path, image):
        n[0] += 1
        if n[0] >= 3:
            _enospc()
        real(path, image)

    patch(ds, "_png", png)


def _fault_no_onnx(patch) -> None:
    import sys

    patch(sys.modules, "onnx", None)  # an install without it: find_spec says None


def _fault_no_torch(patch) -> None:
    import sys

    for name in [m for m in sys.modules if m == "torch" or m.startswith("torch.")]:
        patch(sys.modules, name, None)
    patch(sys.modules, "torch", None)  # an install without the vision extra


FAULTS = {"enospc-parquet": _fault_parquet, "enospc-torch-save": _fault_torch_save,
          "enospc-third-image": _fault_third_image, "no-onnx": _fault_no_onnx, "no-torch": _fault_no_torch}
"""Faults a case may inject before its command runs: ``name -> f(patch)``, ``patch(obj, attr, value)``
as ``monkeypatch.setattr`` (a mapping: ``setitem``)."""


def _field_frame():
    from optnav.scenario import load_scenario
    from optnav.sim2d.field import field_geometry

    return field_geometry(load_scenario("paper-gps").field).geo


def _lib_gpx_far(fx) -> None:
    from optnav.planners.global_path import GlobalPath

    GlobalPath.from_gpx(fx["far_gpx"], _field_frame())


def _lib_gpx_not_xml(fx) -> None:
    from optnav.planners.global_path import GlobalPath

    GlobalPath.from_gpx(fx["garbage_file"], _field_frame())


def _lib_csv_far(fx) -> None:
    from optnav.planners.global_path import GlobalPath

    GlobalPath.from_waypoints_csv(fx["far_csv"], _field_frame())


LIBRARY = {"gpx-far": _lib_gpx_far, "gpx-not-xml": _lib_gpx_not_xml, "csv-far": _lib_csv_far}
"""Library calls a case may make instead of a command (``argv = ("--library", NAME)``): a clean
refusal raises :class:`~optnav.config.ConfigError` (a ValueError) with a one-line message."""


def run_library(name: str, fx: dict[str, Path]) -> int:
    """Call :data:`LIBRARY` ``[name]`` as a user's script would: a ConfigError is printed as the CLI
    prints one (``optnav: error: …``, exit 2); a return is exit 0; anything else propagates."""
    import sys

    from optnav.config import ConfigError

    try:
        LIBRARY[name](fx)
    except ConfigError as exc:
        print(f"optnav: error: {exc}", file=sys.stderr)
        return 2
    return 0


def injected(name: str, monkeypatch) -> None:
    """Apply fault ``name`` with ``monkeypatch`` (in-process; undone after the test)."""
    def patch(obj, attr, value):
        if isinstance(obj, dict):
            monkeypatch.setitem(obj, attr, value)
        else:
            monkeypatch.setattr(obj, attr, value)

    FAULTS[name](patch)


def inject_forever(name: str) -> None:
    """Apply fault ``name`` for the rest of this process (the campaign's subprocesses)."""
    def patch(obj, attr, value):
        if isinstance(obj, dict):
            obj[attr] = value
        else:
            setattr(obj, attr, value)

    FAULTS[name](patch)


def make_fixtures(tmp: Path, needs: set[str] | None = None) -> dict[str, Path]:
    """Write every input file the cases read under ``tmp``; ``needs`` adds the costly ones
    ("dataset": a 3-sample synthetic set, "crdld": a CRDLD-layout folder, "torch": a checkpoint)."""
    tmp = Path(tmp)
    tmp.mkdir(parents=True, exist_ok=True)
    needs = set(needs or ())
    fx: dict[str, Path] = {}

    from optnav.scenario import load_scenario
    from optnav.sim2d.field import field_geometry

    geo_field = field_geometry(load_scenario("paper-gps").field)
    xy = np.column_stack([np.linspace(0.0, 20.0, 200), np.full(200, float(geo_field.path_offsets[0]))])
    latlon = geo_field.latlon_of(geo_field.to_world(xy))
    fx["good_csv"] = _write_csv(tmp / "good.csv", latlon)
    fx["far_csv"] = _write_csv(tmp / "far.csv", latlon + np.array([-18.0, 0.0]))  # ≈ 2,000 km south

    fx["str_number_toml"] = tmp / "str_number.toml"
    fx["str_number_toml"].write_text('base = "default"\n[field]\nrow_length = "10"\n')
    fx["latin1_toml"] = tmp / "latin1.toml"
    fx["latin1_toml"].write_bytes('name = "Tifton café"\n'.encode("latin-1"))
    fx["deep_array_toml"] = tmp / "deep_array.toml"
    fx["deep_array_toml"].write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    fx["deep_table_toml"] = tmp / "deep_table.toml"
    fx["deep_table_toml"].write_text("x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n")
    fx["folder_toml"] = tmp / "folder_toml.toml"
    fx["folder_toml"].mkdir(exist_ok=True)

    fx["sweep_ok_toml"] = _sweep(tmp / "sweep_ok.toml", 'seeds = 1\n[set]\n"route.n_paths" = 1\n"field.row_length" = 5\n')
    fx["sweep_seeds_toml"] = _sweep(tmp / "sweep_seeds.toml", "seeds = 100000000\n")
    fx["sweep_random_toml"] = _sweep(
        tmp / "sweep_random.toml", 'seeds = 1\n[random]\nn = 1000000\nparams."pure_pursuit.lookahead" = {low = 0.5, high = 2.0}\n'
    )
    fx["sweep_grid_toml"] = _sweep(
        tmp / "sweep_grid.toml",
        "seeds = 100\n[grid]\n" + "\n".join(f'"dwa.critics.{c}.weight" = {[round(float(x), 3) for x in np.linspace(0.1, 5, 40)]}'
                                            for c in ("heading", "clearance", "velocity")) + "\n",
    )
    fx["sweep_dup_toml"] = _sweep(tmp / "sweep_dup.toml", 'seeds = 1\n[grid]\n"pure_pursuit.lookahead" = [2, 2.0]\n')

    fx["tmp"] = tmp
    fx["empty_file"] = tmp / "empty_file"
    fx["empty_file"].write_bytes(b"")
    fx["garbage_file"] = tmp / "garbage_file"
    fx["garbage_file"].write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)))
    gpx_pts = "".join(f'<trkpt lat="{la - 18.0:.9f}" lon="{lo:.9f}"/>' for la, lo in latlon)  # ≈ 2,000 km south
    fx["far_gpx"] = tmp / "far.gpx"
    fx["far_gpx"].write_text(f'<gpx version="1.1"><trk><trkseg>{gpx_pts}</trkseg></trk></gpx>')
    fx["tune_ok_toml"] = tmp / "tune_ok.toml"
    fx["tune_ok_toml"].write_text(_tune_toml("ok", 1, "lateral_error_mean_cm"))
    fx["a_file"] = tmp / "a_file"
    fx["a_file"].write_text("not a folder\n")
    fx["a_folder"] = tmp / "a_folder"
    fx["a_folder"].mkdir(exist_ok=True)
    fx["read_only"] = Path("/sys")  # read-only even for root here (tests skip where it is not)

    # issue 30: a finished run, and runs beside files no run wrote; a plug-in that breaks the boundary
    fx.update(_runs(tmp))
    fx["badctl"] = tmp / "badctl.py"
    fx["badctl"].write_text(BAD_CONTROLLERS)
    fx["symlink_loop"] = tmp / "loop_a"
    if not fx["symlink_loop"].is_symlink():
        (tmp / "loop_a").symlink_to(tmp / "loop_b")
        (tmp / "loop_b").symlink_to(tmp / "loop_a")
    import os

    fx["not_utf8"] = Path(os.fsdecode(bytes(tmp) + b"/caf\xe9"))
    fx["a_checkpoint"] = tmp / "earlier.pt"
    fx["a_checkpoint"].write_bytes(b"PK\x03\x04 an earlier checkpoint")
    fx["tune_bad_metric_toml"] = tmp / "tune_bad.toml"
    fx["tune_bad_metric_toml"].write_text(_tune_toml("bad", 2, "lateral_eror_mean_cm"))

    if needs & {"dataset", "torch"}:
        fx.update(_datasets(tmp))
    if "crdld" in needs:
        fx["truncated_crdld"] = _truncated_crdld(tmp)
    return fx


def _runs(tmp: Path) -> dict[str, Path]:
    """A finished run (``a_run``), and copies with a ``notes.txt`` / a sweep's results beside it."""
    from optnav.cli import main

    run = tmp / "a_run"
    if not (run / "metrics.json").exists():
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
            assert main(["run", "default", "--out", str(run), "--no-progress", "--set", "field.row_length=5",
                         "--set", "route.n_paths=1", "--set", "experiment.plots=false"]) == 0
    fx = {"a_run": run}
    if not (tmp / "a_run_copy").exists():
        shutil.copytree(run, tmp / "a_run_copy")
    fx["a_run_copy"] = tmp / "a_run_copy"
    for name, extra in (("run_with_notes", "notes.txt"), ("run_with_sweep", "results.parquet")):
        d = tmp / name
        if not d.exists():
            shutil.copytree(run, d)
            (d / extra).write_text("the user's\n")
        fx[name] = d
    return fx


def _datasets(tmp: Path) -> dict[str, Path]:
    import cv2
    import torch

    from optnav.sim2d.datasets import write_synthetic

    fx: dict[str, Path] = {}
    ds = tmp / "dataset"
    if not (ds / "dataset.json").exists():
        write_synthetic(ds, 3, seed=0, split="train", progress=False)
    fx["dataset"] = ds
    fx["an_image"] = sorted((ds / "images").iterdir())[0]

    bad = tmp / "bad_json_dataset"
    if not bad.exists():
        shutil.copytree(ds, bad)
    (bad / "dataset.json").write_text('{"kind": "optnav-synthetic", "n": 3, "camera": {"width": 320,')
    fx["bad_json_dataset"] = bad

    mixed = tmp / "mixed_mask_dataset"  # masks as 0/1 beside masks as 0/255: which is "path"?
    if not mixed.exists():
        shutil.copytree(ds, mixed)
        first = sorted((mixed / "masks").glob("*.png"))[0]
        m = cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(first), (m > 127).astype(np.uint8))
    fx["mixed_mask_dataset"] = mixed

    grey = tmp / "grey_mask_dataset"  # a mask with grey levels (anti-aliased, or a JPEG): not 0/255 nor 0/1
    if not grey.exists():
        shutil.copytree(ds, grey)
        first = sorted((grey / "masks").glob("*.png"))[0]
        m = cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(first), cv2.GaussianBlur(m, (9, 9), 3))
    fx["grey_mask_dataset"] = grey

    extra = tmp / "extra_images_dataset"  # dataset.json says 3, the folder holds 4
    if not extra.exists():
        shutil.copytree(ds, extra)
        for sub in ("images", "masks", "meta"):
            src = sorted((extra / sub).iterdir())[0]
            shutil.copy(src, src.with_name("999999" + src.suffix))
    fx["extra_images_dataset"] = extra

    ck = tmp / "keyless.pt"
    torch.save({"format": "optnav-unet-1", "depth": 3}, ck)  # no width, no state
    fx["keyless_ckpt"] = ck
    pk = tmp / "pickled.pt"
    torch.save({"format": "optnav-unet-1", "depth": 3, "width": 8, "state": {}, "meta": Path("x")}, pk)  # not weights only
    fx["pickled_ckpt"] = pk
    return fx


def _truncated_crdld(tmp: Path) -> Path:
    root = tmp / "truncated_crdld"
    for sub in ("image", "label"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for name in ("0", "1", "3"):
        for sub in ("image", "label"):
            shutil.copy(CRDLD_VAL / sub / f"{name}.jpg", root / sub / f"{name}.jpg")
    data = (root / "image" / "1.jpg").read_bytes()
    (root / "image" / "1.jpg").write_bytes(data[: len(data) // 2])  # cut mid-scan: decodes half grey
    return root


def substitute(argv: tuple[str, ...], fx: dict[str, Path], out: Path) -> list[str]:
    """``argv`` with ``{name}`` placeholders filled from the fixtures and ``{OUT}``."""
    names = {k: str(v) for k, v in fx.items()}
    names["OUT"] = str(out)
    return [re.sub(r"\{(\w+)\}", lambda m: names.get(m.group(1), m.group(0)), a) for a in argv]


def tree(path: Path) -> dict[str, tuple[int, float]]:
    """Every file under ``path`` with its size and mtime (to check that nothing changed); the
    lock files a run or sweep holds its folder with (``*.lock``, empty when released) aside."""
    return {str(p.relative_to(path)): (p.stat().st_size, p.stat().st_mtime) for p in sorted(Path(path).rglob("*"))
            if p.is_file() and not p.name.endswith(".lock")}


def jsonable_case(c: Case) -> str:
    return json.dumps({"id": c.id, "argv": list(c.argv)})
