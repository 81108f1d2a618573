"""The airframe's ArduPlane-like roll and speed response (``uav.response: arduplane``),
measured from step responses, and the tuning it reads from the parameter table."""

from __future__ import annotations

import itertools
import math

import pytest

from companion.maths.exact_step import G
from companion.types import UAVState, VehicleLimits
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.vehicle.dynamics import ArduPlaneTuning
from sim_autopilot.vehicle.kinematic import KinematicDynamics
from sim_autopilot.world.scenario import load_scenario
from sim_autopilot.world.world import World

DT = 0.02
LIMITS = VehicleLimits(12.0, 30.0, 3.0, math.radians(45.0))


def tuning(**kw: float) -> ArduPlaneTuning:
    base = {"roll_tc": 0.5, "roll_rate_max": math.inf, "tecs_tc": 5.0, "climb_max": 5.0,
            "sink_min": 2.0}
    return ArduPlaneTuning(**{**base, **kw})


def vehicle(t: ArduPlaneTuning | None, speed: float = 20.0,
            limits: VehicleLimits = LIMITS) -> KinematicDynamics:
    return KinematicDynamics(UAVState(0.0, 0.0, speed, 0.0), limits, tuning=t)


def history(v: KinematicDynamics, seconds: float, attr: str) -> list[float]:
    out = [getattr(v, attr)]
    for _ in range(round(seconds / DT)):
        v.step(DT)
        out.append(getattr(v, attr))
    return out


def time_to_fraction(values: list[float], start: float, end: float, fraction: float) -> float:
    """Time at which ``values`` first cover ``fraction`` of the step start -> end."""
    goal = start + fraction * (end - start)
    for k, x in enumerate(values):
        if (x - goal) * (end - start) >= 0.0:
            return k * DT
    return math.inf


# -- defaults --------------------------------------------------------------------------

def test_tuning_defaults_are_arduplanes() -> None:
    t = ArduPlaneTuning.from_params(autopilot_params().value)
    # RLL2SRV_TCONST 0.5 s, RLL2SRV_RMAX 0 = no roll-rate limit, TECS_TIME_CONST 5 s,
    # TECS_CLMB_MAX 5 m/s, TECS_SINK_MIN 2 m/s
    assert t == ArduPlaneTuning(0.5, math.inf, 5.0, 5.0, 2.0)
    limited = ArduPlaneTuning.from_params(autopilot_params({"RLL2SRV_RMAX": 45}).value)
    assert limited.roll_rate_max == pytest.approx(math.radians(45.0))


def test_response_follows_the_scenario_setting() -> None:
    assert World(load_scenario("reference"), 0).vehicle.tuning is None  # ideal: the paper's
    t = World(load_scenario("physical"), 0).vehicle.tuning
    assert t is not None and t.roll_rate_max == pytest.approx(math.radians(45.0))


# -- roll --------------------------------------------------------------------------------

def test_roll_step_has_the_time_constant() -> None:
    v = vehicle(tuning(roll_tc=0.5))
    target = math.radians(30.0)
    v.command_bank(target)
    banks = history(v, 3.0, "bank")
    assert time_to_fraction(banks, 0.0, target, 1.0 - math.exp(-1.0)) == pytest.approx(0.5, abs=DT)
    assert time_to_fraction(banks, 0.0, target, 0.95) == pytest.approx(1.5, abs=DT)  # 3 tau
    assert banks[-1] == pytest.approx(target * (1.0 - math.exp(-6.0)), rel=1e-9)


def test_roll_rate_is_limited() -> None:
    v = vehicle(tuning(roll_tc=0.5, roll_rate_max=math.radians(20.0)))
    v.command_bank(math.radians(40.0))
    banks = history(v, 1.0, "bank")
    rates = [(b - a) / DT for a, b in itertools.pairwise(banks)]
    assert max(rates) == pytest.approx(math.radians(20.0), rel=1e-9)  # 80 deg/s unlimited
    assert banks[-1] == pytest.approx(math.radians(20.0), rel=1e-9)  # still on the limit
    # near the target the error over tau is below the limit: the first-order tail
    tail = history(v, 4.0, "bank")
    assert tail[-1] == pytest.approx(math.radians(40.0), abs=1e-3)


def test_ideal_bank_follows_at_once() -> None:
    v = vehicle(None)
    v.command_bank(math.radians(30.0))
    v.step(DT)
    assert v.bank == math.radians(30.0)


# -- speed -------------------------------------------------------------------------------

def test_airspeed_follows_the_demand_with_the_tecs_time_constant() -> None:
    # no TECS rate limit (huge energy rates): a pure first-order lag of TECS_TIME_CONST
    v = vehicle(tuning(tecs_tc=5.0, climb_max=1e4, sink_min=1e4))
    v.command_speed(22.0, 1000.0)  # GUIDED_CHANGE_SPEED with param3 = 0
    speeds = history(v, 20.0, "airspeed")
    assert time_to_fraction(speeds, 20.0, 22.0, 1.0 - math.exp(-1.0)) == pytest.approx(
        5.0, abs=DT)
    assert speeds[-1] == pytest.approx(22.0 - 2.0 * math.exp(-4.0), abs=1e-2)


def test_tecs_limits_the_demands_rate() -> None:
    # a fast lag: the airspeed rides on TECS's rate-limited demand
    v = vehicle(tuning(tecs_tc=0.1, climb_max=5.0, sink_min=2.0), speed=20.0)
    v.command_speed(28.0, 1000.0)
    for _ in range(50):
        v.step(DT)
    before = v.tecs_demand
    v.step(DT)
    up = (v.tecs_demand - before) / DT
    assert up == pytest.approx(0.5 * 5.0 * G / v.airspeed, rel=0.02)  # 0.5 STEdot_max / V
    v.command_speed(12.0, 1000.0)
    for _ in range(50):
        v.step(DT)
    before = v.tecs_demand
    v.step(DT)
    down = (before - v.tecs_demand) / DT
    assert down == pytest.approx(0.5 * 2.0 * G / v.airspeed, rel=0.02)  # 0.5 STEdot_min / V


def test_guided_ramp_moves_the_demand_at_the_commanded_rate() -> None:
    v = vehicle(tuning(tecs_tc=0.1, climb_max=1e4, sink_min=1e4))
    v.command_speed(25.0, 0.5)
    history(v, 4.0, "airspeed")
    assert v.airspeed_demand == pytest.approx(22.0, abs=1e-9)  # 20 + 0.5 * 4
    assert v.airspeed == pytest.approx(22.0 - 0.5 * 0.1, abs=0.01)  # lags by rate * tau


def test_airframe_acceleration_limit_caps_the_response() -> None:
    lim = VehicleLimits(12.0, 30.0, 0.5, math.radians(45.0))
    v = vehicle(tuning(tecs_tc=0.5, climb_max=1e4, sink_min=1e4), limits=lim)
    v.command_speed(30.0, 1000.0)
    speeds = history(v, 2.0, "airspeed")
    rates = [(b - a) / DT for a, b in itertools.pairwise(speeds)]
    assert max(rates) == pytest.approx(0.5, rel=1e-9)


def test_ideal_speed_ramps_linearly() -> None:
    v = vehicle(None)
    v.command_speed(25.0, 1.0)
    history(v, 2.0, "airspeed")
    assert v.airspeed == pytest.approx(22.0, abs=1e-9)


def test_param_set_retunes_the_airframe_live() -> None:
    from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for

    world = World(load_scenario("physical"), 0)
    modes = mode_machine_for(world, 20.0)
    airframe = GuidedAirframe(world, modes)
    assert world.vehicle.tuning is not None and world.vehicle.tuning.roll_tc == 0.5
    modes.params.set("RLL2SRV_TCONST", 0.8)
    modes.params.set("RLL2SRV_RMAX", 0)
    airframe.advance_to(0.5)
    assert world.vehicle.tuning == ArduPlaneTuning(
        pytest.approx(0.8), math.inf, 5.0, 5.0, 2.0)  # type: ignore[arg-type]
