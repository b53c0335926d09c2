"""Typed, validated, immutable configuration.

Every section of a scenario is a frozen pydantic model that rejects unknown keys. A bad
value raises :class:`ConfigError` with one line naming the dotted key, the value and what
is allowed, before anything runs.
"""

from __future__ import annotations

import argparse
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

MAX_NESTING = 32
"""Deepest nesting of tables and arrays a scenario or sweep file may have (optnav's own need 6)."""

# how ``scenario.json`` spells the non-finite floats (JSON has none), read back as floats
_JSON_FLOATS = {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}


class ConfigError(ValueError):
    """A configuration value (or file) that cannot be used. ``str()`` is one line."""


def _accepts(annotation: Any, kind: type) -> bool:
    """Whether a field annotated ``annotation`` takes a ``kind`` (``float | None`` takes float)."""
    return annotation is kind or kind in typing.get_args(annotation) or typing.get_origin(annotation) is kind


class Section(BaseModel):
    """Base of every configuration section: frozen, strict about unknown keys and about types.

    Strict: a string is never read as a number (``row_length = "10"``), a boolean never as a
    number (``n_plots = true``), a float never as an integer; an integer is a float. TOML and
    JSON have no tuples, so a list is a tuple key's value, and JSON has no inf, so the
    ``"Infinity"`` that ``scenario.json`` holds is read back as inf (nothing else is).
    """

    # inf is a legal value (e.g. a disabled gate); dump it as "Infinity" so scenario.json reads back
    model_config = ConfigDict(
        frozen=True, extra="forbid", validate_default=True, ser_json_inf_nan="strings", strict=True
    )

    @field_validator("*", mode="before")
    @classmethod
    def _toml_and_json_spellings(cls, v: Any, info: Any) -> Any:
        ann = cls.model_fields[info.field_name].annotation
        if isinstance(v, list) and _accepts(ann, tuple):
            return tuple(v)
        if isinstance(v, str) and v in _JSON_FLOATS and _accepts(ann, float):
            return _JSON_FLOATS[v]
        return v


def key_unit(model: type[BaseModel], dotted: str) -> str | None:
    """The unit of a dotted key, from the ``[unit]`` its field's description carries
    (``key_unit(Scenario, "pure_pursuit.lookahead")`` → ``"m"``); None for a key that is not
    a field, has no unit or is dimensionless (``[-]``). For figure axes and tables."""
    import re

    head, _, rest = dotted.partition(".")
    info = model.model_fields.get(head)
    if info is None:
        return None
    if rest:
        sub = info.annotation
        return key_unit(sub, rest) if isinstance(sub, type) and issubclass(sub, BaseModel) else None
    found = re.search(r"\[([^\]]+)\]", info.description or "")
    return found.group(1) if found and found.group(1) not in ("-", "–") else None


_EXPECTED = {
    "float_type": "a number", "int_type": "an integer", "bool_type": "true or false", "string_type": "text",
    "tuple_type": "a list", "list_type": "a list", "dict_type": "a table", "model_type": "a table",
}


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the text {value!r} (a number is written without quotes)" if _is_number_text(value) else f"the text {value!r}"
    if isinstance(value, float):
        return f"the float {value!r}"
    if isinstance(value, int):
        return f"the integer {value}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "a list"
    return type(value).__name__


def _is_number_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _format_error(err: Mapping[str, Any], prefix: str = "") -> str:
    loc = ".".join(str(p) for p in err.get("loc", ()))
    key = ".".join(p for p in (prefix, loc) if p)
    msg = str(err.get("msg", "invalid value"))
    kind = str(err.get("type", ""))
    if kind == "extra_forbidden":
        return f"unknown key '{key}' (check the spelling; see `optnav scenarios --show NAME`)"
    if kind == "missing":
        return f"missing required key '{key}'"
    value = err.get("input")
    if isinstance(value, float) and math.isnan(value) and kind != "finite_number":
        return f"key '{key}' = nan: not a number" if key else "nan is not a number"
    if kind in _EXPECTED:
        msg = f"expected {_EXPECTED[kind]}, got {_kind_of(value)}"
        return f"key '{key}': {msg}" if key else msg
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if isinstance(value, Mapping) and f"'{key}." in msg:  # a nested section's own one-line error
        return msg
    if key:
        return f"key '{key}' = {value!r}: {msg}"
    return msg


def check_choice(value: Any, choices: Iterable[Any], what: str = "value") -> Any:
    """``value`` if it is one of ``choices``; else ValueError naming them (for a field validator:
    :func:`validate` turns it into the one-line ``key 'a.b' = 'x': unknown …`` message)."""
    options = list(choices)
    if value not in options:
        raise ValueError(f"unknown {what}; valid: {', '.join(map(str, options))}")
    return value


def check_range_or_set(low: float | None, high: float | None, listed: Any, name: str, strict: bool = False) -> None:
    """A value drawn from either a listed set (``name``) or a finite range [low, high] — ``low < high``
    with ``strict``, else ``low <= high`` — never both; ValueError otherwise (for a model validator)."""
    if listed is not None:
        if low is not None or high is not None:
            raise ValueError(f"give either {name} or low/high, not both")
        return
    if low is None or high is None:
        raise ValueError(f"needs low and high (or {name})")
    ordered = low < high if strict else low <= high
    if not (math.isfinite(low) and math.isfinite(high)) or not ordered:
        raise ValueError(f"needs finite low {'<' if strict else '<='} high, got low={low}, high={high}")


def validate(model: type[Section], data: Mapping[str, Any], prefix: str = "") -> Any:
    """Build ``model`` from ``data``; raise :class:`ConfigError` with a one-line message."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        extra = len(exc.errors()) - 1
        tail = f" (and {extra} more problem{'s' if extra > 1 else ''})" if extra else ""
        raise ConfigError(_format_error(first, prefix) + tail) from None


def nesting(value: Any) -> int:
    """How deeply tables and arrays nest in ``value`` (a scalar: 0); iterative, any depth."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, depth = stack.pop()
        children: Iterable[Any]
        if isinstance(node, Mapping):
            children = node.values()
        elif isinstance(node, (list, tuple)):
            children = node
        else:
            continue
        deepest = max(deepest, depth + 1)
        stack.extend((c, depth + 1) for c in children)
    return deepest


def _parse_toml(text: str, what: str) -> dict[str, Any]:
    """``tomllib.loads`` with its failures as one-line :class:`ConfigError` (``what`` names the source)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} is not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per level of nesting
        raise ConfigError(_too_deep(what, None)) from None
    except ValueError as exc:  # an integer longer than Python's int-from-text limit (4,300 digits)
        raise ConfigError(f"{what} holds a number that cannot be read ({_first_line(exc)})") from None
    depth = nesting(data)
    if depth > MAX_NESTING:
        raise ConfigError(_too_deep(what, depth))
    return data


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split(";")[0].split())
    return text or type(exc).__name__


def _too_deep(what: str, depth: int | None) -> str:
    levels = f"{depth} levels deep" if depth is not None else "too deeply to parse"
    return f"{what} is nested {levels}; at most {MAX_NESTING} levels of tables and arrays are allowed"


def load_toml(path: str | Path, what: str = "scenario file") -> dict[str, Any]:
    """Read a UTF-8 TOML file into a dict; a missing, unreadable, non-UTF-8, malformed, empty or too
    deeply nested file is a :class:`ConfigError` naming it (``what``: "scenario file", "sweep file")."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} '{p}' is a folder, not a TOML file")
    if not p.is_file():
        raise ConfigError(f"{what} '{p}' does not exist")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{what} '{p}' cannot be read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{what} '{p}' is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}); TOML files must be UTF-8"
        ) from None
    data = _parse_toml(text, f"{what} '{p}'")
    if not data:  # an empty (or comments-only) file: a truncated copy or the wrong file, never all defaults on purpose
        raise ConfigError(f"{what} '{p}' is empty: no keys")
    return data


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value``; the value is read as TOML (so 1.5, true, "x", [1, 2] work)."""
    if "=" not in item:
        raise ConfigError(f"--set '{item}': expected KEY=VALUE, e.g. vehicle.wheelbase=0.8")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set '{item}': empty key")
    label = f"--set '{item}'" if len(item) <= 80 else f"--set '{item[:60]}…'"
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # bare words are strings: --set controller.kind=nmpc
    except RecursionError:
        raise ConfigError(_too_deep(f"{label}: the value", None)) from None
    except ValueError as exc:  # an integer longer than Python's int-from-text limit (4,300 digits)
        raise ConfigError(f"{label}: the value is a number that cannot be read ({_first_line(exc)})") from None
    depth = nesting(value)
    if depth > MAX_NESTING:
        raise ConfigError(_too_deep(f"{label}: the value", depth))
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
    if isinstance(value, Mapping):
        # A table would replace the whole section: every key it leaves out would silently go
        # back to its default (and the base scenario's values with them). Keys are set one by one.
        raise ConfigError(
            f"{label}: a table would replace the whole '{key}' section, resetting every key it omits; "
            f"set keys one at a time ({key}.KEY=VALUE)"
        )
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


# ---- command-line numbers -------------------------------------------------------------------


def bounded(kind: type, *, ge: float | None = None, gt: float | None = None, le: float | None = None) -> Callable[[str], Any]:
    """An argparse ``type=`` for a number in a range, checked as a config key is: a value outside
    it (or not finite) is refused with the range in the message, e.g. ``--batch 0`` →
    ``argument --batch: 0 is out of range; allowed 1 to 4,096``."""
    def num(v: float) -> str:
        return f"{int(v):,}" if float(v).is_integer() else f"{v:,g}"

    parts = [f"≥ {num(ge)}" if ge is not None else None, f"> {num(gt)}" if gt is not None else None,
             f"≤ {num(le)}" if le is not None else None]
    allowed = f"{num(ge)} to {num(le)}" if ge is not None and le is not None and gt is None else " and ".join(p for p in parts if p)
    word = "an integer" if kind is int else "a number"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {word}; allowed {allowed}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number; allowed {allowed}")
        if (ge is not None and value < ge) or (gt is not None and value <= gt) or (le is not None and value > le):
            raise argparse.ArgumentTypeError(f"{text} is out of range; allowed {allowed}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its own messages
    return parse
