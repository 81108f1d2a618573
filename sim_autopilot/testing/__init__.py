"""Process rigs for the system tests and the fault benchmarks: the sim autopilot and the
companion as real processes, the UDP fault proxy between them, and what is measured on them.

Apart from :mod:`companion.testing` (the small in-process doubles) because these import
the sim or start processes, which the companion's own package must not carry.

* :mod:`~sim_autopilot.testing.processes`: the sim and the companion as processes
* :mod:`~sim_autopilot.testing.faultproxy`: the UDP fault proxy
* :mod:`~sim_autopilot.testing.rig`: the sim and the companion as processes behind the
  proxy, and the runs each fault case makes
* :mod:`~sim_autopilot.testing.stranger`: a stranger flooding the companion's ``udpin``
  port before the autopilot speaks (the threat-model case)
* :mod:`~sim_autopilot.testing.kill_point`: when to kill the companion for the fallback test
* :mod:`~sim_autopilot.testing.network_median`: the network-fault acceptance as a median
* :mod:`~sim_autopilot.testing.sim_rig`: the sim's endpoint without sockets, the test as
  its ground station
"""
