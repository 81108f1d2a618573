"""Fuzzing the companion's message handling in-process (hypothesis, bounded for CI).

Random bytes and mutated real frames (bit flips, truncation, splices, length-field
lies, payload edits with the CRC fixed up so they reach the decoders, edge values in
every field, foreign and own identities, floods) go through the real
:class:`~companion.mavlink.codec.Codec` into the companion's :class:`VehicleView`, then
a decision is made on what was accepted. Invariants: nothing raises, every rejection
has a reason, accepted input never makes the policy fail, and every command sent is
within the configured limits and only follows an armed + GUIDED heartbeat of the
vehicle's own autopilot. The generators and the harness are in
:mod:`companion.testing`; ``python benchmarks/fuzz_soak.py --seconds N`` is the longer soak.
"""

from __future__ import annotations

import asyncio
import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.signing import SigningConfig
from companion.testing import wire_frames
from companion.testing.fake_autopilot import FakeAutopilot
from companion.testing.harness import Harness, check_record, make_config, soak
from companion.testing.memory_link import MemoryLink
from companion.testing.site import SYS
from companion.vehicle import StateSample

pytestmark = pytest.mark.timeout(120)

VEHICLE = FakeAutopilot.on_wire()
BASE: list[bytes] = wire_frames.corpus(Codec(SYS, 1))


def _valid(*steps: int, heartbeat: bool = True) -> list[bytes]:
    """The vehicle's heartbeat and its steps at ``steps`` (ms), as frames."""
    if heartbeat:
        VEHICLE.heartbeat()
    for t_ms in steps:
        VEHICLE.step(t_ms)
    return VEHICLE.take()
#: What the codec may say about a frame it refuses (documented in Codec's docstring).
CODEC_REASONS = {"bad_prefix", "truncated", "bad_incompat_flags", "unknown_id", "bad_crc",
                 "bad_payload", "unsigned", "bad_signature", "replay"}


def fast(n: int) -> settings:
    """Modest example counts, no deadline (decisions run an optimiser): CI-bounded."""
    return settings(max_examples=n, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


mutated = st.builds(
    lambda i, kind, seed: wire_frames.mutate(BASE[i], kind, random.Random(seed)),
    st.integers(0, len(BASE) - 1), st.sampled_from(sorted(wire_frames.MUTATIONS)),
    st.integers(0, 2**32))
events = st.one_of(
    st.binary(max_size=400),
    mutated,
    st.builds(lambda seed, t: wire_frames.random_frames(random.Random(seed), BASE, flood_max=300,
                                               t_ms=t),
              st.integers(0, 2**32), st.sampled_from((0, 1000, 2000, 60_000))),
)


def _datagrams(items: list[object]) -> list[bytes]:
    out: list[bytes] = []
    for item in items:
        out.extend(item if isinstance(item, list) else [item])  # type: ignore[list-item]
    return out


# -- the codec alone ----------------------------------------------------------------


@fast(300)
@given(data=st.one_of(st.binary(max_size=700), mutated,
                      st.lists(mutated, min_size=2, max_size=5).map(b"".join)))
def test_codec_never_raises_and_names_every_rejection(data: bytes) -> None:
    for signing in (None, SigningConfig(bytes(range(32)), require=True)):
        codec = Codec(1, 191, signing)
        msgs = codec.decode(data)
        stream = codec.feed(data[: len(data) // 2]) + codec.feed(data[len(data) // 2:])
        names = codec.message_names()
        assert all(m.name in names for m in (*msgs, *stream))
        assert set(codec.stats.rejected) <= CODEC_REASONS
        if signing is not None:
            assert all(m.signed for m in (*msgs, *stream))  # nothing unsigned gets through
        if not data:
            assert not msgs and not codec.stats.rejected


@fast(150)
@given(frame=mutated)
def test_every_datagram_is_accepted_or_counted(frame: bytes) -> None:
    codec = Codec(1, 191)
    msgs = codec.decode(frame)
    assert msgs or sum(codec.stats.rejected.values()) >= 1 or frame == b""


# -- the companion's message handling -------------------------------------------------


def _decide(h: object) -> None:
    """One decision cycle on the newest accepted state (or a valid one)."""
    service = h.service  # type: ignore[attr-defined]
    latest = service.vehicle.history.latest
    sample = latest or StateSample(1000, VEHICLE.uav_at(1000), 120.0)
    asyncio.run(service.loop.cycle_async(sample))


@fast(60)
@given(before=st.lists(events, max_size=6), after=st.lists(events, max_size=6),
       origin_known=st.booleans())
def test_vehicle_view_survives_fuzzed_traffic(before: list[object], after: list[object],
                                              origin_known: bool) -> None:
    overrides = {} if origin_known else {"origin": None, "mavlink.home_wait_s": 0.0}
    h = Harness(make_config(**overrides))
    valid = _valid(0, 1000)
    for datagram in (*_datagrams(before), *valid, *_datagrams(after)):
        h.dispatch_datagram(datagram)  # must not raise
    _decide(h)
    check_record(h.service, h.violations)
    assert h.violations == []
    assert h.service.stats.faults == 0, "accepted input made the policy fail"
    assert h.service.stats.rejected["radar_filter_error"] == 0, "accepted input broke the filter"
    rejected = h.service.stats.rejected
    assert all(isinstance(k, str) and k and n > 0 for k, n in rejected.items())
    assert len(rejected) <= 257


@fast(40)
@given(seed=st.integers(0, 2**32), n=st.integers(1, 40))
def test_edge_values_in_every_handled_message(seed: int, n: int) -> None:
    """Well-formed frames (valid CRC) of every handled message with edge field values,
    dated at the decision instant, from the vehicle: counted or used, never fatal."""
    rng = random.Random(seed)
    h = Harness()
    codec = Codec(SYS, 1)
    for datagram in _valid(0):
        h.dispatch_datagram(datagram)
    for _ in range(n):
        name = rng.choice(wire_frames.HANDLED)
        comp, fields = wire_frames.templates()[name]
        edited = wire_frames.edge_fields(name, wire_frames.timed(name, fields, 1000), rng,
                                         rng.randint(1, 3))
        try:
            frame = codec.encode(name, edited, component_id=comp)
        except Exception:  # a value the packer refuses (pymavlink's own checks)
            continue
        h.dispatch_datagram(frame)
    for datagram in _valid(1000, heartbeat=False):
        h.dispatch_datagram(datagram)
    _decide(h)
    check_record(h.service, h.violations)
    assert h.violations == []
    assert h.service.stats.faults == 0
    assert h.service.stats.rejected["radar_filter_error"] == 0


# -- the running service ----------------------------------------------------------------


@pytest.mark.parametrize(("seed", "signing"), [(11, False), (12, False), (13, True)])
def test_running_service_soak_short(seed: int, signing: bool) -> None:
    """A few seconds of the soak: the service never dies, never commands outside the
    limits, and obeys the real vehicle again as soon as the garbage stops."""
    result = asyncio.run(soak(3.0, seed, signing=signing, flood_max=1000))
    assert result.crashed is None
    assert result.violations == []
    assert result.live
    assert result.decisions > 0 and result.commands > 0
    assert result.max_abs_bank_deg <= 35.0 + 1e-4
    assert set(result.link_rejected) <= CODEC_REASONS | {"overflow"}
    if signing:
        assert result.link_rejected["unsigned"] > 0
    assert math.isfinite(result.speed_range[0])


# -- the sim autopilot's side ---------------------------------------------------------------

SIM_INPUTS = ("SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_INT", "SET_MODE",
              "REQUEST_DATA_STREAM", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
              "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_COUNT",
              "MISSION_CLEAR_ALL", "STATUSTEXT", "NAMED_VALUE_FLOAT", "FOLLOW_TARGET",
              "HEARTBEAT")

SIM_COMMANDS = (mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MAV_CMD_REQUEST_MESSAGE, 510,
                mc.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mc.MAV_CMD_GET_HOME_POSITION,
                mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_CMD_DO_SET_MODE,
                mc.MAV_CMD_COMPONENT_ARM_DISARM, mc.MAV_CMD_DO_CHANGE_SPEED)


@fast(60)
@given(seed=st.integers(0, 2**32), n=st.integers(1, 30))
def test_sim_autopilot_survives_fuzzed_commands(seed: int, n: int) -> None:
    """Well-formed frames with edge values in every field (targeted at the sim or not)
    through the sim's receive path: nothing raises, the bank stays within the roll limit."""
    from sim_autopilot.runs.runner import RunOptions, SimRunner
    from sim_autopilot.world.scenario import load_scenario

    rng = random.Random(seed)
    scenario = load_scenario("reference").model_copy(update={"duration_s": 5.0})
    link = MemoryLink(Codec(1, 1))
    runner = SimRunner(scenario, 0, link, RunOptions(fence=True))
    codec = Codec(1, 191)
    t = 0.0
    for _ in range(n):
        name = rng.choice(SIM_INPUTS)
        payload = wire_frames.structured_payload(name, rng)
        fields = wire_frames.field_names(name)
        if rng.random() < 0.7:  # aim it at the sim (target_system 1, component 1)
            for f in ("target_system", "target_component"):
                if f in fields:
                    payload = wire_frames.set_field(name, payload, f, 1)
        if "command" in fields and rng.random() < 0.8:  # one the sim knows
            payload = wire_frames.set_field(name, payload, "command", rng.choice(SIM_COMMANDS))
        if name == "SET_ATTITUDE_TARGET" and rng.random() < 0.5:
            payload = wire_frames.set_field(name, payload, "type_mask", 0xC6)
        frame = wire_frames.build_frame(wire_frames.message_id(name), payload, sysid=1, compid=191)
        for msg in codec.decode(frame):
            if msg.name == "SET_ATTITUDE_TARGET":
                runner._on_attitude_target(msg)
            else:
                runner.endpoint.handle(msg)
                runner.reports.observe(msg)
        t = round(t + 0.1, 9)
        runner._advance_to(t)
        runner.endpoint.poll_streams()
    assert runner.modes.max_abs_bank <= runner.modes.limits.roll_limit + 1e-9
    assert all(math.isfinite(v) for v in (runner.world.uav.north, runner.world.uav.east))
