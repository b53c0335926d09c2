"""The simulator and perception take their own config sections, never the whole scenario (issue 30).

The import contract (pyproject ``[tool.importlinter]``) sees imports only: a function that takes
the scenario duck-typed (``def f(scenario): scenario.vehicle…``) passes it. This test reads the
source: no function in ``optnav/sim2d/`` or ``optnav/perception/`` has a parameter named
``scenario`` (or ``sc``) or annotated ``Scenario``, reads ``.scenario`` off anything, or imports
``optnav.scenario`` (not even for the annotations)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from repo_paths import ROOT
from world_stubs import stub_field

PACKAGES = ("optnav/sim2d", "optnav/perception")
NAMES = {"scenario", "sc"}


def scenario_uses(source: str) -> list[str]:
    """Every place ``source`` takes, reads or imports the whole scenario, as 'line: what'."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            a = node.args
            for arg in [*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg]:
                if arg is None:
                    continue
                ann = ast.unparse(arg.annotation) if arg.annotation is not None else ""
                if arg.arg in NAMES or "Scenario" in ann:
                    out.append(f"{node.lineno}: {node.name}({arg.arg}{': ' + ann if ann else ''})")
        elif isinstance(node, ast.Attribute) and node.attr == "scenario":
            out.append(f"{node.lineno}: .scenario")
        elif isinstance(node, ast.ImportFrom) and node.module == "optnav.scenario":
            out.append(f"{node.lineno}: from optnav.scenario import …")
        elif isinstance(node, ast.Import) and any(n.name == "optnav.scenario" for n in node.names):
            out.append(f"{node.lineno}: import optnav.scenario")
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_sim2d_and_perception_never_take_the_whole_scenario(package):
    found = {
        str(p.relative_to(ROOT)): uses
        for p in sorted((ROOT / package).rglob("*.py"))
        if (uses := scenario_uses(p.read_text(encoding="utf-8")))
    }
    assert not found, found


def test_the_check_sees_each_way_of_taking_the_scenario():
    """The scan finds a scenario parameter, a ``Scenario`` annotation, a ``.scenario`` read and the
    import — so the test above can fail."""
    src = (
        "from optnav.scenario import Scenario\n"
        "def a(scenario, field): return scenario.vehicle\n"
        "def b(cfg: 'Scenario'): pass\n"
        "def c(self): return self.scenario.terrain\n"
        "def d(camera, vehicle): return camera\n"
    )
    found = scenario_uses(src)
    assert len(found) == 4 and not any(": d(" in f for f in found), found


def test_the_world_reads_only_its_sections():
    """``World`` takes a :class:`~optnav.sim2d.config.WorldConfig` (a scenario's ``world``: vehicle,
    physics, terrain); a scenario's other sections are not reachable from it."""
    from optnav.scenario import load_scenario
    from optnav.sim2d.config import WorldConfig
    from optnav.sim2d.world import World

    sc = load_scenario("default", ["field.row_length=5", "route.n_paths=1"])
    assert isinstance(sc.world, WorldConfig) and sc.world.vehicle is sc.vehicle and sc.world.terrain is sc.terrain
    w = World(sc.world, stub_field(radius=0.05, bounds=(-5.0, -5.0, 5.0, 5.0)), seed=0)
    assert not hasattr(w, "scenario") and set(w.cfg._fields) == {"vehicle", "physics", "terrain"}


# The scenario parameters above the simulator typed (issue 30, item 6): a `scenario` (or `sc`)
# parameter says `Scenario`, so that mypy checks what is read off it. bench/ is the throughput
# branch's, typed there (listed by name so that each is seen, and removed from here once typed).
UNTYPED_ALLOWED = {"optnav/bench/env.py: _vector", "optnav/bench/episode.py: _with_backend", "optnav/bench/episode.py: _controller",
                   "optnav/bench/episode.py: _plain", "optnav/bench/episode.py: _trial"}


def untyped_scenario_parameters(root: Path) -> set[str]:
    out = set()
    for p in sorted((root / "optnav").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if any(a.arg in NAMES and a.annotation is None for a in [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs]):
                    out.add(f"{p.relative_to(root).as_posix()}: {node.name}")
    return out


def test_every_scenario_parameter_is_typed(tmp_path):
    assert untyped_scenario_parameters(ROOT) <= UNTYPED_ALLOWED, untyped_scenario_parameters(ROOT) - UNTYPED_ALLOWED
    (tmp_path / "optnav").mkdir()
    (tmp_path / "optnav" / "m.py").write_text("def f(scenario: 'Scenario', x): pass\ndef g(sc, y: int): pass\n")
    assert untyped_scenario_parameters(tmp_path) == {"optnav/m.py: g"}  # the check sees one
