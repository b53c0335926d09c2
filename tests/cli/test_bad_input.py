"""Every bad input of issue 15's and issue 30's campaigns is refused cleanly: exit code 2, one line
``optnav: error: …`` naming the key or option (and the bound, for sizes), nothing written,
no traceback and no library warning. The cases are data (``tests/helpers/bad_input_cases.py``);
``tests/helpers/bad_input_campaign.py`` runs them as subprocesses for the before → after table.
"""

from __future__ import annotations

import json
import typing
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from bad_input_cases import CASES, CRDLD_VAL, injected, make_fixtures, substitute, tree
from optnav.cli import main
from repo_paths import HELPERS

NEEDS = {n for c in CASES for n in c.needs}


@pytest.fixture(scope="module")
def fx(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_inputs")
    needs = set(NEEDS) if CRDLD_VAL.is_dir() else NEEDS - {"crdld"}
    return root, make_fixtures(root, needs)


def _cli(argv: list[str], capfd) -> tuple[int, str, list]:
    """Run ``optnav argv`` in this process: (exit code, stderr, warnings other than deprecations)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    err = capfd.readouterr().err  # file-descriptor level: a C library's own stderr output counts too
    return rc, err, [w for w in caught if not issubclass(w.category, DeprecationWarning)]


def _refused(case, fx, capfd) -> str:
    root, files = fx
    if "crdld" in case.needs and "truncated_crdld" not in files:
        pytest.skip("CRDLD data not present")
    if case.id == "sweep-out-read-only" and os.access("/sys", os.W_OK) and _writable("/sys"):
        pytest.skip("/sys is writable here")
    out = root / f"out-{case.id}"
    before = tree(root)
    rc, err, caught = _cli(substitute(case.argv, files, out), capfd)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("optnav: error: "), err
    assert case.needle in lines[0], lines[0]
    assert "Traceback" not in err and not caught, (err, [str(w.message) for w in caught])
    assert not any(root.glob(f"out-{case.id}*")), "the refused command wrote its output"
    assert tree(root) == before, "the refused command changed a file"
    return lines[0]


def _writable(folder: str) -> bool:
    import tempfile

    try:
        fd, p = tempfile.mkstemp(dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(p)
    return True


def _cases(cls: str):
    return [pytest.param(c, id=c.id) for c in CASES if c.cls == cls and c.expect == "refuse"]


@pytest.mark.parametrize("case", _cases("types"))
def test_scenario_types_strict(case, fx, capfd):
    """No str → number, bool → number, int → bool, float → int coercion; a table never resets a
    section; inf/nan refused where a finite bound holds."""
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("files"))
def test_toml_encoding_and_nesting(case, fx, capfd):
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("sizes"))
def test_sizes_bounded(case, fx, capfd):
    line = _refused(case, fx, capfd)
    if case.id != "sweep-grid-duplicate":
        assert any(w in line for w in ("at most", "allowed", "less than")), line  # the bound is in the message


@pytest.mark.parametrize("case", _cases("waypoints"))
def test_waypoints_refused(case, fx, capfd):
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("sweep"))
def test_out_and_scheduler(case, fx, capfd, monkeypatch):
    import optnav.sweep.engine as engine

    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1.0)  # the unreachable one waits this long
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("train"))
def test_perception_train_arguments(case, fx, capfd):
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("eval"))
def test_perception_eval_inputs(case, fx, capfd):
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("bench"))
def test_bench_sizes(case, fx, capfd):
    line = _refused(case, fx, capfd)
    assert "allowed" in line, line


@pytest.mark.parametrize("case", _cases("keep"))
def test_nothing_a_user_keeps_is_touched(case, fx, capfd):
    """--force, sweeps and datasets into folders holding what optnav did not write (issue 30)."""
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("disk"))
def test_a_full_disk_is_one_line_and_the_earlier_output_intact(case, fx, capfd, monkeypatch):
    injected(case.fault, monkeypatch)
    line = _refused(case, fx, capfd)
    assert line.startswith("optnav: error: cannot write '") and line.endswith("': No space left on device"), line


@pytest.mark.parametrize("case", _cases("paths"))
def test_paths_the_os_refuses(case, fx, capfd):
    if case.id == "plot-read-only" and os.access("/sys", os.W_OK) and _writable("/sys"):
        pytest.skip("/sys is writable here")
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("plugin"))
def test_the_plugin_boundary(case, fx, capfd):
    line = _refused(case, fx, capfd)
    assert f"{fx[1]['badctl']}:" in line, line  # controller.kind, as the scenario gave it


@pytest.mark.parametrize("case", _cases("load"))
def test_checked_at_load(case, fx, capfd, monkeypatch):
    if case.fault:
        pytest.importorskip("torch")
        injected(case.fault, monkeypatch)
    _refused(case, fx, capfd)


@pytest.mark.parametrize("case", _cases("no-extra"))
def test_a_missing_extra_names_it_in_a_fresh_process(case, fx):
    """An install without torch (the vision extra), simulated in a fresh interpreter before
    optnav is imported (in this process torch is already loaded): one line naming the extra."""
    root, files = fx
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    head = [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(HELPERS)!r}); import bad_input_cases as b; "
            "b.inject_forever(sys.argv[1]); from optnav.cli import main; sys.exit(main(sys.argv[2:]))", case.fault]
    out = root / f"out-{case.id}"
    p = subprocess.run([*head, *substitute(case.argv, files, out)], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert p.stderr.startswith("optnav: error: ") and case.needle in p.stderr and not any(root.glob(f"out-{case.id}*"))


# ---- inputs that are fine once read right -----------------------------------------------------


def test_mask_0_1_reads_as_path(fx, capfd):
    """A 0/1 mask (value 1 = path) is read as path, not as background: the set whose first mask is
    0/1 scores exactly as the same set stored 0/255; grey levels are refused."""
    _, files = fx
    from optnav.perception.network.datasets import load_synthetic, path_mask

    a, b = load_synthetic(files["dataset"]), load_synthetic(files["mixed_mask_dataset"])
    assert a.masks[0].any() and np.array_equal(a.masks, b.masks)
    scores = []
    for ds in ("dataset", "mixed_mask_dataset"):
        capfd.readouterr()
        assert main(["perception", "eval", str(files[ds]), "--json"]) == 0
        res = json.loads(capfd.readouterr().out)
        scores.append({k: res[k] for k in ("pixel_accuracy", "precision", "recall", "iou", "f1")})
    assert scores[0] == scores[1] and scores[0]["recall"] > 0.5
    with pytest.raises(ValueError, match="0/255 or 0/1"):
        path_mask(np.array([[0, 1], [2, 255]], np.uint8), "m.png")
    assert path_mask(np.array([[0, 1]], np.uint8), "m").tolist() == [[False, True]]
    assert path_mask(np.array([[0, 255]], np.uint8), "m").tolist() == [[False, True]]


def test_truncated_jpeg_skipped_and_counted(fx, capfd):
    """A JPEG cut short is not evaluated half-decoded: it is skipped, counted and named (a
    warning line), and the codec prints nothing of its own."""
    root, files = fx
    if "truncated_crdld" not in files:
        pytest.skip("CRDLD data not present")
    from optnav.perception.network.datasets import load_crdld

    data = load_crdld(files["truncated_crdld"])
    assert data.unreadable == ["image/1.jpg (truncated)"] and data.names == ["0", "3"]
    capfd.readouterr()
    with warnings.catch_warnings(record=True):
        rc = main(["perception", "eval", str(files["truncated_crdld"]), "--dataset", "crdld", "--json"])
    cap = capfd.readouterr()
    res = json.loads(cap.out)
    assert rc == 0 and res["skipped_unreadable"] == 1 and res["images"] == 2
    assert cap.err.strip().splitlines() == [
        f"optnav: warning: skipped 1 unreadable file(s) of '{files['truncated_crdld']}': image/1.jpg (truncated)"
    ]


def test_ints_stay_floats_and_lists_of_tables_stay_allowed():
    from optnav.scenario import load_scenario

    sc = load_scenario("default", ["terrain.roughness=2", "sensors.gps.outages=[{start=5, duration=2}]"])
    assert sc.terrain.roughness == 2.0 and isinstance(sc.terrain.roughness, float)
    assert sc.sensors.gps.outages[0].start == 5.0 and sc.sensors.gps.outages[0].duration == 2.0
    assert load_scenario("default", ["sim.max_time=86400"]).sim.max_time == 86400.0


def test_paper_field_is_within_the_size_bounds():
    """The bounds leave room: the paper's full 48-plot layout loads (and 10 × its rows would too)."""
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", ["field.n_plots=48", "route.n_paths=191"])
    assert sc.field.n_plots == 48
    load_scenario("default", ["field.n_plots=480", "route.n_paths=10"])


def test_grid_duplicate_forms():
    from optnav.config import ConfigError, validate
    from optnav.sweep.design import SweepConfig

    for vals, shown in (([2, 2.0], "2 and 2.0"), ([1.5, 1.5], "1.5 twice"), (["a", "a"], "'a' twice")):
        with pytest.raises(ConfigError, match=shown):
            validate(SweepConfig, {"base": "default", "seeds": 1, "grid": {"pure_pursuit.lookahead": vals}})
    ok = validate(SweepConfig, {"base": "default", "seeds": 1, "grid": {"pure_pursuit.lookahead": [1, 1.5, True]}})
    assert len(ok.points()) == 3


# ---- the real stderr of a few, as a user sees it ------------------------------------------------


@pytest.mark.parametrize("case_id", [
    "toml-deep-arrays", "bench-perception-threads-negative", "train-batch-0",
    pytest.param("toml-not-utf8", marks=pytest.mark.slow),
    pytest.param("sweep-scheduler-unreachable", marks=pytest.mark.slow),  # waits out the 5 s connect timeout
])
def test_subprocess_one_line(case_id, fx):
    root, files = fx
    case = next(c for c in CASES if c.id == case_id)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    out = root / f"out-{case.id}"
    p = subprocess.run([sys.executable, "-m", "optnav.cli", *substitute(case.argv, files, out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith("optnav: error: "), p.stderr
    assert case.needle in p.stderr and not out.exists()


# ---- the generated families (tests/helpers/bad_input_families.py): complete, and a sample refused here --


def _generated():
    from bad_input_families import generated_cases

    return generated_cases()[0]


def test_the_families_cover_every_scenario_key_and_numeric_option():
    """Every leaf key of the Scenario model has a family of bad values (but the one typed Any,
    a plug-in's own table), every section an unknown key, every numeric option of every command
    its not-a-number case; with the named cases the campaign is at least the audit's 449."""
    from bad_input_families import _leaves, _parsers, _sections

    from optnav.scenario import Scenario

    gen = _generated()
    keyed = {c.needle for c in gen if c.cls.startswith("gen-key")}
    leaves = {k for k, ann, _ in _leaves(Scenario) if ann is not typing.Any}
    assert leaves - keyed == {"sensors.gps.outages"}  # a tuple of tables: its own cases in test_hardening
    assert {f"{s}.no_such_key" for s in _sections(Scenario)} <= keyed
    options = {(path, max(a.option_strings, key=len)) for path, p in _parsers() for a in p._actions
               if a.option_strings and a.type is not None}
    typed = {(c.argv[:-1], c.needle) for c in gen if c.cls == "gen-option-type"}
    assert {(path, opt) for path, opt in options} <= {(argv, n) for argv, n in typed}
    assert len(gen) + len(CASES) >= 449


SAMPLE = [c for c in _generated() if c.cls.startswith(("gen-key", "gen-option"))][::53]


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id) for c in SAMPLE if c.expect == "refuse"])
def test_a_sample_of_the_generated_families_is_refused_cleanly(case, fx, capfd):
    """Every 53rd scenario-key and option case, in this process (the campaign runs them all)."""
    _refused(case, fx, capfd)
