"""Small in-process test doubles, shared by the tests and the benchmarks.

Part of the package (like httpx's ``MockTransport`` or python-can's virtual bus) so
that tests and benchmarks import them by name; nothing else in :mod:`companion`
imports this package. Nothing here imports the sim or starts a process: the process
rigs and the fault proxy are in :mod:`sim_autopilot.testing`.

* :mod:`~companion.testing.site`: the test site (origin, ids, the paper's limits), a
  short scenario, a config
* :mod:`~companion.testing.memory_link`: :class:`MemoryLink`, one in-memory link (with a
  codec, frames; without, the messages as given), the test at its far end
* :mod:`~companion.testing.fake_autopilot`: :class:`FakeAutopilot`, the vehicle's end
  of a link (a :class:`~companion.mavlink.transports.VirtualBus` or a :class:`MemoryLink`)
* :mod:`~companion.testing.wire_frames`: MAVLink frame builders and mutators, the fuzz
  corpus, floods
* :mod:`~companion.testing.harness`: the companion over a :class:`MemoryLink`, its commands
  checked as they are sent, and the fuzz soak
* :mod:`~companion.testing.ports`: a vehicle port recording every command and report
* :mod:`~companion.testing.wire_limits`: sent commands judged against the limits the
  autopilot reported (the wire oracle)
* :mod:`~companion.testing.numeric`: numerical references (a gradient, box QPs, the
  continuous kinematics of one period)
"""
