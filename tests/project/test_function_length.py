"""No function in ``optnav/`` runs over 100 lines (a maintainer reads one job per function; issue 30).
The simulator's hot loop is no exception: ``World.step`` drives the force code of ``optnav.sim2d.world_tick``."""

from __future__ import annotations

import ast
from pathlib import Path
from repo_paths import ROOT

LIMIT = 100
EXEMPT: set[tuple[str, str]] = set()  # (file, Class.function) allowed over LIMIT: none


def long_functions(root: Path, limit: int = LIMIT) -> list[tuple[str, str, int]]:
    """(file, Class.function, lines) of every function over ``limit`` lines below ``root``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for parent in ast.walk(tree):
            for node in ast.iter_child_nodes(parent):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = node.end_lineno - node.lineno + 1
                    name = f"{parent.name}.{node.name}" if isinstance(parent, ast.ClassDef) else node.name
                    if n > limit:
                        out.append((str(path.relative_to(root.parent)), name, n))
    return out


def test_no_function_over_100_lines():
    found = [f for f in long_functions(ROOT / "optnav") if (f[0], f[1]) not in EXEMPT]
    assert not found, found


def test_the_length_check_counts_a_long_function(tmp_path):
    pkg = tmp_path / "optnav"
    pkg.mkdir()
    body = "\n".join(f"        x{i} = {i}" for i in range(LIMIT))
    (pkg / "m.py").write_text(f"def short():\n    return 1\n\n\nclass C:\n    def long(self):\n{body}\n")
    assert long_functions(pkg) == [("optnav/m.py", "C.long", LIMIT + 1)]
