"""The quick rover that mechanism tests drive, whatever the calibrated field's medoid is.

The paper-* scenarios take the calibrated field (``optnav/scenarios/paper-field.toml``: a slow
linear steering actuator, the paper's fixed look-ahead, the antenna ahead of the axle, a recording
that may keep RTK-float stretches). A test of a navigator's mechanism on a few-metre field pins
the hardware it was written for instead, so the calibration can move without moving the
mechanism under test: an RC servo at 90°/s, the speed-scaled look-ahead 0.4 m + 0.6 s · v, the
antenna over the rear axle, a recording held at RTK fixed.
"""

from optnav.field_set import as_overrides
from optnav.sweep.design import flatten_keys

# as a nested scenario table (tests that build scenarios from dicts) and as --set overrides
KIND_HARDWARE_TABLE = {
    "vehicle": {"steer_actuator": "servo", "steer_time_constant": 0.12, "antenna_x": 0.0},
    "pure_pursuit": {"lookahead": 0.4, "lookahead_gain": 0.6},
    "navigation": {"record_rtk_fixed": True},
    "sensors": {"gps": {"float_model": "white"}},
}
KIND_HARDWARE = as_overrides(flatten_keys(KIND_HARDWARE_TABLE))
