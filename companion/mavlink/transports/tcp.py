"""TCP: ``tcp`` connects out; ``tcpin`` serves one client at a time."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import TYPE_CHECKING

from companion.errors import LinkError
from companion.mavlink.transports.base import MavlinkLink
from companion.mavlink.urls import LinkAddress, host_port

if TYPE_CHECKING:
    from typing import Self

    from companion.mavlink.codec import Codec
    from companion.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

__all__ = ["TcpLink"]

#: Outgoing bytes queued for a peer that does not read, beyond which frames are dropped.
_MAX_TCP_BACKLOG = 1 << 20


class TcpLink(MavlinkLink):
    """A TCP byte stream: ``tcp`` connects out; ``tcpin`` serves one client at a time.

    For ``tcpin`` the first client is the peer; others are refused (``foreign_peer``)
    until it disconnects.
    """

    schemes = ("tcp", "tcpin")
    spelling = "tcp:HOST:PORT, tcpin:HOST:PORT"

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

    @classmethod
    def parse(cls, url: str, scheme: str, rest: str) -> LinkAddress:
        """``tcp:HOST:PORT`` (connect) or ``tcpin:HOST:PORT`` (serve)."""
        host, port = host_port(url, rest, listening=scheme == "tcpin")
        return LinkAddress(scheme, host=host, port=port)

    @classmethod
    async def _from_address(
        cls, url: str, address: LinkAddress, codec: Codec, tlog: TlogWriter | None
    ) -> Self:
        link = cls(url, codec, tlog)
        if address.scheme == "tcpin":
            await link._serve(address.host, address.port)
        else:
            await link._connect(address.host, address.port)
        return link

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
