"""The GUID_* parameter table (validation through the field config, persistence), its
PARAM_VALUE encoding, and DecisionStep.reconfigure (a change between decisions keeps
the track)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.config import load_config
from companion.errors import ConfigError
from companion.guidance import POLICIES
from companion.mavlink import constants as mc
from companion.mavlink.params import param_id, param_value_fields
from companion.params import PARAMS, ParamDef, ParamTable, params_path
from companion.step import DecisionStep
from companion.testing.site import SYS, field_config
from companion.types import RadarMeasurement, UAVState
from companion.vehicle import Authority, Snapshot, StateSample


def table(path: Path | None = None) -> ParamTable:
    return ParamTable(load_config(None), path)


def test_the_documented_names_and_policy_numbers() -> None:
    t = table()
    assert {"GUID_ENABLE", "GUID_POLICY", "GUID_HORIZON", "GUID_MARGIN"} <= set(t.names())
    assert list(POLICIES)[:4] == ["none", "penalty", "hierarchical", "constrained"]
    for number, policy in enumerate(["none", "penalty", "hierarchical", "constrained"]):
        assert t.set("GUID_POLICY", float(number)).ok
        assert t.config.guidance.policy == policy and t.value("GUID_POLICY") == number
    assert all(len(n) <= 16 for n in t.names())


def test_values_are_validated_by_the_field_config() -> None:
    t = table()
    for name, bad, why in (("GUID_HORIZON", 99.0, "must be <= 50"),
                           ("GUID_HORIZON", 2.5, "not a whole number"),
                           ("GUID_MARGIN", -1.0, "must be >= 0"),
                           ("GUID_ENABLE", 2.0, "must be 0 or 1"),
                           ("GUID_POLICY", 9.0, "must be 0..3"),
                           ("GUID_MARGIN", math.nan, "not a finite number")):
        old = t.value(name)
        result = t.set(name, bad)
        assert not result.ok and result.value == old and why in result.reason, (name, result)
    assert t.take_change() is None and t.config == load_config(None)
    assert not t.set("GUID_NOPE", 1.0).ok


def test_a_change_is_taken_once_with_its_notes() -> None:
    t = table()
    assert t.set("GUID_MARGIN", 12.300000190734863).ok  # the float32 the wire carries
    assert t.config.guidance.margin_m == 12.3
    assert t.set("GUID_ENABLE", 0.0).ok and not t.enabled
    change = t.take_change()
    assert change is not None and change.config.guidance.margin_m == 12.3
    assert change.notes == ("GUID_MARGIN=12.3 (guidance.margin_m = 12.3)",
                            "GUID_ENABLE=0 (runtime.enable = False)")
    assert t.take_change() is None
    assert t.set("GUID_MARGIN", 12.3).ok and t.take_change() is None  # unchanged: no note


def test_a_parameter_whose_setting_does_not_exist_is_left_out(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("companion.params.PARAMS", (*PARAMS, ParamDef("GUID_X", "guidance.x")))
    assert "GUID_X" not in table().names()


def test_parameters_persist_beside_the_config(tmp_path: Path) -> None:
    assert params_path(tmp_path / "field.yaml", "logs") == tmp_path / "field.params.yaml"
    assert params_path(None, tmp_path / "logs") == tmp_path / "logs" / "params.yaml"
    path = tmp_path / "field.params.yaml"
    t = table(path)
    assert t.set("GUID_POLICY", 3.0).ok and t.set("GUID_MARGIN", 20.5).ok
    assert t.set("GUID_HORIZON", 99.0).ok is False
    again = ParamTable.open(load_config(None), path)
    assert again.config.guidance.policy == "constrained"
    assert again.config.guidance.margin_m == 20.5 and again.config.guidance.horizon == 5
    assert again.take_change() is None  # the start-up configuration is no change
    assert ParamTable.open(load_config(None), tmp_path / "none.yaml").config == load_config(None)


@pytest.mark.parametrize(("text", "key"), [("GUID_HORIZON: 99\n", "GUID_HORIZON"),
                                           ("GUID_WHAT: 1\n", "GUID_WHAT"),
                                           ("GUID_POLICY: constrained\n", "GUID_POLICY"),
                                           ("[1, 2]\n", None), ("a: [\n", None)])
def test_a_bad_parameter_file_names_the_file_and_key(tmp_path: Path, text: str,
                                                     key: str | None) -> None:
    path = tmp_path / "field.params.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        ParamTable.open(load_config(None), path)
    assert str(path) in str(err.value) and (key is None or key in str(err.value))


def test_param_value_encoding() -> None:
    t = table()
    policy = param_value_fields(t, "GUID_POLICY")
    assert policy == {"param_id": "GUID_POLICY", "param_value": 2.0,
                      "param_type": mc.MAV_PARAM_TYPE_INT32, "param_count": len(t.defs),
                      "param_index": t.names().index("GUID_POLICY")}
    assert param_value_fields(t, "GUID_MARGIN")["param_type"] == mc.MAV_PARAM_TYPE_REAL32
    assert param_id({"param_id": "GUID_POLICY\x00\x00\x00\x00\x00"}) == "GUID_POLICY"
    assert param_id({"param_id": b"GUID_ENABLE\x00"}) == "GUID_ENABLE"


# -- DecisionStep.reconfigure ----------------------------------------------------------


def _snapshot(t_ms: int, uav: UAVState) -> Snapshot:
    return Snapshot(StateSample(t_ms, uav, 120.0), (), (0.0, 0.0), Authority(True))


def test_reconfigure_keeps_the_track_and_notes_the_next_decision() -> None:
    cfg = field_config(**{"mavlink.system_id": SYS})
    step = DecisionStep(cfg.guidance_config())
    uav = UAVState(-200.0, -100.0, 20.0, math.pi / 2)
    step.core.on_radar(RadarMeasurement(0.0, 250.0, 0.6), uav)
    tracker = step.core.tracker
    assert tracker.initialised
    first = step.decide(_snapshot(0, uav))
    assert first.notes == ()

    same = step.core
    step.reconfigure(cfg.guidance_config(), ["nothing changed"])
    assert step.core is same  # an equal config rebuilds nothing
    t = table()
    assert t.set("GUID_POLICY", 3.0).ok and t.set("GUID_HORIZON", 7.0).ok
    change = t.take_change()
    assert change is not None
    step.reconfigure(change.config.guidance_config(), change.notes)
    assert step.policy_name == "constrained" and step.config.guidance.horizon == 7
    assert step.core.tracker is tracker and tracker.initialised  # the track is kept
    second = step.decide(_snapshot(1000, uav))
    assert second.notes == ("nothing changed", *change.notes)
    assert second.decision.plan.shape == (2, 7)
    assert step.decide(_snapshot(2000, uav)).notes == ()
