"""Scenario files (docs/conventions.md): bundled scenarios, loading, validation errors."""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
import yaml
from pydantic import ValidationError

from companion.errors import ConfigError, GuidanceError
from sim_autopilot.world.scenario import Scenario, bundled_scenarios, load_scenario, parse_scenario

BUNDLED = ("reference", "crossing", "corridor")


def bundled_path(name: str) -> Path:
    res = resources.files("sim_autopilot") / "scenarios" / f"{name}.yaml"
    return Path(str(res))


def reference_dict() -> dict[str, Any]:
    data = yaml.safe_load(bundled_path("reference").read_text())
    assert isinstance(data, dict)
    return data


def write(tmp_path: Path, data: Any, name: str = "scn.yaml") -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return p


def config_error(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    return info.value


def assert_one_line_naming(exc: ConfigError, path: Path, key: str | None) -> str:
    msg = str(exc)
    assert "\n" not in msg and "\r" not in msg, msg
    assert path.name in msg, msg
    if key is not None:
        assert key in msg, msg
        assert exc.key == key
    return msg


# -- bundled scenarios --------------------------------------------------------------

def test_bundled_scenarios_lists_the_three_shipped_names() -> None:
    names = bundled_scenarios()
    assert set(BUNDLED) <= set(names)
    assert names == sorted(names)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_scenario_loads_by_name_and_by_path_identically(name: str) -> None:
    by_name = load_scenario(name)
    path = bundled_path(name)
    assert path.is_file()
    by_path = load_scenario(path)
    by_str = load_scenario(str(path))
    assert isinstance(by_name, Scenario)
    assert by_name == by_path == by_str
    assert by_name.name == name
    assert by_name.duration_s > 0
    assert by_name.obstacles, "every bundled scenario has at least one obstacle"


def test_bundled_scenario_contents_are_what_the_files_say() -> None:
    ref = load_scenario("reference")
    assert ref.target.path is None
    assert (ref.target.vel_north, ref.target.vel_east) == (0.0, 15.0)
    assert ref.obstacles[0].east == 1200 and ref.obstacles[0].r_nofly < ref.obstacles[0].r_danger
    corridor = load_scenario("corridor")
    assert corridor.target.path is not None and len(corridor.target.path) >= 2
    assert corridor.target.speed is not None and corridor.target.speed > 0
    crossing = load_scenario("crossing")
    assert any(ob.vel_north != 0 or ob.vel_east != 0 for ob in crossing.obstacles)


def test_a_copy_written_to_disk_loads_equal_to_the_bundled_one(tmp_path: Path) -> None:
    p = write(tmp_path, reference_dict())
    assert load_scenario(p) == load_scenario("reference")


def test_unknown_name_is_a_config_error_listing_the_bundled_ones() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario("no_such_scenario_xyz")
    msg = str(info.value)
    assert "no_such_scenario_xyz" in msg and "\n" not in msg
    for name in BUNDLED:
        assert name in msg


def test_config_error_is_under_the_package_root() -> None:
    assert issubclass(ConfigError, GuidanceError)


def test_scenario_model_is_frozen() -> None:
    sc = load_scenario("reference")
    with pytest.raises(ValidationError, match="frozen"):
        sc.duration_s = 1.0  # type: ignore[misc]
    short = sc.model_copy(update={"duration_s": 20.0})
    assert short.duration_s == 20.0 and sc.duration_s == 150.0


# -- validation: one line naming the file and the dotted key ------------------------

def _mutated(edit: Any) -> dict[str, Any]:
    data = copy.deepcopy(reference_dict())
    edit(data)
    return data


CASES: list[tuple[str, Any, str]] = [
    ("unknown top-level key", lambda d: d.update(colour="red"), "colour"),
    ("unknown nested key", lambda d: d["uav"].update(wingspan=3), "uav.wingspan"),
    ("unknown obstacle key", lambda d: d["obstacles"][0].update(height=3), "obstacles.0.height"),
    ("missing top-level key", lambda d: d.pop("duration_s"), "duration_s"),
    ("missing nested key", lambda d: d["radar"].pop("sigma_r"), "radar.sigma_r"),
    ("missing limit", lambda d: d["uav"]["limits"].pop("bank_max_deg"),
     "uav.limits.bank_max_deg"),
    ("r_nofly > r_danger", lambda d: d["obstacles"][0].update(r_nofly=200, r_danger=150),
     "obstacles.0"),
    ("bad type in an obstacle", lambda d: d["obstacles"][0].update(r_nofly="wide"),
     "obstacles.0.r_nofly"),
    ("negative radius", lambda d: d["obstacles"][0].update(r_nofly=-1), "obstacles.0.r_nofly"),
    ("speed above limits", lambda d: d["uav"].update(speed=45), "uav"),
    ("speed below limits", lambda d: d["uav"].update(speed=5), "uav"),
    ("speed_min > speed_max", lambda d: d["uav"]["limits"].update(speed_min=40),
     "uav.limits"),
    ("bank limit of 90 deg", lambda d: d["uav"]["limits"].update(bank_max_deg=90),
     "uav.limits.bank_max_deg"),
    ("negative duration", lambda d: d.update(duration_s=-5), "duration_s"),
    ("path target with one point",
     lambda d: d.update(target={"path": [[0, 0]], "speed": 15}), "target"),
    ("path target without speed",
     lambda d: d.update(target={"path": [[0, 0], [0, 100]]}), "target"),
    ("path point with three coordinates",
     lambda d: d.update(target={"path": [[0, 0, 0], [0, 100]], "speed": 15}),
     "target.path.0"),
    ("target with neither kind", lambda d: d.update(target={"vel_east": 3}), "target"),
    ("latitude out of range", lambda d: d["origin"].update(lat_deg=95), "origin.lat_deg"),
    ("minor ratio above 1", lambda d: d["obstacles"][0].update(minor_ratio=1.5),
     "obstacles.0.minor_ratio"),
    ("older ArduPlane parameter name",
     lambda d: d["autopilot_params"].update(ARSPD_FBW_MIN=12), "autopilot_params.ARSPD_FBW_MIN"),
    ("unknown ArduPlane parameter",
     lambda d: d["autopilot_params"].update(NOT_A_PARAM=1), "autopilot_params.NOT_A_PARAM"),
    ("parameter out of range",
     lambda d: d["autopilot_params"].update(AIRSPEED_MAX=500), "autopilot_params.AIRSPEED_MAX"),
    ("fractional integer parameter",
     lambda d: d["autopilot_params"].update(WP_LOITER_RAD=60.5),
     "autopilot_params.WP_LOITER_RAD"),
    ("parameter not a number",
     lambda d: d["autopilot_params"].update(FENCE_ACTION="guided"),
     "autopilot_params.FENCE_ACTION"),
    ("parameters not a mapping", lambda d: d.update(autopilot_params=[1, 2]), "autopilot_params"),
]


@pytest.mark.parametrize(("label", "edit", "key"), CASES, ids=[c[0] for c in CASES])
def test_invalid_scenario_is_one_line_naming_file_and_key(
    tmp_path: Path, label: str, edit: Any, key: str
) -> None:
    p = write(tmp_path, _mutated(edit), name=f"bad_{abs(hash(label)) % 10_000}.yaml")
    exc = config_error(p)
    assert_one_line_naming(exc, p, key)
    assert exc.source is not None and p.name in exc.source


def test_bad_yaml_names_the_file_and_the_line(tmp_path: Path) -> None:
    p = write(tmp_path, "name: x\nuav: {north: 0, east: [1, 2\nradar: 3\n", name="broken.yaml")
    exc = config_error(p)
    msg = assert_one_line_naming(exc, p, None)
    assert "YAML" in msg and "line" in msg


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just a string\n", "42\n", ""],
                         ids=["list", "string", "number", "empty"])
def test_non_mapping_top_level_is_a_config_error(tmp_path: Path, text: str) -> None:
    p = write(tmp_path, text, name="toplevel.yaml")
    exc = config_error(p)
    msg = assert_one_line_naming(exc, p, None)
    assert "mapping" in msg


def test_parse_scenario_rejects_non_mapping_and_names_the_source() -> None:
    with pytest.raises(ConfigError, match=r"^mine\.yaml: "):
        parse_scenario([1, 2], "mine.yaml")


def test_only_the_first_error_is_reported_on_one_line(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d.pop("duration_s")
        d["radar"].pop("sigma_r")
        d["colour"] = "red"

    p = write(tmp_path, _mutated(edit), name="many.yaml")
    exc = config_error(p)
    msg = str(exc)
    assert "\n" not in msg and msg.count("many.yaml") == 1
    assert exc.key in ("duration_s", "radar.sigma_r", "colour")


def test_unreadable_path_is_a_config_error(tmp_path: Path) -> None:
    d = tmp_path / "a_directory.yaml"
    d.mkdir()
    exc = config_error(d)
    assert "\n" not in str(exc) and d.name in str(exc)


def test_valid_variants_load(tmp_path: Path) -> None:
    """Optional keys take their defaults; a path target and an ellipse are accepted."""
    data = reference_dict()
    data.pop("randomize")
    data.pop("description")
    data["target"] = {"path": [[0, 0], [0, 500], [300, 800]], "speed": 12}
    data["obstacles"] = [{"north": 0, "east": 400, "r_nofly": 50, "r_danger": 50,
                          "minor_ratio": 0.5, "orientation_deg": 30}]
    sc = load_scenario(write(tmp_path, data))
    assert sc.randomize.uav_position_std_m == 0.0 and sc.description == ""
    assert sc.target.path == [(0.0, 0.0), (0.0, 500.0), (300.0, 800.0)]
    assert sc.obstacles[0].minor_ratio == 0.5


def test_non_utf8_file_is_a_config_error_not_a_crash(tmp_path: Path) -> None:
    p = tmp_path / "latin1.yaml"
    p.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    assert p.name in str(info.value) and "\n" not in str(info.value)


def test_nan_coordinate_is_rejected(tmp_path: Path) -> None:
    p = write(tmp_path, _mutated(lambda d: d["uav"].update(north=float("nan"))), "nan.yaml")
    assert_one_line_naming(config_error(p), p, "uav.north")


def test_bundled_scenarios_match_their_vehicle_in_autopilot_params() -> None:
    """The paper's scenarios give the sim autopilot their own envelope (and no stall
    prevention, which model (1) does not have), so the campaign reproduces."""
    for name in ("reference", "crossing", "corridor", "ellipse"):
        sc = load_scenario(name)
        lim = sc.uav.limits
        assert sc.autopilot_params == {
            "AIRSPEED_MIN": lim.speed_min, "AIRSPEED_MAX": lim.speed_max,
            "AIRSPEED_CRUISE": sc.uav.speed, "ROLL_LIMIT_DEG": lim.bank_max_deg,
            "STALL_PREVENTION": 0.0}, name


def test_autopilot_params_are_optional(tmp_path: Path) -> None:
    """Absent, the sim flies the scenario's own vehicle (docs/conventions.md: absent = the
    paper's model), which is what the bundled scenarios spell out."""
    data = reference_dict()
    data.pop("autopilot_params")
    sc = load_scenario(write(tmp_path, data))
    assert sc.autopilot_params is None
    assert sc.autopilot_overrides() == load_scenario("reference").autopilot_params


def test_a_bad_parameter_exits_2_naming_file_and_key(
        tmp_path: Path, caplog: pytest.LogCaptureFixture,
        capsys: pytest.CaptureFixture[str]) -> None:
    from sim_autopilot.cli import main

    data = reference_dict()
    data["autopilot_params"]["ARSPD_FBW_MAX"] = 30
    p = write(tmp_path, data, name="oldnames.yaml")
    assert main(["--scenario", str(p), "--mavlink", "udpout:127.0.0.1:9"]) == 2
    text = caplog.text + capsys.readouterr().err
    assert "oldnames.yaml" in text and "autopilot_params.ARSPD_FBW_MAX" in text
    assert "AIRSPEED_MAX" in text
