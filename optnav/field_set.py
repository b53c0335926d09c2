"""The calibrated field set: every field the paper's observations do not rule out.

``optnav/scenarios/field_set.json`` is written by ``studies/calibrate_field.py`` (history
matching over ``studies/priors.toml``): ``set`` (what every candidate shares: the linear
actuator, the fixed look-ahead), ``candidates`` (each ``values``: dotted scenario key → value,
and what it gave on the paper's observations), ``medoid`` (the representative the paper-*
scenarios carry) and, after the hybrid prediction, ``hybrid_interval`` (paper-hybrid's rows and
turns, 5–95 % over candidates × trials, untuned).

A result "across the field set" is one run per candidate, the candidate's values laid over the
scenario (``optnav run SCENARIO --field-set``, ``optnav sweep FILE --field-set``): a
distribution over the plausible fields instead of one point.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from optnav.config import ConfigError

FIELD_SET = Path(__file__).resolve().parent / "scenarios" / "field_set.json"


def load_field_set(path: str | Path | None = None) -> dict[str, Any]:
    """The field set file (default: the shipped one); ConfigError (one line) if it cannot be used."""
    p = Path(path) if path else FIELD_SET
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"field set '{p}': no such file (studies/calibrate_field.py writes it)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"field set '{p}': cannot be read: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"field set '{p}': not UTF-8 JSON (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") from None
    if not isinstance(data, dict) or not isinstance(data.get("candidates"), list):
        raise ConfigError(f"field set '{p}': not a field set (no 'candidates' list)")
    return data


def feasible(data: dict[str, Any], path: str | Path | None = None) -> list[dict[str, Any]]:
    """The set's candidates; ConfigError (one line) if the calibration found none."""
    if not data["candidates"]:
        raise ConfigError(
            f"field set '{path or FIELD_SET}': no feasible candidate (its calibration ruled out all "
            f"{data.get('n_run', '?')} it ran; docs/results/calibrate_field.md): nothing to run across"
        )
    return data["candidates"]


def candidate_values(data: dict[str, Any], candidate: dict[str, Any]) -> dict[str, Any]:
    """Dotted key → value of one candidate: the set's shared keys, then its own."""
    return {**data.get("set", {}), **candidate["values"]}


def distinct_fields(data: dict[str, Any], ignore: tuple[str, ...]) -> dict[int, list[int]]:
    """Candidates that differ only in keys under the ``ignore`` prefixes, grouped: representative
    (the group's first candidate, in file order) → every candidate of the group, itself included.

    A study that cannot read those keys (a GPS tracker study reads no ``perception.*``) gives the
    same numbers on every candidate of a group, so it need run only the representatives."""
    groups: dict[str, list[int]] = {}
    for cand in feasible(data):
        kept = {k: v for k, v in candidate_values(data, cand).items() if not k.startswith(ignore)}
        groups.setdefault(json.dumps(kept, sort_keys=True, default=str), []).append(int(cand["candidate"]))
    return {members[0]: members for members in groups.values()}


def subset(data: dict[str, Any], candidates: list[int]) -> dict[str, Any]:
    """The field set with only the listed candidates (same ``set``, same order as the file)."""
    keep = set(candidates)
    return {**data, "candidates": [c for c in data["candidates"] if int(c["candidate"]) in keep]}


def as_overrides(values: dict[str, Any]) -> list[str]:
    """``KEY=VALUE`` overrides (TOML values) for :func:`optnav.scenario.load_scenario`."""
    def toml(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)

    return [f"{k}={toml(v)}" for k, v in values.items()]


def hybrid_interval(path: str | Path | None = None) -> dict[str, Any] | None:
    """paper-hybrid's predicted rows / turns interval of the shipped set, or None if there is none."""
    try:
        return load_field_set(path).get("hybrid_interval")
    except ConfigError:
        return None
