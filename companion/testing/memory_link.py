"""One in-memory link for socket-free tests, in the manner of httpx's ``MockTransport``.

:class:`MemoryLink` stands where a UDP link stands, with the test as the other end:

* with a :class:`~companion.mavlink.codec.Codec`, every send is encoded as a UDP
  link's would be (float32, int ranges, CRC, signing); each frame goes to ``on_send``
  (checked at the instant it is sent, or fed to another link) and is kept in
  ``frames`` until :meth:`take`; :meth:`feed` takes datagrams as a UDP link takes them
  (decoded by the same codec, queued for :meth:`recv`);
* without one, nothing becomes bytes: every send is kept as ``(name, fields)`` in
  ``sent``, as given (the outbox's and the port's tests read what was said).

With ``fail``, every send raises :class:`~companion.errors.LinkError` (a link down).
The production in-memory transport, two ends and no codec, is
:class:`~companion.mavlink.transports.VirtualBus`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from companion.errors import LinkError
from companion.mavlink.codec import Codec
from companion.mavlink.transports import MavlinkLink

__all__ = ["MemoryLink"]


class MemoryLink(MavlinkLink):
    """A link whose far end is the test: sends go to ``on_send`` and are kept, datagrams
    arrive through :meth:`feed`.

    ``codec`` None: sends are kept as ``(name, fields)`` in ``sent`` (the link speaks as
    ``system_id``/``component_id``); else frames are kept in ``frames``, at most ``keep``
    of the newest.
    """

    def __init__(self, codec: Codec | None = None, *,
                 on_send: Callable[[bytes], object] | None = None, fail: bool = False,
                 keep: int | None = None, system_id: int = 255,
                 component_id: int = 191) -> None:
        super().__init__(codec if codec is not None else Codec(system_id, component_id), None)
        self.encodes = codec is not None
        self.on_send = on_send
        self.fail = fail
        self.sent: list[tuple[str, dict[str, Any]]] = []
        self.frames: list[bytes] = []
        self._keep = keep

    def send(self, name: str, /, **fields: Any) -> None:
        if self.fail:
            raise LinkError("link down")
        if self.encodes:
            super().send(name, **fields)
        else:
            self.sent.append((name, fields))

    def _write(self, frame: bytes) -> bool:
        if self.on_send is not None:
            self.on_send(frame)
        self.frames.append(frame)
        if self._keep is not None and len(self.frames) > self._keep:
            del self.frames[: len(self.frames) - self._keep]
        return True

    def feed(self, datagram: bytes) -> int:
        """Decode ``datagram`` and queue what is accepted, as a UDP link does; how many."""
        return self._accept(datagram, stream=False)

    def take(self) -> list[bytes]:
        """The frames sent since the last call."""
        out, self.frames = self.frames, []
        return out
