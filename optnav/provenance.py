"""Where a result came from: the code that made it and the configuration it ran.

- :func:`code_version`: the package version, plus ``+g<commit>`` (and ``.dirty`` with local
  edits to tracked files) when optnav runs from its own git checkout — never another
  repository's commit (a venv inside some project's checkout), never an error without git;
- :func:`scenario_hash`: 16 hex digits of SHA-256 over the resolved scenario as canonical JSON
  (sorted keys), without the keys that change no number (:data:`UNHASHED`): two runs with
  the same hash and code version ran the same configuration and seed.

Every run's ``metrics.json`` records both (:func:`optnav.experiments.run_experiment`), every
sweep row its ``code_version``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any, Mapping

import optnav as _package

if not hasattr(_package, "__version__"):  # `optnav` resolved to a folder, not to this package
    raise ImportError(
        f"'optnav' is shadowed by the folder {', '.join(getattr(_package, '__path__', []))}: Python was started "
        "above a checkout named optnav, so it imports that folder instead of the package inside it; "
        "run from inside the checkout (or anywhere else)"
    )
__version__: str = _package.__version__

UNHASHED = ("name", "description", "sim.progress", "experiment.plots")
"""Dotted scenario keys left out of :func:`scenario_hash`: labels and display switches."""

_PACKAGE_ROOT = Path(__file__).resolve().parent  # …/optnav


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=_PACKAGE_ROOT, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``"0.1.0+gf649c32a1b"`` (``….dirty`` with uncommitted edits) in optnav's own checkout,
    else the package version ``"0.1.0"`` (a wheel install, no git, git failing)."""
    top = _git("rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != _PACKAGE_ROOT.parent:
        return __version__
    described = _git("describe", "--always", "--dirty", "--abbrev=10", "--exclude=*")
    if described is None:
        return __version__
    dirty = described.endswith("-dirty")
    commit = described.removesuffix("-dirty")
    return f"{__version__}+g{commit}" + (".dirty" if dirty else "")


def _without(data: Mapping[str, Any], dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if head not in data:
        return
    if rest:
        if isinstance(data[head], dict):
            _without(data[head], rest)
    else:
        del data[head]  # type: ignore[attr-defined]


def scenario_hash(resolved: Mapping[str, Any]) -> str:
    """16 hex digits identifying a resolved scenario (``Scenario.to_json_dict()``) minus :data:`UNHASHED`."""
    data = json.loads(json.dumps(resolved))  # a deep copy in JSON's own types
    for key in UNHASHED:
        _without(data, key)
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def cache_keyed_on(dispatcher: Any, *modules: Any) -> Any:
    """A numba ``cache=True`` dispatcher whose on-disk cache is also keyed on the source of ``modules``
    (those whose jitted functions it calls), returned. Numba keys a cached function on its own file
    only, so a kernel that calls another file's jitted functions would load a stale machine-code
    copy after that file was edited; here its index's source stamp is the hash of its own stamp and
    those files, so an edit to any of them recompiles it. Where numba keeps its cache otherwise
    (another version), the dispatcher is returned as it is."""
    try:
        index = dispatcher._cache._cache_file
        own = index._source_stamp
    except AttributeError:  # pragma: no cover - another numba layout
        return dispatcher
    h = hashlib.sha256(repr(own).encode())
    for m in modules:
        h.update(Path(m.__file__).read_bytes())
    index._source_stamp = h.hexdigest()
    return dispatcher
