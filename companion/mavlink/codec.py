"""The MAVLink 2 wire codec: field dicts to frames and back, with signing checks.

Works on bytes with the generated dialect's message classes and CRC; it never raises
on garbage. What it refuses is counted in its :class:`LinkStats` by reason, the same
counter the transport over it reports.
"""

from __future__ import annotations

import hashlib
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from companion.errors import ConfigError, LinkError
from companion.mavlink.dialect import load_dialect
from companion.mavlink.message import LinkStats, Message
from companion.mavlink.signing import NEW_STREAM_WINDOW, SigningConfig, signing_timestamp

__all__ = ["Codec", "frame_length"]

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
            self._packer.signing.timestamp = signing_timestamp()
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

    def crc_extra(self, msg_id: int) -> int | None:
        """The CRC seed of message ``msg_id``, or None when the dialect lacks it."""
        cls = self._dialect.mavlink_map.get(msg_id)
        return None if cls is None else int(cls.crc_extra)

    def payload_layout(self, name: str) -> list[tuple[str, str, int]]:
        """(field, struct code, count) of ``name``'s payload in wire order.

        Char arrays have code ``"s"`` and count = bytes. For tools that build payloads
        byte by byte (fuzzers), which :meth:`encode` would refuse.
        """
        cls = self._message_class(name)
        codes = re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format.lstrip("<"))
        return [(fname, code, int(n or 1))
                for fname, (n, code) in zip(cls.ordered_fieldnames, codes, strict=True)]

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
                mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp())
            frame = bytes(msg.pack(mav))
        except Exception as exc:  # TypeError, struct.error, IndexError, ...
            raise LinkError(f"cannot encode {name}: {exc}") from exc
        self._seq[comp] = (self._seq.get(comp, 0) + 1) % 256
        return frame

    def raw_frame(self, msg_id: int, payload: bytes, *, src_system: int,
                  src_component: int, seq: int = 0, crc_extra: int | None = None) -> bytes:
        """An unsigned MAVLink 2 frame around any ``payload`` (cut to 255 bytes).

        The CRC is right when ``msg_id`` is known (or ``crc_extra`` given; unknown ids
        get seed 0). Counts nothing: for tests and fuzzers that need frames
        :meth:`encode` would refuse to build.
        """
        payload = payload[:255]
        raw = struct.pack("<BBBBBBBHB", _MAGIC_V2, len(payload), 0, 0, seq & 0xFF,
                          src_system & 0xFF, src_component & 0xFF, msg_id & 0xFFFF,
                          (msg_id >> 16) & 0xFF) + payload
        extra = self.crc_extra(msg_id) if crc_extra is None else crc_extra
        crc = self._crc(raw, _HEADER_V2, len(payload), extra or 0)
        return raw + struct.pack("<H", crc)

    def fix_crc(self, frame: bytes) -> bytes:
        """``frame`` with its CRC recomputed after an edit, so the edit reaches the decoders.

        Only MAVLink 2 frames of known ids long enough to hold a CRC are changed (a
        signature, if any, is left as it is); anything else is returned unchanged.
        """
        if len(frame) < _HEADER_V2 + 2 or frame[0] != _MAGIC_V2:
            return frame
        plen = frame[1]
        if len(frame) < _HEADER_V2 + plen + 2:
            return frame
        extra = self.crc_extra(frame[7] | (frame[8] << 8) | (frame[9] << 16))
        if extra is None:
            return frame
        body = bytearray(frame)
        struct.pack_into("<H", body, _HEADER_V2 + plen,
                         self._crc(bytes(body), _HEADER_V2, plen, extra))
        return bytes(body)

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

    def decode_recorded(self, data: bytes) -> list[Message]:
        """Messages in complete frames as recorded (a tlog's, a capture's).

        CRCs are checked, signatures are not, and nothing is counted.
        """
        out, _ = self._scan(bytes(data), datagram=True, verify=False)
        return [msg for msg, _ in out]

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

    def _crc(self, raw: bytes, header: int, plen: int, crc_extra: int) -> int:
        crc = self._dialect.x25crc(raw[1 : header + plen])
        crc.accumulate(bytes([crc_extra]))
        return int(crc.crc)

    def _crc_ok(self, raw: bytes, header: int, plen: int, crc_extra: int) -> bool:
        (wire,) = struct.unpack_from("<H", raw, header + plen)
        return self._crc(raw, header, plen, crc_extra) == wire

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
        elif stamp + NEW_STREAM_WINDOW < self._packer.signing.timestamp:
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


def frame_length(data: bytes, pos: int = 0) -> int | None:
    """Length of the frame whose start byte is ``data[pos]``, from its header alone.

    None when ``data[pos]`` is no MAVLink start byte or the header is cut short
    (a MAVLink 2 frame's length depends on its signed flag, byte 2).
    """
    if pos + 3 > len(data):
        return None
    magic = data[pos]
    if magic == _MAGIC_V2:
        signed = bool(data[pos + 2] & _IFLAG_SIGNED)
        return _HEADER_V2 + data[pos + 1] + 2 + (_SIGNATURE_LEN if signed else 0)
    if magic == _MAGIC_V1:
        return _HEADER_V1 + data[pos + 1] + 2
    return None
