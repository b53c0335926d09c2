"""Heavy libraries load only when a run needs them (issue 29): a scenario, a GPS run's modules
and ``optnav --version`` import no torch, JAX, CasADi or matplotlib."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("torch", "jax", "casadi", "matplotlib")


def _loaded(code: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    probe = f"{code}\nimport sys\nprint('loaded:' + ','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    line = [s for s in out.stdout.splitlines() if s.startswith("loaded:")][-1]
    return [m for m in line[len("loaded:"):].split(",") if m]


def test_scenario_and_gps_modules_import_no_heavy_library():
    assert _loaded("import optnav.scenario, optnav.experiments.gps_trials, optnav.navigators.gps") == []


def test_navigator_modules_load_numba_only_when_a_kernel_runs():
    # the operator's compiled rollout, the pursuit and world kernels are imported when an episode starts
    code = "import optnav.scenario, optnav.experiments.gps_trials, optnav.navigators.gps, optnav.navigators.operator"
    assert _loaded(code, ("numba",)) == []
    assert _loaded("import optnav.models.bicycle_kernels", ("numba",)) == ["numba"]


def test_version_imports_no_heavy_library():
    code = "from optnav.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass"
    assert _loaded(code) == []


def test_dwa_still_loads_jax_when_used():
    assert _loaded("from optnav.planners.dwa import DWA") == ["jax"]


def test_the_public_api_is_lazy_and_names_the_real_objects():
    """``import optnav`` loads none of the API's modules; each name, used, is its module's own object."""
    code = "import optnav"
    assert _loaded(code, ("optnav.scenario", "optnav.experiments", "optnav.messages", *HEAVY)) == []
    import optnav
    from optnav.experiments import run_experiment
    from optnav.experiments.episode import run_episode
    from optnav.messages import Action, Controller
    from optnav.scenario import load_scenario

    assert (optnav.load_scenario, optnav.run, optnav.run_episode) == (load_scenario, run_experiment, run_episode)
    assert (optnav.Controller, optnav.Action) == (Controller, Action)
    assert set(optnav.__all__) == {"__version__", *optnav._LAZY} and set(optnav.__all__) <= set(dir(optnav))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        optnav.nope  # noqa: B018
