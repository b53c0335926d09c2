"""Data and outputs a lab can share (issue 14, part 5).

- a run's files are readable by group and others under the usual umask 022;
- ``metrics.json`` records ``code_version`` and ``scenario_hash``, keeps counts as integers and
  rounds floats to :data:`~optnav.files.METRIC_DIGITS` significant digits;
- datasets are found through ``--data-root`` / ``$OPTNAV_DATA``, never the installed
  package's location; a missing folder is one line naming it and how to set it;
- sweep tables have one ``seed`` and query-friendly names (:func:`~optnav.sweep.table.tidy`);
- figure axes of swept keys carry units, the band says what it is and over how many runs;
- ``optnav --version``, ``-q`` / ``-v``; ``optnav perception segment``.
"""

from __future__ import annotations

import json
import logging
import os
import stat
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from optnav import __version__, figures, provenance
from optnav.cli import main, verbosity_level
from optnav.config import ConfigError, key_unit
from optnav.files import METRIC_DIGITS, DATA_ENV, data_root, dataset_dir, jsonable
from optnav.metrics import mean_over_trials
from optnav.provenance import code_version, scenario_hash
from optnav.scenario import Scenario, load_scenario
from optnav.sweep.table import flatten_metrics, query_name, tidy
from repo_paths import ROOT

SHORT = ["--no-progress", "--set", "field.row_length=8", "--set", "route.n_paths=2", "--set", "experiment.trials=2"]
COUNTS = ("ticks", "samples", "crop_contacts", "gps_fixes", "seed", "sensors_gps_nan_fixes")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One `optnav run` (two trials of the reference driver) under umask 022, as a user's shell has it."""
    out = tmp_path_factory.mktemp("shared") / "run"
    old = os.umask(0o022)
    try:
        assert main(["run", "default", "--out", str(out), *SHORT]) == 0
    finally:
        os.umask(old)
    return out


def _leaves(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, obj


def test_run_files_are_readable_by_group_and_others(run_dir):
    entries = [run_dir, *run_dir.rglob("*")]
    assert len(entries) > 10  # metrics, logs, figures, waypoints of both trials
    for p in entries:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode == (0o755 if p.is_dir() else 0o644), f"{p.relative_to(run_dir.parent)}: {oct(mode)}"


def test_metrics_record_the_code_version_and_the_scenario_hash(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["code_version"] == code_version() and m["code_version"].startswith(__version__)
    sc = load_scenario("default", ["field.row_length=8", "route.n_paths=2", "experiment.trials=2"])
    assert m["scenario_hash"] == scenario_hash(sc.to_json_dict())
    assert len(m["scenario_hash"]) == 16 and int(m["scenario_hash"], 16) >= 0
    assert m["seed"] == sc.seed and [t["seed"] for t in m["trials"]] == [sc.seed, sc.seed + 1]  # one meaning


def test_metrics_keep_integers_as_integers(run_dir):
    top = json.loads((run_dir / "metrics.json").read_text())
    trials = [json.loads(p.read_text()) for p in sorted(run_dir.glob("trial_*/metrics.json"))]
    assert len(trials) == 2
    for k in COUNTS:
        assert all(type(t[k]) is int for t in trials), k
        assert type(top[k]) is int or not float(top[k]).is_integer(), f"{k} = {top[k]!r}"
    for key, v in top.items():  # every key that is an integer in each trial: no whole float in the summary
        if all(type(t.get(key)) is int for t in trials):
            assert type(v) is int or (isinstance(v, float) and not v.is_integer()), f"{key} = {v!r}"
    assert type(top["samples"]) is int  # the same in both trials: exactly that integer, not 523.0
    assert type(top["n_trials"]) is int


def test_metrics_floats_are_rounded(run_dir):
    for f in [run_dir / "metrics.json", *run_dir.glob("trial_*/metrics.json")]:
        for key, v in _leaves(json.loads(f.read_text())):
            if isinstance(v, float) and v != 0.0:
                assert v == float(f"{v:.{METRIC_DIGITS}g}"), f"{f.name} {key} = {v!r}"
    m = json.loads((run_dir / "metrics.json").read_text())
    digits = len(repr(m["lateral_error_mean_cm"]).replace(".", "").lstrip("0"))
    assert digits <= METRIC_DIGITS


def test_json_writer_rounds_floats_and_keeps_integers():
    data = {"a": 1.2345678912345, "b": np.int64(7), "c": [np.float64(1 / 3), 2], "d": float("nan"), "e": 123456789.0}
    assert jsonable(data, 7) == {"a": 1.234568, "b": 7, "c": [0.3333333, 2], "d": None, "e": 123456800.0}
    assert type(jsonable(data, 7)["b"]) is int
    assert jsonable(data)["a"] == 1.2345678912345  # no digits: untouched (scenario.json keeps what was given)


def test_mean_over_trials_keeps_counts_integers():
    m = mean_over_trials([{"n": 3, "x": 1.0, "k": 4}, {"n": 3, "x": 2.0, "k": 5}])
    assert m == {"n": 3, "x": 1.5, "k": 4.5} and type(m["n"]) is int
    assert type(mean_over_trials([{"n": 2}, {"n": 4}])["n"]) is int  # whole mean of counts
    assert type(mean_over_trials([{"x": 2.0}, {"x": 4.0}])["x"]) is float  # floats stay floats


def test_scenario_hash_identifies_what_ran():
    a = load_scenario("default").to_json_dict()
    same = load_scenario("default", ["name='x'", "description='y'", "sim.progress=false", "experiment.plots=false"])
    assert scenario_hash(a) == scenario_hash(same.to_json_dict())  # labels and display switches change no number
    for change in ("seed=1", "pure_pursuit.lookahead=1.3", "field.row_length=12.0"):
        assert scenario_hash(load_scenario("default", [change]).to_json_dict()) != scenario_hash(a), change
    assert a == load_scenario("default").to_json_dict()  # not modified in place


def test_code_version_outside_optnavs_own_checkout(tmp_path, monkeypatch):
    other = tmp_path / "project"
    (other / "venv" / "optnav").mkdir(parents=True)
    subprocess.run(["git", "init", "-q", str(other)], check=True)
    monkeypatch.setattr(provenance, "_PACKAGE_ROOT", other / "venv" / "optnav")
    provenance.code_version.cache_clear()
    try:
        assert code_version() == __version__  # another repository's commit is not optnav's
        monkeypatch.setenv("PATH", str(tmp_path / "no-git-here"))
        provenance.code_version.cache_clear()
        assert code_version() == __version__  # no git at all: no error
    finally:
        provenance.code_version.cache_clear()


def test_code_version_in_the_checkout_names_the_commit():
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(provenance.__file__).parent, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    v = code_version()
    commit = v.removeprefix(f"{__version__}+g").removesuffix(".dirty")
    assert v.startswith(f"{__version__}+g") and head.stdout.strip().startswith(commit) and len(commit) >= 7


# ---- the command line -----------------------------------------------------------------------


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"optnav {code_version()}"


def test_quiet_and_verbose(capsys, tmp_path):
    fast = [*SHORT, "--set", "experiment.trials=1", "--set", "experiment.plots=false"]
    assert main(["-q", "run", "default", "--out", str(tmp_path / "q"), *fast]) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "q" / "metrics.json").is_file()
    assert main(["run", "default", "--out", str(tmp_path / "n"), *fast]) == 0
    out = capsys.readouterr().out
    assert "results written to" in out and "lateral_error_mean_cm" in out
    assert verbosity_level(0, 0) == logging.INFO and verbosity_level(1, 0) == logging.DEBUG
    assert verbosity_level(0, 1) == logging.WARNING and verbosity_level(0, 3) == logging.ERROR


def test_library_prints_nothing_without_the_cli(capsys, tmp_path, monkeypatch):
    from optnav.experiments import run_experiment

    monkeypatch.setattr(logging.getLogger("optnav"), "handlers", [])  # as in a user's script: no console handler
    sc = load_scenario("paper-gps", ["field.row_length=8.0", "route.n_paths=2", "experiment.trials=1",
                                     "experiment.plots=false", "sim.progress=false"])
    run_experiment(sc, tmp_path / "r")
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == ""  # the paper comparison is a log record, not a print


# ---- where the data is ----------------------------------------------------------------------


def test_data_root_from_the_flag_then_the_environment(tmp_path, monkeypatch):
    (tmp_path / "env" / "crdld").mkdir(parents=True)
    (tmp_path / "flag" / "crdld").mkdir(parents=True)
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "env"))
    assert dataset_dir("crdld") == tmp_path / "env" / "crdld"
    assert dataset_dir("crdld", tmp_path / "flag") == tmp_path / "flag" / "crdld"
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "empty"))
    with pytest.raises(ConfigError) as exc:
        dataset_dir("crdld")
    msg = str(exc.value)
    assert f"'{tmp_path / 'empty' / 'crdld'}'" in msg and f"${DATA_ENV}" in msg and "--data-root" in msg
    assert "\n" not in msg


def test_an_installed_package_never_guesses_the_data_folder(monkeypatch):
    import optnav.files as files

    monkeypatch.delenv(DATA_ENV, raising=False)
    monkeypatch.setattr(files, "__file__", "/venv/lib/python3.11/site-packages/optnav/files.py")
    assert data_root() == (None, "")
    with pytest.raises(ConfigError, match=f"no data folder for 'crdld': set {DATA_ENV} .* or pass --data-root DIR"):
        dataset_dir("crdld")


def test_missing_crdld_folders_are_named(capsys, tmp_path):
    args = ["perception", "eval", "--dataset", "crdld", "--data-root", str(tmp_path)]
    with pytest.raises(SystemExit) as exc:
        main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert f"'{tmp_path / 'crdld'}'" in err and DATA_ENV in err and "--data-root" in err
    (tmp_path / "crdld" / "val" / "image").mkdir(parents=True)
    with pytest.raises(SystemExit) as exc:
        main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert "has no label/ folder" in err and str(tmp_path / "crdld" / "val") in err


# ---- sweep tables and figures ---------------------------------------------------------------


def test_sweep_rows_have_one_seed_meaning():
    flat = flatten_metrics({"seed": 2, "recording": {"seed": 1, "ticks": 9}, "code_version": "v", "scenario_hash": "h",
                            "lateral_error_mean_cm": 1.5})
    assert flat == {"recording.ticks": 9, "lateral_error_mean_cm": 1.5}


def test_tidy_names_can_be_queried():
    t = pd.DataFrame({"run_id": ["a", "b"], "seed": [0, 1], "pure_pursuit.lookahead": [0.8, 1.2],
                      "metric.lateral_error_mean_cm": [2.0, 3.0], "metric.nmpc.crop_contacts": [0, 1]})
    q = tidy(t)
    assert list(q.columns) == ["run_id", "seed", "pure_pursuit_lookahead", "lateral_error_mean_cm", "nmpc_crop_contacts"]
    assert q.query("pure_pursuit_lookahead > 1 and lateral_error_mean_cm < 4")["run_id"].tolist() == ["b"]
    assert query_name("metric.recording.ticks") == "recording_ticks"
    with pytest.raises(ValueError, match="'a.b' and 'metric.a_b' would both be named 'a_b'"):
        tidy(pd.DataFrame({"a.b": [1], "metric.a_b": [2]}))


def test_key_units_come_from_the_field_descriptions():
    assert key_unit(Scenario, "pure_pursuit.lookahead") == "m"
    assert key_unit(Scenario, "vehicle.max_steer_deg") == "deg"
    assert key_unit(Scenario, "route.speed") == "m/s"
    assert key_unit(Scenario, "seed") is None and key_unit(Scenario, "no.such") is None
    assert figures.label("pure_pursuit.lookahead", "m") == "pure_pursuit.lookahead [m]"
    assert figures.label("metric.lateral_error_mean_cm", None) == "lateral_error_mean_cm"


def _table(seeds_per_point=(3, 3, 2)):
    rows = []
    for la, n in zip((0.4, 0.8, 1.2), seeds_per_point):
        rows += [{"status": "ok", "seed": s, "pure_pursuit.lookahead": la, "route.speed": 0.5,
                  "metric.lateral_error_mean_cm": la + 0.1 * s} for s in range(n)]
    return pd.DataFrame(rows)


def test_parameter_axes_carry_units_and_the_band_says_what_it_is():
    units = {"pure_pursuit.lookahead": "m", "route.speed": "m/s"}
    fig = figures.metric_vs_param(_table(), "pure_pursuit.lookahead", "lateral_error_mean_cm", units=units)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "pure_pursuit.lookahead [m]"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "band: ± 1 SD, n = 2–3 runs per point" in labels
    fig = figures.metric_vs_param(_table((3, 3, 3)), "pure_pursuit.lookahead", "lateral_error_mean_cm", spread="minmax", units=units)
    assert "band: min–max, n = 3 runs per point" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    fig = figures.heatmap(_table(), "pure_pursuit.lookahead", "route.speed", "lateral_error_mean_cm", units=units)
    assert fig.axes[0].get_ylabel() == "route.speed [m/s]"
    assert fig.axes[1].get_ylabel() == "lateral_error_mean_cm, mean over seeds (n = 2–3)"


# ---- optnav perception segment --------------------------------------------------------------


def test_segment_writes_masks_and_overlays(tmp_path, capsys):
    from optnav.sim2d.datasets import write_synthetic

    data = write_synthetic(tmp_path / "ds", 1, seed=3, progress=False)
    image = next((Path(data) / "images").glob("*.png"))
    truth = cv2.imread(str(Path(data) / "masks" / image.name), cv2.IMREAD_GRAYSCALE) > 127
    out = tmp_path / "seg"
    assert main(["-q", "perception", "segment", str(image), "--dataset", "synthetic", "--out", str(out)]) == 0
    mask = cv2.imread(str(out / f"{image.stem}_mask.png"), cv2.IMREAD_UNCHANGED)
    overlay = cv2.imread(str(out / f"{image.stem}_overlay.png"), cv2.IMREAD_COLOR)
    picture = cv2.imread(str(image), cv2.IMREAD_COLOR)
    assert mask.shape == truth.shape and set(np.unique(mask)) <= {0, 255}
    pred = mask > 0
    assert (pred & truth).sum() / (pred | truth).sum() > 0.6  # the camera-image mask of the bird's-eye pipeline
    far = cv2.dilate(pred.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0  # beyond the outline
    assert overlay.shape == picture.shape and np.all(overlay[far] == picture[far])
    assert np.abs(overlay[pred].astype(int) - picture[pred]).mean() > 10  # the path is tinted
    info = json.loads((out / "segment.json").read_text())
    row = info["images"][0]
    assert info["view"] == "birdseye" and row["path_found"] and abs(row["path_fraction"] - pred.mean()) < 1e-6
    # an image-view checkpoint takes any size: the mask comes back at the image's own
    big = cv2.resize(picture, (400, 300))
    cv2.imwrite(str(tmp_path / "big.jpg"), big)
    assert main(["-q", "perception", "segment", str(tmp_path / "big.jpg"), "--out", str(out / "crdld")]) == 0
    written = cv2.imread(str(out / "crdld" / "big_mask.png"), cv2.IMREAD_UNCHANGED)
    assert written.shape == (300, 400)
    # its centre lane is the written mask's, by `perception eval`'s measure, in the image's pixels
    from optnav.perception.runtime.lane import lane_from_mask

    row = json.loads((out / "crdld" / "segment.json").read_text())["images"][0]
    lane = lane_from_mask(written > 0)
    assert row["path_found"] == (lane is not None)
    if lane is not None:
        assert row["lane_heading_deg"] == pytest.approx(lane.heading_deg, abs=1e-4)
        assert row["lane_offset_frac"] == pytest.approx(lane.offset_frac, abs=1e-5)
    else:
        assert row["lane_heading_deg"] is None and row["lane_offset_frac"] is None


def test_segment_refuses_what_it_cannot_read(tmp_path, capsys):
    (tmp_path / "bad.jpg").write_bytes(b"not an image")
    with pytest.raises(SystemExit) as exc:
        main(["perception", "segment", str(tmp_path / "bad.jpg"), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "no readable image" in capsys.readouterr().err
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "x.jpg").write_bytes(b"")
    with pytest.raises(SystemExit):  # before any network is loaded
        main(["perception", "segment", str(tmp_path / "a" / "x.jpg"), str(tmp_path / "b" / "x.jpg"), "--out", str(tmp_path / "o")])
    assert "two images are named 'x'" in capsys.readouterr().err


def test_the_perception_cli_only_parses():
    """Issue 30: `optnav perception` hands its batch segmentation and CSV writing to perception/
    (``segment_files``, ``write_residuals``): the CLI module loads no image, array or CSV library."""
    import ast

    import optnav.cli.perception as cli

    tree = ast.parse(Path(cli.__file__).read_text(encoding="utf-8"))
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not imported & {"cv2", "numpy", "csv", "torch", "time"}, imported
    defined = {f.name for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)}
    called = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert "write_residuals" not in defined and {"segment_files", "write_residuals"} <= called


# ---- optional extras ------------------------------------------------------------------------


def test_without_torch_the_unet_commands_say_what_to_install(tmp_path):
    """`pip install optnav` (no [vision] extra): a U-Net command is one line naming the extra."""
    image = tmp_path / "field.png"
    cv2.imwrite(str(image), np.full((64, 64, 3), 128, np.uint8))
    blocked = "import sys; sys.modules['torch'] = None; from optnav.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONWARNINGS": "ignore"}
    res = subprocess.run([sys.executable, "-c", blocked, "perception", "segment", str(image), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "pip install 'optnav[vision]'" in res.stderr


def test_the_vision_extra_holds_torch_pinned():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not any(d.startswith("torch") for d in project["dependencies"])
    assert project["optional-dependencies"]["vision"][0] == "torch==2.13.0"  # pinned: the CPU build on this disk
    import re

    extras = re.search(r"pip install -q -e '\.\[([a-z,]+)\]'", (ROOT / "Makefile").read_text())
    assert extras and {"test", "vision", "docs", "study"} <= set(extras.group(1).split(","))  # make demo / make test
