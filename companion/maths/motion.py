"""Where the UAV was between two reported states: dead reckoning and turn interpolation.

Used to pair a radar measurement with the UAV state at its own time when the autopilot's
positions arrive at another rate (docs/conventions.md, Frames and units: each measurement
is fused with the state at its time). Pure functions of :class:`~companion.types.UAVState`.
"""

from __future__ import annotations

import math

from companion.maths.angles import wrap_pi
from companion.types import UAVState


def carry(state: UAVState, dt: float) -> UAVState:
    """``state`` carried ``dt`` seconds forward in a straight line (dt <= 0: itself)."""
    if dt <= 0.0:
        return state
    return UAVState(state.north + state.speed * dt * math.cos(state.course),
                    state.east + state.speed * dt * math.sin(state.course),
                    state.speed, state.course)


def along_turn(a: UAVState, b: UAVState, span: float, tau: float) -> UAVState:
    """The UAV ``tau`` s after state ``a`` on the way to state ``b`` (``span`` s after ``a``).

    A constant-rate turn at the mean speed from ``a``, its end mismatch with ``b`` spread
    linearly over the span, so the result is exact at both ends.
    """
    w = tau / span
    rate = wrap_pi(b.course - a.course) / span
    v = 0.5 * (a.speed + b.speed)

    def arc(t: float) -> tuple[float, float]:
        if abs(rate) < 1e-9:
            return (a.north + v * t * math.cos(a.course), a.east + v * t * math.sin(a.course))
        c1 = a.course + rate * t
        return (a.north + v / rate * (math.sin(c1) - math.sin(a.course)),
                a.east + v / rate * (math.cos(a.course) - math.cos(c1)))

    n, e = arc(tau)
    n_end, e_end = arc(span)
    return UAVState(n + w * (b.north - n_end), e + w * (b.east - e_end),
                    a.speed + w * (b.speed - a.speed), wrap_pi(a.course + rate * tau))
