"""The pymavlink adapter: private dialect, wire codec with signing, asyncio transports.

This is the only module of the project that imports pymavlink. It never touches
pymavlink's process-wide dialect state (no ``mavutil.set_dialect``, no
``MAVLINK_DIALECT``): :func:`load_dialect` generates ``guidance.xml`` (which includes
``ardupilotmega.xml`` and through it ``common.xml``, so ArduPilot's own messages such
as WIND decode) with pymavlink's mavgen into a per-user cache and imports the result
by file path under a private module name. Everything else is done here, on bytes:

* :class:`Codec` turns field dicts into MAVLink 2 frames (signed when configured) and
  frames back into :class:`~companion.link.base.Message` records, rejecting and
  counting bad CRCs, truncated frames, unknown ids, unsigned / wrongly signed /
  replayed frames, and never raising on garbage.
* :func:`open_link` opens a URL as pymavlink spells it (``udpin:``, ``udpout:``,
  ``tcp:``, ``tcpin:``, a serial device) as an asyncio :class:`~companion.link.base.Link`
  with an optional MAVProxy-compatible ``.tlog``.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import importlib.metadata
import importlib.util
import io
import logging
import os
import re
import shutil
import socket
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

from companion.errors import ConfigError, DialectError, LinkError
from companion.link.base import Link, LinkStats, Message

log = logging.getLogger(__name__)

__all__ = [
    "Codec",
    "MavlinkLink",
    "SigningConfig",
    "TlogWriter",
    "dialect_cache_dir",
    "load_dialect",
    "open_link",
    "parse_url",
    "read_tlog",
]

# ----------------------------------------------------------------------------------
# Dialect generation
# ----------------------------------------------------------------------------------

_DIALECT_XML = Path(__file__).with_name("guidance.xml")
_DIALECT_BASENAME = "guidance"
#: Bump when the way the dialect is generated changes, to invalidate old caches.
_GENERATOR_REVISION = "1"
_dialect_lock = threading.Lock()
_dialect: ModuleType | None = None


def dialect_cache_dir() -> Path:
    """Root of the generated-dialect cache.

    ``$FISHER_GUIDANCE_CACHE`` if set, else ``$XDG_CACHE_HOME/fisher-guidance`` or
    ``~/.cache/fisher-guidance``; dialects live under ``<root>/dialects/<hash>/``.
    """
    env = os.environ.get("FISHER_GUIDANCE_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "fisher-guidance"


def _pymavlink_version() -> str:
    try:
        return importlib.metadata.version("pymavlink")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - odd installs
        import pymavlink

        return str(getattr(pymavlink, "__version__", "unknown"))


def _include_names(xml_text: str) -> list[str]:
    return re.findall(r"<include>\s*([^<\s]+)\s*</include>", xml_text)


def _find_definition(name: str) -> Path:
    """Locate one of pymavlink's shipped message definitions (``common.xml`` etc.)."""
    import pymavlink

    root = Path(pymavlink.__file__).resolve().parent
    candidates = [
        root / "message_definitions" / "v1.0" / name,
        root / "dialects" / "v20" / name,
        root.parent / "message_definitions" / "v1.0" / name,
    ]
    for path in candidates:
        if path.is_file():
            return path
    raise DialectError(f"pymavlink ships no {name} (looked in {', '.join(map(str, candidates))})")


def _definition_closure(xml_path: Path) -> dict[str, Path]:
    """All XML files ``xml_path`` includes, transitively, from pymavlink's definitions."""
    found: dict[str, Path] = {}
    pending = _include_names(xml_path.read_text(encoding="utf-8"))
    while pending:
        name = pending.pop()
        if name in found:
            continue
        path = _find_definition(name)
        found[name] = path
        pending.extend(_include_names(path.read_text(encoding="utf-8")))
    return found


def _dialect_key(xml_text: bytes, includes: Mapping[str, Path]) -> str:
    digest = hashlib.sha256()
    digest.update(xml_text)
    digest.update(_pymavlink_version().encode())
    digest.update(_GENERATOR_REVISION.encode())
    for name in sorted(includes):
        digest.update(name.encode())
        digest.update(includes[name].read_bytes())
    return digest.hexdigest()[:16]


def _generate_into(target: Path, xml_text: bytes, includes: Mapping[str, Path]) -> None:
    """Run mavgen (Python, wire protocol 2.0) in ``target``; output ``guidance.py``."""
    from pymavlink.generator import mavgen, mavparse

    xml_file = target / f"{_DIALECT_BASENAME}.xml"
    xml_file.write_bytes(xml_text)
    for name, path in includes.items():
        shutil.copyfile(path, target / name)
    opts = mavgen.Opts(
        str(target / f"{_DIALECT_BASENAME}.py"),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=True,
    )
    chatter = io.StringIO()
    try:
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            ok = mavgen.mavgen(opts, [str(xml_file)])
    except (Exception, SystemExit) as exc:  # mavgen calls sys.exit on invalid XML
        raise DialectError(f"mavgen failed on guidance.xml: {exc}\n{chatter.getvalue()}") from exc
    log.debug("mavgen output:\n%s", chatter.getvalue())
    if not ok or not (target / f"{_DIALECT_BASENAME}.py").is_file():
        raise DialectError(f"mavgen failed on guidance.xml:\n{chatter.getvalue()}")
    _compile_bytecode(target / f"{_DIALECT_BASENAME}.py")


def _compile_bytecode(module_file: Path) -> None:
    """Write the module's .pyc next to it, whatever PYTHONDONTWRITEBYTECODE says.

    The generated module is ~2 MB of source: compiling it at every import costs
    ~110 MB of peak memory (the AST) and a second of CPU; loading the .pyc, ~6 MB.
    Best effort: a read-only cache just imports from source.
    """
    import py_compile

    cfile = importlib.util.cache_from_source(str(module_file))
    if Path(cfile).is_file():
        return
    try:
        py_compile.compile(str(module_file), cfile=cfile, doraise=True)
    except (OSError, py_compile.PyCompileError) as exc:
        log.debug("could not write bytecode for %s: %s", module_file, exc)


def _ensure_generated(
    cache_root: Path, key: str, xml_text: bytes, includes: Mapping[str, Path]
) -> Path:
    """Return the directory holding the generated module, generating it if needed.

    Generation happens in a private temporary directory that is then renamed into
    place, so concurrent processes either see a complete directory or none.
    """
    parent = cache_root / "dialects"
    final = parent / key
    module_file = final / f"{_DIALECT_BASENAME}.py"
    if module_file.is_file():
        return final
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=parent))
    try:
        _generate_into(tmp, xml_text, includes)
        try:
            os.rename(tmp, final)
        except OSError:
            if not module_file.is_file():
                # A stale, incomplete directory (not made by this code): replace it.
                shutil.rmtree(final, ignore_errors=True)
                os.rename(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def _import_generated(module_file: Path, key: str) -> ModuleType:
    _compile_bytecode(module_file)  # caches generated before bytecode was written
    name = f"_fisher_guidance_dialect_{key}"
    spec = importlib.util.spec_from_file_location(name, module_file)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot import generated dialect {module_file}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise DialectError(
            f"generated dialect {module_file} does not import ({exc}); delete its directory"
        ) from exc
    return module


def load_dialect() -> ModuleType:
    """The generated ``guidance`` dialect module (generated on first use, then cached).

    Raises :class:`~companion.errors.DialectError` when it cannot be generated or
    imported. An unwritable cache falls back to a temporary directory with a warning.
    """
    global _dialect
    with _dialect_lock:
        if _dialect is not None:
            return _dialect
        try:
            xml_text = _DIALECT_XML.read_bytes()
        except OSError as exc:
            raise DialectError(f"cannot read {_DIALECT_XML.name}: {exc}") from exc
        includes = _definition_closure(_DIALECT_XML)
        key = _dialect_key(xml_text, includes)
        root = dialect_cache_dir()
        try:
            directory = _ensure_generated(root, key, xml_text, includes)
        except OSError as exc:
            fallback = Path(tempfile.mkdtemp(prefix="fisher-guidance-"))
            log.warning("dialect cache %s unusable (%s); generating in %s", root, exc, fallback)
            directory = _ensure_generated(fallback, key, xml_text, includes)
        _dialect = _import_generated(directory / f"{_DIALECT_BASENAME}.py", key)
        return _dialect


# ----------------------------------------------------------------------------------
# Signing
# ----------------------------------------------------------------------------------

#: MAVLink signing timestamps count 10 us units since 2015-01-01T00:00:00Z.
_SIGNING_EPOCH = 1420070400
#: A new stream's first timestamp may lag ours by at most one minute (as pymavlink).
_NEW_STREAM_WINDOW = 60 * 100_000
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


def _signing_now() -> int:
    return int((max(time.time(), _SIGNING_EPOCH) - _SIGNING_EPOCH) * 100_000)


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """MAVLink 2 signing: the 32-byte secret, whether unsigned input is refused, link id."""

    key: bytes
    require: bool
    link_id: int = 0

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ConfigError("signing key must be 32 bytes", key="mavlink.signing.key_file")
        if not 0 <= self.link_id <= 255:
            raise ConfigError("signing link_id must be 0..255", key="mavlink.signing.link_id")

    @classmethod
    def from_key_file(cls, path: str | os.PathLike[str], require: bool) -> SigningConfig:
        """Read a key file: one line, 64 hex digits (the key) or a passphrase (SHA-256'd).

        The passphrase hashing matches MAVProxy's ``signing setup PASSPHRASE``.
        """
        where = os.fspath(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
            mode = os.stat(path).st_mode
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read signing key file: {exc}", source=where) from exc
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        if len(lines) != 1:
            raise ConfigError("signing key file must hold exactly one non-empty line", source=where)
        if mode & 0o077:
            log.warning("signing key file %s is readable by group/others (chmod 600 it)", where)
        line = lines[0]
        if _HEX_KEY.fullmatch(line):
            key = bytes.fromhex(line)
        else:
            key = hashlib.sha256(line.encode("utf-8")).digest()
        return cls(key=key, require=require)


# ----------------------------------------------------------------------------------
# Codec
# ----------------------------------------------------------------------------------

_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_HEADER_V1 = 6
_HEADER_V2 = 10
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01


@dataclass(slots=True)
class _Frame:
    """One frame cut out of a byte buffer, before payload decoding."""

    raw: bytes
    version: int
    msg_id: int
    src_system: int
    src_component: int
    signed: bool


class Codec:
    """MAVLink 2 encoder/decoder for one identity, with optional signing.

    ``decode`` treats its input as whole datagrams (a frame cut short is "truncated");
    ``feed`` is for byte streams (TCP, serial) and keeps partial frames for the next
    call. Rejections are counted in ``stats.rejected`` by reason: ``bad_prefix``
    (garbage between frames), ``truncated``, ``bad_incompat_flags``, ``unknown_id``,
    ``bad_crc``, ``bad_payload``, ``unsigned``, ``bad_signature``, ``replay``.
    """

    def __init__(
        self, system_id: int, component_id: int, signing: SigningConfig | None = None
    ) -> None:
        if not (0 <= system_id <= 255 and 0 <= component_id <= 255):
            raise ConfigError("MAVLink system and component ids must be 0..255")
        self.system_id = system_id
        self.component_id = component_id
        self.signing = signing
        self.stats = LinkStats()
        self._dialect = load_dialect()
        self._classes: dict[str, type[Any]] = {
            cls.msgname: cls for cls in self._dialect.mavlink_map.values()
        }
        self._packer = self._dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._plain = self._dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._decoder = self._dialect.MAVLink(None)
        if signing is not None:
            self._packer.signing.secret_key = signing.key
            self._packer.signing.sign_outgoing = True
            self._packer.signing.link_id = signing.link_id
            self._packer.signing.timestamp = _signing_now()
        self._seq: dict[int, int] = {}
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._buffer = bytearray()

    def set_system_id(self, system_id: int) -> None:
        """Send as ``system_id`` from now on (a companion adopts its vehicle's id)."""
        if not 0 <= system_id <= 255:
            raise ConfigError("MAVLink system ids must be 0..255")
        self.system_id = system_id
        self._packer.srcSystem = system_id
        self._plain.srcSystem = system_id

    # -- names ----------------------------------------------------------------------

    def message_names(self) -> frozenset[str]:
        """Every message name the dialect knows."""
        return frozenset(self._classes)

    def field_names(self, name: str) -> list[str]:
        """Field names of message ``name`` in XML order (extensions last)."""
        return list(self._message_class(name).fieldnames)

    def message_id(self, name: str) -> int:
        """Numeric id of message ``name``."""
        return int(self._message_class(name).id)

    def message_name(self, msg_id: int) -> str | None:
        """Name of message ``msg_id``, or None when the dialect lacks it."""
        cls = self._dialect.mavlink_map.get(msg_id)
        return None if cls is None else str(cls.msgname)

    def _message_class(self, name: str) -> type[Any]:
        try:
            return self._classes[name]
        except KeyError:
            raise LinkError(f"unknown MAVLink message {name!r}") from None

    # -- encoding -------------------------------------------------------------------

    def encode(
        self, name: str, fields: Mapping[str, Any], *, component_id: int | None = None
    ) -> bytes:
        """One MAVLink 2 frame of ``name`` (signed when signing is configured)."""
        frame = self._pack(self._packer, name, fields, component_id, sign=self.signing is not None)
        self.stats.sent += 1
        return frame

    def _pack(
        self,
        mav: Any,
        name: str,
        fields: Mapping[str, Any],
        component_id: int | None,
        *,
        sign: bool,
    ) -> bytes:
        cls = self._message_class(name)
        kwargs = dict(fields)
        for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            value = kwargs.get(fname)
            if ftype == "char" and isinstance(value, str):
                kwargs[fname] = value.encode("utf-8")
        comp = self.component_id if component_id is None else component_id
        try:
            msg = cls(**kwargs)
            mav.srcComponent = comp
            mav.seq = self._seq.get(comp, 0)
            if sign:
                mav.signing.timestamp = max(mav.signing.timestamp, _signing_now())
            frame = bytes(msg.pack(mav))
        except Exception as exc:  # TypeError, struct.error, IndexError, ...
            raise LinkError(f"cannot encode {name}: {exc}") from exc
        self._seq[comp] = (self._seq.get(comp, 0) + 1) % 256
        return frame

    # -- decoding -------------------------------------------------------------------

    def decode(self, data: bytes) -> list[Message]:
        """Messages in one datagram (or any complete chunk); garbage is counted, not raised."""
        return [msg for msg, _ in self.decode_frames(data)]

    def decode_frames(self, data: bytes) -> list[tuple[Message, bytes]]:
        """Like :meth:`decode`, also returning each accepted message's raw frame."""
        out, _ = self._scan(bytes(data), datagram=True, verify=True)
        return out

    def feed(self, chunk: bytes) -> list[Message]:
        """Messages completed by a stream chunk; a partial frame waits for the next chunk."""
        return [msg for msg, _ in self.feed_frames(chunk)]

    def feed_frames(self, chunk: bytes) -> list[tuple[Message, bytes]]:
        """Like :meth:`feed`, also returning each accepted message's raw frame."""
        self._buffer.extend(chunk)
        out, consumed = self._scan(bytes(self._buffer), datagram=False, verify=True)
        del self._buffer[:consumed]
        return out

    def roundtrip(self, name: str, fields: Mapping[str, Any]) -> Message:
        """Encode then decode ``name`` unsigned: the values exactly as the wire carries them.

        Touches no counters, sequence or signing state beyond this identity's sequence
        number, so in-process simulations can use it freely.
        """
        frame = self._pack(self._plain, name, fields, None, sign=False)
        out, _ = self._scan(frame, datagram=True, verify=False)
        if len(out) != 1:  # pragma: no cover - our own frame always decodes
            raise LinkError(f"{name} did not survive a round trip")
        return out[0][0]

    def _scan(
        self, buf: bytes, *, datagram: bool, verify: bool
    ) -> tuple[list[tuple[Message, bytes]], int]:
        """Cut ``buf`` into frames; return accepted messages and the bytes consumed."""
        out: list[tuple[Message, bytes]] = []
        pos = 0
        n = len(buf)
        while pos < n:
            magic = buf[pos]
            if magic not in (_MAGIC_V1, _MAGIC_V2):
                nxt = _next_magic(buf, pos + 1)
                self._reject("bad_prefix", verify)
                pos = nxt
                continue
            header = _HEADER_V2 if magic == _MAGIC_V2 else _HEADER_V1
            if n - pos < 3 or n - pos < header:
                if datagram:
                    self._reject("truncated", verify)
                    return out, n
                return out, pos
            plen = buf[pos + 1]
            signed = magic == _MAGIC_V2 and bool(buf[pos + 2] & _IFLAG_SIGNED)
            if magic == _MAGIC_V2 and buf[pos + 2] & ~_IFLAG_SIGNED:
                self._reject("bad_incompat_flags", verify)
                pos += 1
                continue
            total = header + plen + 2 + (_SIGNATURE_LEN if signed else 0)
            if n - pos < total:
                if datagram:
                    self._reject("truncated", verify)
                    return out, n
                return out, pos
            raw = buf[pos : pos + total]
            if magic == _MAGIC_V2:
                msg_id = raw[7] | (raw[8] << 8) | (raw[9] << 16)
                frame = _Frame(raw, 2, msg_id, raw[5], raw[6], signed)
            else:
                frame = _Frame(raw, 1, raw[5], raw[3], raw[4], False)
            cls = self._dialect.mavlink_map.get(frame.msg_id)
            if cls is None:
                self._reject("unknown_id", verify)
                pos += total  # cannot check its CRC; skip it whole
                continue
            if not self._crc_ok(raw, header, plen, cls.crc_extra):
                self._reject("bad_crc", verify)
                pos += 1  # resynchronise on the next magic byte
                continue
            pos += total
            verdict = self._check_signature(frame) if verify else "ok"
            if verdict not in ("ok", "ok_signed"):
                self._reject(verdict, verify)
                continue
            message = self._to_message(frame, signed=verdict == "ok_signed")
            if message is None:
                self._reject("bad_payload", verify)
                continue
            if verify:
                self.stats.received += 1
            out.append((message, raw))
        return out, pos

    def _reject(self, reason: str, count: bool) -> None:
        if count:
            self.stats.reject(reason)

    def _crc_ok(self, raw: bytes, header: int, plen: int, crc_extra: int) -> bool:
        crc = self._dialect.x25crc(raw[1 : header + plen])
        crc.accumulate(bytes([crc_extra]))
        (wire,) = struct.unpack_from("<H", raw, header + plen)
        return bool(crc.crc == wire)

    def _check_signature(self, frame: _Frame) -> str:
        """"ok" / "ok_signed" or a rejection reason, per the signing policy."""
        cfg = self.signing
        if cfg is None:
            return "ok"
        if not frame.signed:
            return "unsigned" if cfg.require else "ok"
        raw = frame.raw
        digest = hashlib.sha256(cfg.key + raw[:-6]).digest()[:6]
        if digest != raw[-6:]:
            return "bad_signature"  # a wrong key is a fault even when unsigned is allowed
        link_id = raw[-13]
        low, high = struct.unpack_from("<IH", raw, len(raw) - 12)
        stamp = low | (high << 32)
        stream = (link_id, frame.src_system, frame.src_component)
        last = self._stream_ts.get(stream)
        if last is not None:
            if stamp <= last:
                return "replay"
        elif stamp + _NEW_STREAM_WINDOW < self._packer.signing.timestamp:
            return "replay"
        self._stream_ts[stream] = stamp
        self._packer.signing.timestamp = max(self._packer.signing.timestamp, stamp)
        return "ok_signed"

    def _to_message(self, frame: _Frame, *, signed: bool) -> Message | None:
        try:
            msg = self._decoder.decode(bytearray(frame.raw))
        except Exception:  # MAVError or a struct error on a malformed payload
            return None
        fields: dict[str, Any] = {}
        for fname in msg.get_fieldnames():
            value = getattr(msg, fname)
            if isinstance(value, bytes):
                value = value.decode("utf-8", errors="replace").rstrip("\x00")
            elif isinstance(value, tuple):
                value = list(value)
            fields[fname] = value
        return Message(
            msg.get_type(),
            fields,
            src_system=frame.src_system,
            src_component=frame.src_component,
            signed=signed,
        )


def _next_magic(buf: bytes, start: int) -> int:
    """Index of the next MAVLink start byte at or after ``start`` (or len(buf))."""
    candidates = [i for i in (buf.find(b"\xfd", start), buf.find(b"\xfe", start)) if i >= 0]
    return min(candidates) if candidates else len(buf)


# ----------------------------------------------------------------------------------
# Telemetry logs (.tlog)
# ----------------------------------------------------------------------------------


class TlogWriter:
    """Appends frames in MAVProxy's ``.tlog`` layout: big-endian uint64 UNIX us + frame.

    Flushed after every frame, so a SIGKILL loses at most the frame being written. An
    unwritable path logs one warning and turns the writer into a no-op.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._file: io.BufferedWriter | None
        try:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "ab")  # noqa: SIM115 - lives as long as the link
        except OSError as exc:
            log.warning("cannot write tlog %s (%s); continuing without it", self.path, exc)
            self._file = None

    def write(self, frame: bytes, when: float | None = None) -> None:
        """Log one raw frame stamped ``when`` (UNIX seconds; default now)."""
        if self._file is None:
            return
        stamp = int((time.time() if when is None else when) * 1e6)
        try:
            self._file.write(struct.pack(">Q", stamp) + frame)
            self._file.flush()
        except (OSError, ValueError) as exc:
            log.warning("tlog %s write failed (%s); tlog disabled", self.path, exc)
            self._close_quietly()

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._close_quietly()

    def _close_quietly(self) -> None:
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            self._file = None


def read_tlog(path: str | os.PathLike[str]) -> Iterator[tuple[float, Message]]:
    """Yield ``(unix_time_s, message)`` from a ``.tlog``; undecodable records are skipped."""
    data = Path(path).read_bytes()
    codec = Codec(0, 0)
    pos = 0
    while pos + 8 + 3 <= len(data):
        (stamp,) = struct.unpack_from(">Q", data, pos)
        start = pos + 8
        magic = data[start]
        if magic == _MAGIC_V2:
            signed = bool(data[start + 2] & _IFLAG_SIGNED)
            total = _HEADER_V2 + data[start + 1] + 2 + (_SIGNATURE_LEN if signed else 0)
        elif magic == _MAGIC_V1:
            total = _HEADER_V1 + data[start + 1] + 2
        else:
            log.warning("tlog %s: bad record at byte %d; stopping", os.fspath(path), pos)
            return
        for msg, _ in codec._scan(data[start : start + total], datagram=True, verify=False)[0]:
            yield stamp / 1e6, msg
        pos = start + total


# ----------------------------------------------------------------------------------
# URLs
# ----------------------------------------------------------------------------------

Scheme = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]
_DEFAULT_BAUD = 115200


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed link URL: ``scheme`` with host/port, or a serial ``device`` and ``baud``."""

    scheme: Scheme
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = _DEFAULT_BAUD


def parse_url(url: str) -> Endpoint:
    """Parse a pymavlink-style link URL; raise :class:`ConfigError` naming it when bad.

    ``udpin:HOST:PORT`` (``udp:`` is the same), ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
    ``tcpin:HOST:PORT``, ``/dev/ttyX[,BAUD]`` or ``serial:/dev/ttyX[:BAUD]``. IPv6
    hosts go in brackets: ``udpin:[::1]:14550``.
    """
    text = url.strip()
    head, sep, rest = text.partition(":")
    scheme = head.lower()
    if sep and scheme in ("udp", "udpin", "udpout", "tcp", "tcpin"):
        host, port = _host_port(url, rest, listening=scheme in ("udp", "udpin", "tcpin"))
        kind: Scheme = "udpin" if scheme == "udp" else scheme  # type: ignore[assignment]
        return Endpoint(kind, host=host, port=port)
    if scheme == "serial" and sep:
        match = re.fullmatch(r"(.+?)(?:[:,](\d*))?", rest)
        if match is None:
            raise ConfigError(
                f"bad MAVLink URL {url!r}: expected serial:DEVICE[:BAUD]", key="mavlink"
            )
        return Endpoint("serial", device=match.group(1), baud=_baud(url, match.group(2) or ""))
    if text.startswith("/dev/") or re.fullmatch(r"COM\d+(,\d+)?", text, re.IGNORECASE):
        device, _, baud = text.partition(",")
        return Endpoint("serial", device=device, baud=_baud(url, baud))
    raise ConfigError(
        f"bad MAVLink URL {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device",
        key="mavlink",
    )


def _host_port(url: str, rest: str, *, listening: bool) -> tuple[str, int]:
    match = re.fullmatch(r"\[([^\]]+)\]:(\d+)|([^:\[\]]+):(\d+)", rest)
    if match is None:
        raise ConfigError(f"bad MAVLink URL {url!r}: expected HOST:PORT", key="mavlink")
    host = match.group(1) or match.group(3)
    port = int(match.group(2) or match.group(4))
    if not (0 if listening else 1) <= port <= 65535:
        raise ConfigError(f"bad MAVLink URL {url!r}: port {port} out of range", key="mavlink")
    return host, port


def _baud(url: str, text: str) -> int:
    if not text:
        return _DEFAULT_BAUD
    if not text.isdigit() or int(text) <= 0:
        raise ConfigError(f"bad MAVLink URL {url!r}: bad baud rate {text!r}", key="mavlink")
    return int(text)


# ----------------------------------------------------------------------------------
# Links
# ----------------------------------------------------------------------------------

_QUEUE_SIZE = 4096
_MAX_TCP_BACKLOG = 1 << 20


class _Closed:
    """Queue sentinel: the transport is gone."""


class MavlinkLink(Link):
    """A :class:`Link` over a byte transport, using a :class:`Codec` and an optional tlog.

    Subclasses provide ``_write(frame) -> bool`` and call ``_accept(data, stream=...)``
    with what arrives. ``stats`` is the codec's: link-level rejections
    (``foreign_peer``, ``overflow``) land in the same counter.
    """

    def __init__(self, codec: Codec, tlog: TlogWriter | None) -> None:
        super().__init__(codec.system_id, codec.component_id)
        self.codec = codec
        self.stats = codec.stats
        self.unsent = 0  # frames dropped because there was nowhere to send them
        self._tlog = tlog
        self._queue: asyncio.Queue[Message | _Closed] = asyncio.Queue(_QUEUE_SIZE)
        self._closed = False

    async def recv(self) -> Message:
        item = await self._queue.get()
        if isinstance(item, _Closed):
            self._queue.put_nowait(item)  # every later recv() fails too
            raise LinkError("MAVLink link closed")
        return item

    def set_system_id(self, system_id: int) -> None:
        """Speak as ``system_id`` from now on (the vehicle's id, learned from its heartbeat)."""
        self.codec.set_system_id(system_id)
        self.system_id = system_id

    def send(self, name: str, /, **fields: Any) -> None:
        if self._closed:
            raise LinkError("MAVLink link closed")
        if not self._can_send():
            self.unsent += 1
            return
        frame = self.codec.encode(name, fields, component_id=self.component_id)
        if self._write(frame):
            if self._tlog is not None:
                self._tlog.write(frame)
        else:
            self.stats.sent -= 1
            self.unsent += 1

    def _can_send(self) -> bool:
        return True

    def _write(self, frame: bytes) -> bool:
        raise NotImplementedError

    def _accept(self, data: bytes, *, stream: bool) -> int:
        """Decode ``data``, log and queue what is accepted; return how many were."""
        frames = self.codec.feed_frames(data) if stream else self.codec.decode_frames(data)
        for msg, raw in frames:
            if self._tlog is not None:
                self._tlog.write(raw)
            if self._queue.full():
                self._queue.get_nowait()
                self.stats.reject("overflow")
            self._queue.put_nowait(msg)
        return len(frames)

    def _mark_closed(self) -> None:
        if not self._closed:
            self._closed = True
            if self._queue.full():
                self._queue.get_nowait()
            self._queue.put_nowait(_Closed())

    async def close(self) -> None:
        self._mark_closed()
        if self._tlog is not None:
            self._tlog.close()


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._link._on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        log.debug("UDP error on %s: %s", self._link.url, exc)


class UdpLink(MavlinkLink):
    """``udpin`` (bind; lock onto the first valid peer) or ``udpout`` (fixed peer).

    Unlike pymavlink's udpin, which answers whoever sent last, replies only ever go to
    the peer locked onto; datagrams from any other address are dropped unread and
    counted as ``foreign_peer``. With signing required only a validly signed frame can
    lock the peer.

    A ``udpin`` link re-locks when its peer has been silent (no accepted frame) for
    more than ``relock_after_s``: the next datagram from another address that decodes
    to at least one accepted frame (validly signed, when signing is required) becomes
    the peer. That is how a restarted peer, which comes back from a new source port,
    is served again; a live peer cannot be taken over.
    """

    #: Silence (s) after which a udpin link accepts a new peer: three missed 1 Hz
    #: heartbeats, the companion's own link-loss criterion.
    RELOCK_AFTER_S = 3.0

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None, *, listening: bool,
                 relock_after_s: float | None = None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self.listening = listening
        self.peer: tuple[str, int] | None = None
        self.relock_after_s = self.RELOCK_AFTER_S if relock_after_s is None else relock_after_s
        self.relocks = 0
        self._peer_heard = -float("inf")  # time.monotonic() of the peer's last accepted frame
        self._transport: asyncio.DatagramTransport | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port), e.g. to learn the port picked for ``udpin:HOST:0``."""
        if self._transport is None:
            raise LinkError("link not open")
        sock = self._transport.get_extra_info("sockname")
        return str(sock[0]), int(sock[1])

    async def _open(self, host: str, port: int) -> None:
        loop = asyncio.get_running_loop()
        try:
            infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError as exc:
            raise LinkError(f"{self.url}: cannot resolve {host!r}: {exc}") from exc
        family, _, _, _, sockaddr = infos[0]
        try:
            if self.listening:
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(host, port), family=family
                )
            else:
                self.peer = (str(sockaddr[0]), int(sockaddr[1]))
                anyhost = "::" if family == socket.AF_INET6 else "0.0.0.0"
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(anyhost, 0), family=family
                )
        except OSError as exc:
            raise LinkError(f"{self.url}: {exc}") from exc
        self._transport = transport

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        now = time.monotonic()
        if self.peer is not None and addr != self.peer:
            silent = now - self._peer_heard
            if not self.listening or silent <= self.relock_after_s:
                self.stats.reject("foreign_peer")
                return
            if not self._accept(data, stream=False):
                return  # the codec counted why; a peer is only taken on a valid frame
            log.warning("%s: peer %s:%d silent for %.1f s; re-locked onto %s:%d",
                        self.url, *self.peer, silent, *addr)
            self.peer = addr
            self.relocks += 1
            self._peer_heard = now
            return
        accepted = self._accept(data, stream=False)
        if accepted:
            self._peer_heard = now
        if self.peer is None and accepted:
            self.peer = addr
            log.info("%s: locked onto peer %s:%d", self.url, *addr)

    def _can_send(self) -> bool:
        return self.peer is not None and self._transport is not None

    def _write(self, frame: bytes) -> bool:
        assert self._transport is not None and self.peer is not None
        try:
            self._transport.sendto(frame, self.peer)
        except OSError as exc:
            log.debug("%s: sendto failed: %s", self.url, exc)
            return False
        return True

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        await super().close()


class TcpLink(MavlinkLink):
    """A TCP byte stream: ``tcp`` connects out; ``tcpin`` serves one client at a time.

    For ``tcpin`` the first client is the peer; others are refused (``foreign_peer``)
    until it disconnects.
    """

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self._writer: asyncio.StreamWriter | None = None
        self._reader_task: asyncio.Task[None] | None = None
        self._server: asyncio.Server | None = None
        self._warned_backlog = False

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port) of a ``tcpin`` server, or the client socket's."""
        if self._server is not None:
            sock = self._server.sockets[0].getsockname()
        elif self._writer is not None:
            sock = self._writer.get_extra_info("sockname")
        else:
            raise LinkError("link not open")
        return str(sock[0]), int(sock[1])

    async def _connect(self, host: str, port: int, timeout: float = 10.0) -> None:
        try:
            reader, writer = await asyncio.wait_for(asyncio.open_connection(host, port), timeout)
        except (OSError, asyncio.TimeoutError) as exc:
            raise LinkError(f"{self.url}: cannot connect: {exc or 'timeout'}") from exc
        self._attach(reader, writer, closes_link=True)

    async def _serve(self, host: str, port: int) -> None:
        try:
            self._server = await asyncio.start_server(self._on_client, host, port)
        except OSError as exc:
            raise LinkError(f"{self.url}: {exc}") from exc

    async def _on_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self._writer is not None:
            self.stats.reject("foreign_peer")
            writer.close()
            return
        log.info("%s: client %s connected", self.url, writer.get_extra_info("peername"))
        self._attach(reader, writer, closes_link=False)

    def _attach(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, *, closes_link: bool
    ) -> None:
        self._writer = writer
        self._reader_task = asyncio.create_task(self._read_loop(reader, writer, closes_link))

    async def _read_loop(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, closes_link: bool
    ) -> None:
        try:
            while True:
                chunk = await reader.read(4096)
                if not chunk:
                    break
                self._accept(chunk, stream=True)
        except (OSError, asyncio.IncompleteReadError) as exc:
            log.info("%s: connection lost: %s", self.url, exc)
        finally:
            if self._writer is writer:
                self._writer = None
            writer.close()
            if closes_link:
                self._mark_closed()

    def _can_send(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    def _write(self, frame: bytes) -> bool:
        assert self._writer is not None
        if self._writer.transport.get_write_buffer_size() > _MAX_TCP_BACKLOG:
            if not self._warned_backlog:
                log.warning("%s: peer not reading; dropping outgoing frames", self.url)
                self._warned_backlog = True
            return False
        self._writer.write(frame)
        return True

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        if self._writer is not None:
            self._writer.close()
        if self._reader_task is not None:
            self._reader_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._reader_task
        await super().close()


class SerialLink(MavlinkLink):
    """A serial port through pyserial: a reader thread and a one-thread write executor."""

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self._port: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mavlink-serial-tx")

    async def _open(self, device: str, baud: int) -> None:
        try:
            import serial  # pyserial
        except ImportError as exc:
            raise LinkError(
                f"{self.url}: serial links need pyserial (pip install pyserial)"
            ) from exc
        loop = asyncio.get_running_loop()
        try:
            self._port = await loop.run_in_executor(
                None, lambda: serial.Serial(device, baud, timeout=0.2, write_timeout=1.0)
            )
        except (OSError, ValueError, serial.SerialException) as exc:
            raise LinkError(f"{self.url}: cannot open {device}: {exc}") from exc
        self._thread = threading.Thread(
            target=self._read_thread, args=(loop,), name="mavlink-serial-rx", daemon=True
        )
        self._thread.start()

    def _read_thread(self, loop: asyncio.AbstractEventLoop) -> None:
        while not self._stop.is_set():
            try:
                chunk = self._port.read(max(1, self._port.in_waiting))
            except Exception as exc:  # serial.SerialException, OSError on unplug
                if not self._stop.is_set():
                    log.warning("%s: read failed: %s", self.url, exc)
                    loop.call_soon_threadsafe(self._mark_closed)
                return
            if chunk:
                loop.call_soon_threadsafe(self._accept_stream, bytes(chunk))

    def _accept_stream(self, chunk: bytes) -> None:
        self._accept(chunk, stream=True)

    def _can_send(self) -> bool:
        return self._port is not None

    def _write(self, frame: bytes) -> bool:
        self._writer.submit(self._write_blocking, frame)
        return True

    def _write_blocking(self, frame: bytes) -> None:
        try:
            self._port.write(frame)
        except Exception as exc:  # serial timeouts / unplug: drop the frame
            log.debug("%s: write failed: %s", self.url, exc)

    async def close(self) -> None:
        self._stop.set()
        if self._port is not None:
            with contextlib.suppress(Exception):
                self._port.close()
        self._writer.shutdown(wait=False)
        await super().close()


async def open_link(
    url: str,
    system_id: int,
    component_id: int,
    *,
    signing: SigningConfig | None = None,
    tlog_path: str | os.PathLike[str] | None = None,
) -> Link:
    """Open ``url`` as an asyncio :class:`Link` speaking MAVLink 2 as (system, component).

    Raises :class:`ConfigError` for a malformed URL and :class:`LinkError` when the
    transport cannot be opened. The returned object is a :class:`MavlinkLink`.
    """
    endpoint = parse_url(url)
    codec = Codec(system_id, component_id, signing)
    tlog = TlogWriter(tlog_path) if tlog_path is not None else None
    link: MavlinkLink
    try:
        if endpoint.scheme in ("udpin", "udpout"):
            udp = UdpLink(url, codec, tlog, listening=endpoint.scheme == "udpin")
            await udp._open(endpoint.host, endpoint.port)
            link = udp
        elif endpoint.scheme == "tcp":
            tcp = TcpLink(url, codec, tlog)
            await tcp._connect(endpoint.host, endpoint.port)
            link = tcp
        elif endpoint.scheme == "tcpin":
            tcp = TcpLink(url, codec, tlog)
            await tcp._serve(endpoint.host, endpoint.port)
            link = tcp
        else:
            ser = SerialLink(url, codec, tlog)
            await ser._open(endpoint.device, endpoint.baud)
            link = ser
    except BaseException:
        if tlog is not None:
            tlog.close()
        raise
    log.info("opened MAVLink link %s as %d/%d", url, system_id, component_id)
    return link
