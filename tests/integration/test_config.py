"""Field config: defaults, strictness, one-line errors, overrides, and the CLI's exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.config import (
    COMMAND_LINE,
    DOC_BEGIN,
    DOC_END,
    FieldConfig,
    load_config,
    settings_keys,
    settings_markdown,
)
from companion.errors import ConfigError
from companion.guidance import ConstrainedParams, GuidanceConfig, PenaltyParams
from sim_autopilot.testing.processes import child_env

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "field-config.yaml"
DOC = ROOT / "docs" / "field-config.md"


def yaml_keys(data: Any, prefix: str = "") -> set[str]:
    out: set[str] = set()
    if isinstance(data, dict):
        for k, v in data.items():
            out.add(f"{prefix}{k}")
            out |= yaml_keys(v, f"{prefix}{k}.")
    return out


def write(tmp_path: Path, text: str, name: str = "field.yaml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_defaults_without_a_file() -> None:
    cfg = load_config(None, {})
    assert cfg == FieldConfig()
    assert cfg.mavlink.component_id == 191 and cfg.mavlink.system_id is None
    assert cfg.obstacles.use_fence is True and cfg.setpoints.bank_resend_hz >= 5
    # The defaults are the guidance core's defaults (docs/field-config.md).
    assert cfg.guidance_config() == GuidanceConfig()


def test_empty_file_is_the_defaults(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, ""), {}) == FieldConfig()


def test_example_file_loads_and_shows_every_key() -> None:
    cfg = load_config(str(EXAMPLE), {})
    assert cfg == FieldConfig()  # the example documents the defaults
    schema = settings_keys()
    shown = yaml_keys(yaml.safe_load(EXAMPLE.read_text()))
    origin_leaves = {"origin.lat_deg", "origin.lon_deg", "origin.alt_m"}
    assert schema - origin_leaves <= shown  # origin is null (its keys in a comment)
    text = EXAMPLE.read_text()
    assert all(k.split(".")[-1] in text for k in origin_leaves)


def test_doc_names_every_key() -> None:
    doc = DOC.read_text()
    missing = [k for k in settings_keys()
               if f"`{k}`" not in doc and k not in {"mavlink", "vehicle", "radar", "guidance",
                                                    "tracker", "obstacles", "setpoints",
                                                    "logging", "mavlink.signing",
                                                    "guidance.penalty",
                                                    "guidance.hierarchical",
                                                    "guidance.constrained"}]
    assert missing == []


def test_guidance_config_carries_the_settings(tmp_path: Path) -> None:
    path = write(tmp_path, """
vehicle: {speed_min: 15, speed_max: 25, accel_max: 2, bank_max_deg: 30}
radar: {sigma_r: 0.02, sigma_phi: 0.0002}
guidance: {policy: constrained, decision_period_s: 0.5, horizon: 4, sensor_range_m: 800,
           margin_m: 25, penalty: {alpha: 2.0}, constrained: {subpoints: 2}}
tracker: {accel_noise: 0.8, stale_after_s: 3}
""")
    g = load_config(path, {}).guidance_config()
    gs = g.guidance
    assert (gs.policy, gs.decision_period_s, gs.horizon, gs.sensor_range_m) == (
        "constrained", 0.5, 4, 800.0)
    assert g.limits.speed_min == 15 and g.limits.bank_max == pytest.approx(0.5235987756)
    assert (g.radar.sigma_r, g.radar.sigma_phi, g.tracker.accel_noise) == (0.02, 0.0002, 0.8)
    assert g.tracker.stale_after_s == 3
    assert g.params("penalty") == PenaltyParams(alpha=2.0)
    assert gs.margin_m == 25.0
    assert g.params("constrained") == ConstrainedParams(subpoints=2)


def test_doc_settings_tables_are_generated_from_the_models() -> None:
    """docs/field-config.md carries exactly ``python -m companion.config --markdown``:
    regenerate it after changing a setting."""
    doc = DOC.read_text()
    begin, end = doc.index(DOC_BEGIN), doc.index(DOC_END) + len(DOC_END)
    assert doc[begin:end] + "\n" == settings_markdown()


def test_markdown_command_prints_the_tables(tmp_path: Path) -> None:
    env = child_env()
    res = subprocess.run([sys.executable, "-m", "companion.config", "--markdown"], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout == settings_markdown()
    assert "| `guidance.penalty.alpha` | `16.0` |" in res.stdout


def test_field_config_sections_are_the_runtime_objects() -> None:
    """One declaration per setting: the sections the file fills are what the code runs
    with, and the runtime defaults are the file's defaults."""
    cfg = FieldConfig()
    g = cfg.guidance_config()
    assert g.radar is cfg.radar and g.tracker is cfg.tracker and g.guidance is cfg.guidance
    assert g.fallback is cfg.fallback
    assert g.params("penalty") is cfg.guidance.penalty  # type: ignore[attr-defined]
    assert g.limits == cfg.vehicle.limits()


@pytest.mark.parametrize(("text", "key", "words"), [
    ("guidance: {polcy: penalty}\n", "guidance.polcy", "unknown key"),
    ("mavlink: {signing: {keyfile: k}}\n", "mavlink.signing.keyfile", "unknown key"),
    ("colour: blue\n", "colour", "unknown key"),
    ("guidance: {policy: bogus}\n", "guidance.policy", "unknown policy"),
    ("guidance: {horizon: 0}\n", "guidance.horizon", "greater than or equal"),
    ("vehicle: {bank_max_deg: 95}\n", "vehicle.bank_max_deg", "less than"),
    ("vehicle: {speed_min: 40}\n", "vehicle.speed_max", "speed_min"),
    ("setpoints: {bank_resend_hz: 2}\n", "setpoints.bank_resend_hz", "greater than"),
    ("mavlink: {system_id: abc}\n", "mavlink.system_id", "integer"),
    ("mavlink: {signing: {require: true}}\n", "mavlink.signing.require", "key_file"),
    ("tracker: {stale_after_s: 20, lost_after_s: 10}\n", "tracker.lost_after_s", "stale"),
    ("origin: {lat_deg: 91, lon_deg: 0}\n", "origin.lat_deg", "less than"),
    ("logging: {level: LOUD}\n", "logging.level", "unknown level"),
    ("origin: {lat_deg: 47, lon_deg: 8, alt_m: .nan}\n", "origin.alt_m", "finite"),
    ("guidance: {penalty: {alpha: .inf}}\n", "guidance.penalty.alpha", "finite"),
])
def test_bad_input_names_file_and_key(tmp_path: Path, text: str, key: str, words: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_config(path, {})
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {key}: ")
    assert words in msg
    assert err.value.key == key and err.value.source == path


@pytest.mark.parametrize(("text", "words"), [
    ("guidance: [1, 2\n", "invalid YAML at line"),
    ("- just\n- a list\n", "top level must be a mapping"),
])
def test_unparseable_files(tmp_path: Path, text: str, words: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=words) as err:
        load_config(path, {})
    assert str(err.value).startswith(path)


def test_non_utf8_file(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"guidance: {policy: p\xe9nalty}\n")
    with pytest.raises(ConfigError, match="cannot read") as err:
        load_config(str(path), {})
    assert str(err.value).startswith(str(path))


def test_missing_file(tmp_path: Path) -> None:
    path = str(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="cannot read") as err:
        load_config(path, {})
    assert str(err.value).startswith(path)


def test_overrides_beat_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, "guidance: {policy: penalty}\nlogging: {dir: a}\n")
    cfg = load_config(path, {"guidance.policy": "constrained", "logging.dir": None,
                             "mavlink.url": "udpin:0.0.0.0:14550"})
    assert cfg.guidance.policy == "constrained"
    assert cfg.logging.dir == "a"  # None = flag not given
    assert cfg.mavlink.url == "udpin:0.0.0.0:14550"


def test_bad_override_names_the_command_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, ""), {"guidance.policy": "bogus"})
    assert str(err.value).startswith(f"{COMMAND_LINE}: guidance.policy: ")


def test_config_is_frozen() -> None:
    cfg = FieldConfig()
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen error
        cfg.guidance.horizon = 7


# -- the command line ------------------------------------------------------------------


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = child_env()
    return subprocess.run([sys.executable, "-m", "companion", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.timeout(90)
def test_cli_bad_config_exits_2_with_one_line(tmp_path: Path) -> None:
    bad = write(tmp_path, "guidance:\n  polcy: penalty\n", "bad.yaml")
    res = run_cli("--mavlink", "udpin:127.0.0.1:1", "--config", bad, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "bad.yaml" in lines[0] and "guidance.polcy" in lines[0]
    assert "Traceback" not in res.stderr and res.stdout == ""


@pytest.mark.timeout(90)
def test_cli_argument_errors_exit_2(tmp_path: Path) -> None:
    res = run_cli("--mavlink", "udpin:127.0.0.1:1", "--policy", "bogus", cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    res = run_cli(cwd=tmp_path)  # no --mavlink and none in a config
    assert res.returncode == 2 and "mavlink.url" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = run_cli("demo", "--scenario", "no-such-scenario", "--out", str(tmp_path / "o"),
                  cwd=tmp_path)
    assert res.returncode == 2 and "no-such-scenario" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.timeout(90)
def test_cli_bad_url_exits_2(tmp_path: Path) -> None:
    res = run_cli("--mavlink", "carrier-pigeon:somewhere", "--log-dir", str(tmp_path / "l"),
                  cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("companion: error:")
