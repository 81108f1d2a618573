"""Serial ports (``/dev/ttyX[,BAUD]``, ``COMn``, ``serial:DEVICE[:BAUD]``) through pyserial."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

from companion.errors import LinkError
from companion.mavlink.transports.base import MavlinkLink
from companion.mavlink.urls import LinkAddress, bad_url, baud

if TYPE_CHECKING:
    from typing import Self

    from companion.mavlink.codec import Codec
    from companion.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

__all__ = ["SerialLink"]


class SerialLink(MavlinkLink):
    """A serial port through pyserial: a reader thread and a one-thread write executor."""

    schemes = ("serial",)
    spelling = "a serial device"

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self._port: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mavlink-serial-tx")

    @classmethod
    def parse(cls, url: str, scheme: str, rest: str) -> LinkAddress:
        """``serial:DEVICE[:BAUD]`` (or ``,BAUD``)."""
        match = re.fullmatch(r"(.+?)(?:[:,](\d*))?", rest)
        if match is None:
            raise bad_url(url, "expected serial:DEVICE[:BAUD]")
        return LinkAddress("serial", device=match.group(1), baud=baud(url, match.group(2) or ""))

    @classmethod
    def parse_bare(cls, url: str, text: str) -> LinkAddress | None:
        """``/dev/ttyX[,BAUD]`` or ``COMn[,BAUD]``."""
        if text.startswith("/dev/") or re.fullmatch(r"COM\d+(,\d+)?", text, re.IGNORECASE):
            device, _, rate = text.partition(",")
            return LinkAddress("serial", device=device, baud=baud(url, rate))
        return None

    @classmethod
    async def _from_address(
        cls, url: str, address: LinkAddress, codec: Codec, tlog: TlogWriter | None
    ) -> Self:
        link = cls(url, codec, tlog)
        await link._open_port(address.device, address.baud)
        return link

    async def _open_port(self, device: str, baud: int) -> None:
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
