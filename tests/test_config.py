"""Scenario loading: defaults ← TOML ← overrides; bad values refused with one line."""

import pytest

from optnav.config import ConfigError, apply_overrides, parse_override
from optnav.scenario import builtin_names, load_scenario


def test_builtins_load():
    assert "default" in builtin_names()
    for name in builtin_names():
        s = load_scenario(name)
        assert s.name == name


def test_overrides_typed():
    s = load_scenario("default", ["vehicle.wheelbase=0.8", "field.n_plots=3", "seed=7"])
    assert s.vehicle.wheelbase == 0.8 and s.field.n_plots == 3 and s.seed == 7
    assert parse_override("controller.kind=nmpc") == (["controller", "kind"], "nmpc")
    assert parse_override("a=[1, 2]") == (["a"], [1, 2])


@pytest.mark.parametrize(
    "override, needle",
    [
        ("vehicle.wheelbase=-1", "vehicle.wheelbase"),
        ("field.row_spacing=0", "field.row_spacing"),
        ("vehicle.bogus=1", "unknown key 'vehicle.bogus'"),
        ("field.n_plots=\"many\"", "field.n_plots"),
        ("route.turn_radius=0.3", "route.turn_radius"),
    ],
)
def test_bad_values_named(override, needle):
    with pytest.raises(ConfigError) as exc:
        load_scenario("default", [override])
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


def test_bad_sources(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nwheelbase = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="unknown scenario"):
        load_scenario("no-such-builtin")
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        apply_overrides({}, ["novalue"])


def test_toml_file_with_base(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('base = "default"\nname = "mine"\n[vehicle]\nwheelbase = 0.7\n')
    s = load_scenario(f)
    assert s.name == "mine" and s.vehicle.wheelbase == 0.7 and s.field.n_plots == 2


def test_resolved_scenario_json_reads_back():
    """scenario.json (written by every run) must load again, inf values included."""
    import json

    from optnav.scenario import scenario_from_dict

    for name in builtin_names():
        s = load_scenario(name)
        text = json.dumps(s.to_json_dict(), allow_nan=False)
        assert scenario_from_dict(json.loads(text)) == s
