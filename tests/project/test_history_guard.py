"""History stays out of the product: no dates, issue numbers, commit hashes, /tmp paths or
work-log phrases in the README, the docs' guide pages, docstrings, comments and scenario
descriptions. What changed when belongs in CHANGELOG.md; research narrative in docs/notes/
(dated notes), both exempt, as are the generated tables in docs/results/ (their stamps carry the
date and commit on purpose)."""

from __future__ import annotations

import ast
import io
import re
import tokenize
import tomllib
from pathlib import Path

import pytest
from repo_paths import ROOT


# what a line of history looks like
PATTERNS = {
    "date": re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b"),
    "issue number": re.compile(r"\bissues? #?\d+\b|(?<![\w&])#\d{1,4}\b(?!\s*[\]\)]?\s*=)", re.IGNORECASE),
    "commit hash": re.compile(r"(?<![\w./-])(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,12}(?![\w-])"),
    "/tmp path": re.compile(r"/tmp/"),
    "work-log phrase": re.compile(
        r"\bthe lead(?:'s)?\b|\bnot adopted\b|\b(?:this|that|first|second|third|fourth|last|next) session\b"
        r"|\btoday(?:'s)?\b|\byesterday\b|\bbefore the fix\b|\bafter the fix\b|\bwork[- ]log\b|\bwe tried\b",
        re.IGNORECASE,
    ),
}
# names that look like history but are not: a shipped file named for the checkpoint it was fitted on
ALLOWED = re.compile(r"error_model_crdld_b06af14(?:\.json)?|b06af14's fit")


NOTE_LINK = re.compile(r"\]\((?:\.\./)*(?:docs/)?notes/[^)]*\)")  # a link to a dated note is how the guide points at history


def offences(text: str) -> list[tuple[str, str]]:
    """(kind, the matching text) of every history marker in ``text``."""
    text = NOTE_LINK.sub("]()", ALLOWED.sub("", text))
    return [(kind, m.group(0)) for kind, pat in PATTERNS.items() for m in pat.finditer(text)]


def _python_prose(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every docstring and comment of a Python file."""
    src = path.read_text()
    out: list[tuple[int, str]] = []
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            out.append((tok.start[0], tok.string))
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                line = node.body[0].lineno if node.body else 1
                out += [(line + i, t) for i, t in enumerate(doc.splitlines())]
    return out


def _markdown_lines(path: Path) -> list[tuple[int, str]]:
    return list(enumerate(path.read_text().splitlines(), start=1))


def _scenario_descriptions(path: Path) -> list[tuple[int, str]]:
    data = tomllib.loads(path.read_text())
    found: list[tuple[int, str]] = []

    def walk(d):
        if isinstance(d, dict):
            for k, v in d.items():
                if k == "description" and isinstance(v, str):
                    found.append((0, v))
                else:
                    walk(v)
        elif isinstance(d, list):
            for v in d:
                walk(v)

    walk(data)
    comments = [(i, line) for i, line in enumerate(path.read_text().splitlines(), start=1) if line.lstrip().startswith("#")]
    return found + comments


def product_texts(root: Path = ROOT) -> dict[str, list[tuple[int, str]]]:
    """What the guard reads: file (relative) → (line, text)."""
    texts: dict[str, list[tuple[int, str]]] = {}
    readme = root / "README.md"
    if readme.exists():
        texts["README.md"] = _markdown_lines(readme)
    docs = root / "docs"
    for p in sorted(docs.rglob("*.md")) if docs.is_dir() else []:
        rel = p.relative_to(docs).parts
        if rel[0] in ("notes", "results"):
            continue
        texts[str(p.relative_to(root))] = _markdown_lines(p)
    for folder in ("optnav", "studies", "examples"):
        for p in sorted((root / folder).rglob("*.py")):
            texts[str(p.relative_to(root))] = _python_prose(p)
    for pattern in ("optnav/scenarios/*.toml", "studies/*.toml", "examples/*.toml"):
        for p in sorted(root.glob(pattern)):
            texts[str(p.relative_to(root))] = _scenario_descriptions(p)
    return texts


def report(texts: dict[str, list[tuple[int, str]]]) -> list[str]:
    return [f"{name}:{line}: {kind} {hit!r}" for name, lines in texts.items() for line, text in lines for kind, hit in offences(text)]


def test_product_has_no_history():
    found = report(product_texts())
    assert not found, f"{len(found)} history marker(s) in the product (move them to docs/notes/ or CHANGELOG.md):\n" + "\n".join(found[:40])


@pytest.mark.parametrize(
    "line",
    [
        "The calibrated field (2026-12-18) gives 8.4 cm.",
        "Fixed in issue 11 part 5.",
        "See #26 for the plan.",
        "the lead's run on fa242cd gave 3.5 cm",
        "a script kept in /tmp/check.py",
        "tried with --ema 0.99, not adopted",
    ],
)
def test_guard_catches_a_dated_line_in_the_readme(tmp_path, line):
    """The guard fails when a line of history is added to the README (here, a copy of it)."""
    readme = (ROOT / "README.md").read_text()
    (tmp_path / "README.md").write_text(readme + "\n" + line + "\n")
    found = report({"README.md": _markdown_lines(tmp_path / "README.md")})
    assert found and all(f.startswith("README.md:") for f in found), found


@pytest.mark.parametrize(
    "line",
    [
        "lookahead 1.2 m, 8.3 cm mean over 4 trials",
        "seed = 20261218",
        "the colour #0072B2 and the U-Net at 128 × 128",
        "sha256 of the checkpoint in error_model_crdld_b06af14.json",
        "x = a[1]  # 2 samples",
    ],
)
def test_guard_lets_ordinary_text_through(line):
    assert offences(line) == []
