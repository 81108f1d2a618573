"""MAVLink transport: a backend-neutral ``Link`` and its backends.

``base`` holds the pymavlink-free ABC and the in-process ``VirtualBus`` used by tests;
``mavlink`` is the only module in the project that imports pymavlink.
"""

from companion.link.base import Link, LinkStats, Message, VirtualBus

__all__ = ["Link", "LinkStats", "Message", "VirtualBus"]
