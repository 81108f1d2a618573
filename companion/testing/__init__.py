"""Test doubles and harnesses, shared by the tests and the benchmarks.

Part of the package (like httpx's ``MockTransport`` or python-can's virtual bus) so
that tests and benchmarks import them by name; nothing else in :mod:`companion`
imports this package.

* :mod:`~companion.testing.site`: the test site (origin, ids), a short scenario, a config
* :mod:`~companion.testing.fake_autopilot`: :class:`FakeAutopilot`, the vehicle's end
  of a link (a :class:`~companion.mavlink.transports.VirtualBus` or a :class:`MemoryLink`)
* :mod:`~companion.testing.memory_link`: :class:`MemoryLink`, one in-memory link (with a
  codec, frames; without, the messages as given), the test at its far end
* :mod:`~companion.testing.wire_frames`: frame builders and mutators, the fuzz corpus, floods
* :mod:`~companion.testing.harness`: the companion over a :class:`MemoryLink`, its commands
  checked as they are sent, and the fuzz soak
* :mod:`~companion.testing.faultproxy`: the UDP fault proxy
* :mod:`~companion.testing.rig`: the sim and the companion as processes behind the
  proxy, and the fault cases
* :mod:`~companion.testing.processes`: the sim and the companion as processes
* :mod:`~companion.testing.stranger`: a stranger flooding the companion's ``udpin``
  port before the autopilot speaks (the threat-model case)
* :mod:`~companion.testing.ports`: a vehicle port recording every command and report
* :mod:`~companion.testing.wire_limits`: sent commands judged against the limits the
  autopilot reported (the wire oracle)
* :mod:`~companion.testing.kill_point`: when to kill the companion for the fallback test
* :mod:`~companion.testing.network_median`: the network-fault acceptance as a median
"""
