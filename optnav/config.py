"""Typed, validated, immutable configuration.

Every section of a scenario is a frozen pydantic model that rejects unknown keys. A bad
value raises :class:`ConfigError` with one line naming the dotted key, the value and what
is allowed, before anything runs.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Mapping

from pydantic import BaseModel, ConfigDict, ValidationError


class ConfigError(ValueError):
    """A configuration value (or file) that cannot be used. ``str()`` is one line."""


class Section(BaseModel):
    """Base of every configuration section: frozen, strict about unknown keys."""

    # inf is a legal value (e.g. a disabled gate); dump it as "Infinity" so scenario.json reads back
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True, ser_json_inf_nan="strings")


def _format_error(err: dict[str, Any], prefix: str = "") -> str:
    loc = ".".join(str(p) for p in err.get("loc", ()))
    key = ".".join(p for p in (prefix, loc) if p)
    msg = err.get("msg", "invalid value")
    kind = err.get("type", "")
    if kind == "extra_forbidden":
        return f"unknown key '{key}' (check the spelling; see `optnav scenarios --show NAME`)"
    if kind == "missing":
        return f"missing required key '{key}'"
    value = err.get("input")
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if key:
        return f"key '{key}' = {value!r}: {msg}"
    return msg


def validate(model: type[Section], data: Mapping[str, Any], prefix: str = "") -> Any:
    """Build ``model`` from ``data``; raise :class:`ConfigError` with a one-line message."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        extra = len(exc.errors()) - 1
        tail = f" (and {extra} more problem{'s' if extra > 1 else ''})" if extra else ""
        raise ConfigError(_format_error(first, prefix) + tail) from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file into a dict; a missing or malformed file is a :class:`ConfigError`."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scenario file '{p}' does not exist")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file '{p}' is not valid TOML: {exc}") from None


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value``; the value is read as TOML (so 1.5, true, "x", [1, 2] work)."""
    if "=" not in item:
        raise ConfigError(f"--set '{item}': expected KEY=VALUE, e.g. vehicle.wheelbase=0.8")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set '{item}': empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # bare words are strings: --set controller.kind=nmpc
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``key=value`` override set (nested by dots)."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        set_dotted(out, ".".join(path), value, label=f"--set '{item}'")
    return out


def set_dotted(data: dict[str, Any], key: str, value: Any, label: str | None = None) -> None:
    """Set ``data["a"]["b"] = value`` for ``key = "a.b"``, creating sections as needed (in place)."""
    label = label or f"key '{key}'"
    parts = key.split(".")
    if any(not p for p in parts):
        raise ConfigError(f"{label}: empty part in dotted key")
    node = data
    for part in parts[:-1]:
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"{label}: '{part}' is a value, not a section")
        node = nxt
    node[parts[-1]] = value


def deep_merge(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive dict merge; values in ``top`` win."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out
