"""Signing keys from key files, and interoperability of signatures with pymavlink's own."""

from __future__ import annotations

import hashlib
import logging
import os
import re
import time
from pathlib import Path

import pytest

from companion.errors import ConfigError
from companion.mavlink.codec import Codec
from companion.mavlink.signing import SigningConfig

HEX = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF"


def write_key(tmp_path: Path, text: str, mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_text(text, encoding="utf-8")
    os.chmod(path, mode)
    return path


def test_hex_key_file_is_the_key(tmp_path: Path) -> None:
    cfg = SigningConfig.from_key_file(write_key(tmp_path, HEX + "\n"), require=True)
    assert cfg.key == bytes.fromhex(HEX) and cfg.require and cfg.link_id == 0


def test_passphrase_is_hashed_like_mavproxy(tmp_path: Path) -> None:
    cfg = SigningConfig.from_key_file(write_key(tmp_path, "  correct horse  \n"), require=False)
    # MAVProxy "signing setup PASS": sha256 of the passphrase's ASCII bytes
    assert cfg.key == hashlib.sha256(b"correct horse").digest()
    assert not cfg.require


def test_63_hex_digits_is_a_passphrase(tmp_path: Path) -> None:
    cfg = SigningConfig.from_key_file(write_key(tmp_path, HEX[:63]), require=True)
    assert cfg.key == hashlib.sha256(HEX[:63].encode()).digest()


def test_world_readable_key_file_warns(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING):
        SigningConfig.from_key_file(write_key(tmp_path, HEX, mode=0o644), require=True)
    assert "readable by group/others" in caplog.text


def test_private_key_file_does_not_warn(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING):
        SigningConfig.from_key_file(write_key(tmp_path, HEX), require=True)
    assert "readable" not in caplog.text


@pytest.mark.parametrize("text", ["", "\n\n", "one\ntwo\n"])
def test_bad_key_file_names_the_file(tmp_path: Path, text: str) -> None:
    path = write_key(tmp_path, text)
    with pytest.raises(ConfigError, match=re.escape(str(path))):
        SigningConfig.from_key_file(path, require=True)


def test_missing_key_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.key"):
        SigningConfig.from_key_file(tmp_path / "nope.key", require=True)


def test_bad_key_length() -> None:
    with pytest.raises(ConfigError):
        SigningConfig(b"short", require=True)


def test_signatures_interoperate_with_pymavlink() -> None:
    """Our signed frames verify in pymavlink's common dialect, and theirs in ours."""
    from pymavlink.dialects.v20 import common

    key = bytes.fromhex(HEX)
    theirs = common.MAVLink(None, srcSystem=9, srcComponent=1)
    theirs.signing.secret_key = key
    theirs.signing.sign_outgoing = True
    theirs.signing.timestamp = int((time.time() - 1420070400) * 100_000)  # 10 us since 2015
    ours = Codec(1, 191, SigningConfig(key, require=True))

    frame = bytes(theirs.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(theirs))
    (msg,) = ours.decode(frame)
    assert msg.signed and msg.src_system == 9

    mine = ours.encode("HEARTBEAT", {"type": 18, "autopilot": 8, "base_mode": 0,
                                     "custom_mode": 0, "system_status": 4, "mavlink_version": 3})
    decoded = theirs.decode(bytearray(mine))
    assert decoded.get_type() == "HEARTBEAT" and decoded.get_signed()


def test_old_timestamp_from_a_new_stream_is_a_replay() -> None:
    from pymavlink.dialects.v20 import common

    key = bytes.fromhex(HEX)
    theirs = common.MAVLink(None, srcSystem=9, srcComponent=1)
    theirs.signing.secret_key = key
    theirs.signing.sign_outgoing = True
    theirs.signing.timestamp = 10**12  # about four months after 2015: long past
    ours = Codec(1, 191, SigningConfig(key, require=True))
    assert ours.decode(bytes(theirs.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(theirs))) == []
    assert ours.stats.rejected["replay"] == 1
