"""Pages generated at build time (mkdocs-gen-files): the key reference from the scenario's pydantic
models, and one API reference page per optnav module from its docstrings (mkdocstrings)."""

from __future__ import annotations

import pkgutil
import types
import typing
from pathlib import Path

import mkdocs_gen_files
from pydantic import BaseModel

import optnav
from optnav.scenario import Scenario


def _type(annotation) -> str:
    if isinstance(annotation, type) and not isinstance(annotation, types.GenericAlias):
        return annotation.__name__
    text = str(annotation).replace("typing.", "")
    return text.replace("NoneType", "None")


def _bounds(info) -> str:
    parts = []
    for m in info.metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            v = getattr(m, attr, None)
            if v is not None:
                parts.append(f"{sign} {v}")
    args = typing.get_args(info.annotation)
    if typing.get_origin(info.annotation) is typing.Literal:
        parts.append(" / ".join(f"`{a}`" for a in args))
    return ", ".join(parts)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _default(info) -> str:
    if info.is_required():
        return "(required)"
    v = info.default
    if isinstance(v, BaseModel):
        return ""
    if isinstance(v, float):
        return f"`{v:g}`"
    return f"`{v!r}`" if not isinstance(v, str) else f'`"{v}"`'


def key_tables(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Markdown: one table per section of ``model``, every key with type, default, range, meaning."""
    rows, subs = [], []
    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            subs.append((name, ann))
            continue
        key = f"{prefix}{name}"
        rows.append(f"| `{key}` | {_cell(_type(ann))} | {_cell(_default(info))} | {_cell(_bounds(info))} | {_cell(info.description or '')} |")
    out: list[str] = []
    if rows:
        out += [f"## `[{prefix.rstrip('.')}]`" if prefix else "## top level", "",
                "| key | type | default | allowed | meaning |", "|---|---|---|---|---|", *rows, ""]
    for name, sub in subs:
        out += key_tables(sub, f"{prefix}{name}.")
    return out


with mkdocs_gen_files.open("guide/keys.md", "w") as f:
    f.write("# Every scenario key\n\n")
    f.write("Generated from the scenario's pydantic models (`optnav.scenario.Scenario` and its sections) when the "
            "site is built: each key's type, default, allowed range and meaning, as `optnav scenarios --show NAME` "
            "prints them for one scenario. A value outside the range is refused when the scenario loads, naming the "
            "key, the value and the range. A plug-in's own `[controller.params]` are its `config_model`'s.\n\n")
    f.write("\n".join(key_tables(Scenario)) + "\n")

# ---- API reference ------------------------------------------------------------------------------

modules = sorted(m.name for m in pkgutil.walk_packages(optnav.__path__, "optnav.") if not m.name.endswith("__main__"))
lines = ["# API reference", "", "Generated from the docstrings. Start from the public API, [`optnav`](optnav.md) "
         "(`load_scenario`, `run`, `run_episode`, `Controller`, `Action`, ...); layers, lowest first: see the "
         "[architecture](../architecture.md).", ""]
for name in ["optnav"] + modules:
    rel = Path("reference", *name.split(".")[1:]) if name != "optnav" else Path("reference", "optnav")
    page = rel.with_suffix(".md") if name != "optnav" else Path("reference", "optnav.md")
    if any(m.startswith(name + ".") for m in modules):  # a package: its page is its index
        page = rel / "index.md" if name != "optnav" else page
    with mkdocs_gen_files.open(page, "w") as f:
        f.write(f"# `{name}`\n\n::: {name}\n")
    depth = name.count(".")
    lines.append(f"{'  ' * max(depth - 1, 0)}- [`{name}`]({page.relative_to('reference').as_posix()})")
with mkdocs_gen_files.open("reference/index.md", "w") as f:
    f.write("\n".join(lines) + "\n")
