"""The sim autopilot's parameter table: ArduPlane's names, types, defaults, overrides."""

from __future__ import annotations

import pytest

from sim_autopilot.autopilot.params import (
    PARAMETERS,
    SPECS,
    ParamError,
    autopilot_params,
    validate_overrides,
)

#: Names the brief of the sim promises, with ArduPlane's defaults.
ARDUPLANE_DEFAULTS = {
    "AIRSPEED_MIN": 9, "AIRSPEED_MAX": 22, "AIRSPEED_CRUISE": 12, "ROLL_LIMIT_DEG": 45,
    "STALL_PREVENTION": 1, "WP_LOITER_RAD": 60, "FENCE_ENABLE": 0, "FENCE_ACTION": 1,
    "FENCE_RADIUS": 300, "FENCE_ALT_MAX": 100, "FENCE_TYPE": 4, "FENCE_MARGIN": 2,
    "FENCE_ALT_MIN": -10, "RTL_ALTITUDE": 100, "Q_ENABLE": 0, "Q_GUIDED_MODE": 0,
}


def test_one_declaration_per_parameter_with_a_unit_slot_and_a_description() -> None:
    names = [s.name for s in PARAMETERS]
    assert len(names) == len(set(names))
    assert all(s.doc and len(s.name) <= 16 for s in PARAMETERS)  # MAVLink param_id is 16 chars
    for name, default in ARDUPLANE_DEFAULTS.items():
        assert SPECS[name].default == default, name


def test_table_serves_the_defaults_as_float32_in_declaration_order() -> None:
    table = autopilot_params()
    assert table.value("AIRSPEED_MAX") == 22.0
    assert [p.name for p in table] == [s.name for s in PARAMETERS if s.name != "Q_GUIDED_MODE"]
    assert table.index("SYSID_THISMAV") == 0 and table.by_index(len(table)) is None
    assert table.get("ARSPD_FBW_MIN") is None and table.set("ARSPD_FBW_MIN", 1.0) is None


def test_q_group_appears_only_with_q_enable() -> None:
    assert "Q_GUIDED_MODE" not in autopilot_params()
    table = autopilot_params({"Q_ENABLE": 1, "Q_GUIDED_MODE": 1})
    assert table.value("Q_GUIDED_MODE") == 1.0


def test_integer_parameters_round_and_saturate_on_set() -> None:
    table = autopilot_params()
    param = table.set("WP_LOITER_RAD", 75.6)
    assert param is not None and param.value == 76.0
    assert table.set("WP_LOITER_RAD", 1e9) is not None and table.value("WP_LOITER_RAD") == 32767
    assert table.set("ROLL_LIMIT_DEG", float("nan")) is None


def test_sim_defaults_and_overrides_apply_in_that_order() -> None:
    table = autopilot_params({"AIRSPEED_MAX": 30}, SYSID_THISMAV=7, AIRSPEED_MAX=25)
    assert table.value("SYSID_THISMAV") == 7 and table.value("AIRSPEED_MAX") == 30
    with pytest.raises(KeyError):
        autopilot_params(NO_SUCH=1)


@pytest.mark.parametrize(("overrides", "name", "reason"), [
    ({"ARSPD_FBW_MIN": 12}, "ARSPD_FBW_MIN", "now calls it AIRSPEED_MIN"),
    ({"NO_SUCH_PARAM": 1}, "NO_SUCH_PARAM", "unknown ArduPlane parameter"),
    ({"AIRSPEED_MAX": 12.5}, "AIRSPEED_MAX", "integer"),
    ({"AIRSPEED_MAX": 500}, "AIRSPEED_MAX", "5..100"),
    ({"FENCE_ACTION": 4}, "FENCE_ACTION", "one of 0, 1, 6, 7, 8"),
    ({"STALL_PREVENTION": True}, "STALL_PREVENTION", "a number"),
    ({"ROLL_LIMIT_DEG": float("inf")}, "ROLL_LIMIT_DEG", "finite"),
    ({"AIRSPEED_MIN": 25, "AIRSPEED_MAX": 20}, "AIRSPEED_MIN", "must not exceed"),
])
def test_bad_overrides_name_the_parameter(overrides: dict[str, float], name: str,
                                          reason: str) -> None:
    with pytest.raises(ParamError, match=reason) as info:
        validate_overrides(overrides)
    assert info.value.param_name == name
