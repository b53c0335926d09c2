"""log.parquet describes itself: real dtypes (int, bool, categorical), units and code_version in
the Arrow schema metadata, and a controller info key that clashes with a column is refused."""

from __future__ import annotations

import json
import math
import types

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from optnav.config import ConfigError
from optnav.experiments.episode import LOG_COLUMNS, LOG_UNITS, _EpisodeLog, log_units
from optnav.files import column_unit, read_log_metadata, write_log_parquet
from optnav.messages import Action, Observation, TrueState
from optnav.provenance import code_version


def _obs(t: float) -> Observation:
    return Observation(t=t, truth=TrueState(t=t, x=t, y=0.0, yaw=0.0, vx=0.5, vy=0.0, yaw_rate=0.0, steer=0.0))


def _record(infos) -> _EpisodeLog:
    rec = _EpisodeLog()
    for k, info in enumerate(infos):
        rec.tick(_obs(0.05 * k), Action(motor=0.2, steer=0.0, info=info), 0.2, k // 2)
    return rec


def test_the_log_keeps_each_columns_own_dtype():
    infos = [{"mode": "wait", "gps_fused": 0, "perc_ok": True, "lat_m": math.nan},
             {"mode": "gps", "gps_fused": 1, "perc_ok": False, "lat_m": 0.1},
             {"mode": "dwa", "gps_fused": 2, "perc_ok": None, "lat_m": 0.2}]
    log = _record(infos).table()
    assert log["crop_contacts"].dtype == np.int64 and log["t"].dtype == np.float64
    assert isinstance(log["mode"].dtype, pd.CategoricalDtype) and list(log["mode"]) == ["wait", "gps", "dwa"]
    assert log["gps_fused"].dtype == np.int64
    assert str(log["perc_ok"].dtype) == "boolean" and log["perc_ok"].isna().tolist() == [False, False, True]
    assert log["lat_m"].dtype == np.float64


def test_an_info_key_that_clashes_with_a_log_column_is_refused_at_once():
    rec = _EpisodeLog()
    with pytest.raises(ConfigError, match=r"'steer'.*clash") as exc:
        rec.tick(_obs(0.0), Action(motor=0.0, steer=0.0, info={"steer": 1.0, "mine": 2.0}), 0.0, 0)
    assert "\n" not in str(exc.value)
    assert rec.infos == []  # nothing half-logged


def test_parquet_schema_holds_units_and_code_version_and_round_trips_dtypes(tmp_path):
    log = _record([{"mode": "gps", "est_err_m": 0.01, "gps_fused": 3}] * 4).table()
    units = {**LOG_UNITS, "gps_fused": "count"}
    path = write_log_parquet(tmp_path / "log.parquet", log, events=[(0.1, "mode wait->gps")], metadata={"seed": 3}, units=units)
    schema = pq.read_schema(path)
    meta = schema.metadata
    got_units = json.loads(meta[b"units"])
    assert got_units["x"] == "m" and got_units["t"] == "s" and got_units["yaw"] == "rad" and got_units["v"] == "m/s"
    assert got_units["est_err_m"] == "m" and got_units["gps_fused"] == "count" and got_units["mode"] == ""
    assert set(got_units) == set(log.columns)
    assert meta[b"code_version"].decode() == code_version()
    assert schema.field("x").metadata[b"unit"] == b"m"
    assert str(schema.field("mode").type).startswith("dictionary")  # categorical on disk
    back = pd.read_parquet(path)
    assert isinstance(back["mode"].dtype, pd.CategoricalDtype) and back["crop_contacts"].dtype == np.int64
    assert back.attrs["units"] == got_units and back.attrs["code_version"] == code_version()
    extra = read_log_metadata(path)
    assert extra["seed"] == 3 and extra["events"] == [[0.1, "mode wait->gps"]] and extra["units"] == got_units


def test_units_come_from_the_runner_the_controller_then_the_name():
    assert set(LOG_UNITS) == set(LOG_COLUMNS)
    assert column_unit("path_s_m") == "m" and column_unit("heading_deg") == "deg" and column_unit("v_mps") == "m/s"
    assert column_unit("mystery") == "" and column_unit("mystery", {"mystery": "kg"}) == "kg"
    log = pd.DataFrame({c: [0.0] for c in LOG_COLUMNS} | {"k_gain": [1.0], "est_err_m": [0.0]})
    result = types.SimpleNamespace(log=log, extras={"info_units": {"k_gain": "1/s", "x": "ft"}})
    units = log_units(result)
    assert units["k_gain"] == "1/s" and units["est_err_m"] == "m"
    assert units["x"] == "m"  # a controller cannot rename the runner's own units
