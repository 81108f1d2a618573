"""Faults the companion must survive, the whole loop as real processes on 127.0.0.1 with
the fault proxy between them (marked ``sitl``): autopilot link lost, radar silent,
companion SIGKILLed and restarted, autopilot clock restart, and the network faults of
the issue (30 % loss, duplicates, reordering, 200 ms jitter). Each is bounded in time.

The pieces a fault exercises are tested on their own too: the proxy in
``tests/unit/sim_autopilot/testing/test_faultproxy.py``, a udpin link re-locking onto a
restarted peer in ``tests/unit/mavlink/test_udp_relock.py``, the service under bad autopilot
timestamps and duplicated radar in ``tests/integration/test_service_faults.py``. What
each fault does, and the figures, are in ``docs/reliability.md``;
``python benchmarks/fault_matrix.py`` prints the table.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from companion.mavlink import constants as mc
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.testing.faultproxy import TO_CLIENT, TO_SERVER, Faults
from sim_autopilot.testing.network_median import network_acceptance
from sim_autopilot.testing.rig import (
    first,
    run_clock_restart,
    run_companion_kill,
    run_link_loss,
    run_radar_silence,
)

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(90)]
T = 1.0  # the decision period of the scenarios and the companion, s


async def test_link_lost_stops_commanding_then_statustext_and_resume(tmp_path: Path) -> None:
    out = await run_link_loss(tmp_path, at_s=15.0, blackout_s=8.0)
    rig, s = out.finished()
    start, end = out.checks["blackout"]
    clock = rig.sim_clock()
    x = rig.clock.speedup
    hbs = [t for t, _ in rig.messages(TO_CLIENT, mc.MSG_ID_HEARTBEAT)]
    last_hb = max(t for t in hbs if t < start)
    back = min(t for t in hbs if t >= end)
    # Declared lost one link timeout (3 s of autopilot time) after the last heartbeat,
    # plus one watchdog tick: from then on nothing is commanded, not even into the void.
    lost_by = last_hb + 3.0 / x + 0.2 + 0.15  # (+ scheduling slack on a loaded machine)
    sent = [(t, m) for mid in (mc.MSG_ID_SET_ATTITUDE_TARGET, mc.MSG_ID_COMMAND_INT)
            for t, m in rig.messages(TO_SERVER, mid, delivered=None)]
    assert [t for t, _ in sent if start <= t < lost_by], "commanding until the loss"
    assert not [t for t, _ in sent if lost_by <= t < back]
    texts = rig.statustexts(delivered=None)
    assert [t for t, txt in texts if txt == "IDLE: autopilot link lost" and start <= t < end]
    restored = [t for t, txt in rig.statustexts() if txt == "link restored"]
    assert len(restored) == 1 and restored[0] >= back
    # Commanding resumes at once: the next decision instant after the first heartbeat.
    first_att = first(rig.messages(TO_SERVER, mc.MSG_ID_SET_ATTITUDE_TARGET), after=back)
    assert first_att is not None
    assert first_att[1]["time_boot_ms"] * 1e-3 - clock(back) <= 2 * T
    # Meanwhile the autopilot dropped the forced roll and loitered; the run completed.
    assert s["guided_timeouts"] >= 1
    assert s["nofly_waypoints"] == 0
    assert s["sim_time_s"] == pytest.approx(rig.scenario.duration_s)


async def test_radar_silence_coasts_then_loiters_then_tracks_again(
        tmp_path: Path) -> None:
    out = await run_radar_silence(tmp_path, start_s=15.0, end_s=35.0, duration_s=45.0)
    rig, s = out.finished()
    # 30..34 s: the target lost, nothing commanded (the fallback loiter): the companion
    # says so (NAMED_VALUE_FLOAT no_cmd) and the lockstep sim counts those 5 decisions
    # as released, none as missed.
    assert s["decisions_released"] == 5 and s["decisions_missed"] == 0
    assert s["nofly_waypoints"] == 0
    # Defaults: tracker.stale_after_s = 5, tracker.lost_after_s = 15; the last
    # measurement before the silence is stamped 14 s.
    by_t = {round(d["time"]): d for d in rig.decisions(0)}
    for t in range(5, 15):
        assert by_t[t]["mode"] in ("TRACK", "AVOID")
    for t in range(20, 30):  # silent for more than 5 s: steering on the prediction
        assert by_t[t]["mode"] == "COAST" and by_t[t]["commanded"]
        assert by_t[t]["target"]["stale"]
    for t in range(30, 35):  # more than 15 s: the bank released, loitering (the fallback)
        d = by_t[t]
        assert d["mode"] == "IDLE" and not d["commanded"]
        assert "target lost: loitering" in d["notes"]
    assert by_t[35]["mode"] in ("TRACK", "AVOID")  # the first measurement back
    texts = [txt for _, txt in rig.statustexts()]
    i = texts.index("COAST: radar stale")
    j = texts.index("IDLE: target lost, loitering")
    assert i < j and texts[j + 1] in ("TRACK", "AVOID")
    # Nothing commanded while lost: no attitude target stamped 30..34 s.
    stamps = [m["time_boot_ms"] for _, m in rig.messages(TO_SERVER,
                                                         mc.MSG_ID_SET_ATTITUDE_TARGET)]
    assert not [t for t in stamps if 30_000 <= t < 35_000]


async def test_companion_sigkill_autopilot_loiters_restart_resumes(tmp_path: Path) -> None:
    out = await run_companion_kill(tmp_path, kill_at_s=15.0, dead_for_s=6.0,
                                      duration_s=60.0)
    rig, s = out.finished()
    clock = rig.sim_clock()
    t_kill = out.checks["t_kill"]
    # The autopilot: the forced roll dropped 3 s after the last setpoint, then ArduPlane's
    # own navigation (update_loiter) towards the guided waypoint, the companion's last
    # fallback point (DO_REPOSITION; else where GUIDED was entered), until the new
    # companion commands.
    last_old = max(t for t, _ in rig.messages(TO_SERVER, mc.MSG_ID_SET_ATTITUDE_TARGET, session=0))
    assert last_old <= t_kill + 0.1
    first_new = first(rig.messages(TO_SERVER, mc.MSG_ID_SET_ATTITUDE_TARGET, session=1))
    assert first_new is not None
    dropped_at, resumed_at = clock(last_old) + 3.0, clock(first_new[0])
    assert resumed_at - dropped_at > 3.0, "the test must see the loiter"
    frame = rig.scenario.origin.frame
    states = {m["time_boot_ms"]: m
              for _, m in rig.messages(TO_CLIENT, mc.MSG_ID_GLOBAL_POSITION_INT, delivered=None)}
    start = states[min(states)]
    points = [m for _, m in rig.messages(TO_SERVER, mc.MSG_ID_COMMAND_INT, session=0)
              if m["command"] == mc.MAV_CMD_DO_REPOSITION]
    wp = points[-1] if points else start
    wp_n, wp_e, _ = frame.to_ned(wp["lat" if wp is start else "x"] * 1e-7,
                                 wp["lon" if wp is start else "y"] * 1e-7)
    loiter = [(m["time_boot_ms"], math.degrees(m["roll"]))
              for _, m in rig.messages(TO_CLIENT, mc.MSG_ID_ATTITUDE, delivered=None)
              if dropped_at + 0.5 <= m["time_boot_ms"] * 1e-3 <= resumed_at - 0.5]
    assert len(loiter) > 10
    # The loiter circle: DO_REPOSITION's param3, else WP_LOITER_RAD (negative = anticlockwise).
    signed = points[-1]["param3"] if points and abs(points[-1]["param3"]) > 1.0 else \
        autopilot_params(rig.scenario.autopilot_overrides()).value("WP_LOITER_RAD")
    radius, sense = abs(signed), math.copysign(1.0, signed)
    turning_back = 0
    min_dist: float | None = None
    for t_ms, roll in loiter:
        m = states.get(t_ms) or states[min(states, key=lambda k: abs(k - t_ms))]
        n, e, _ = frame.to_ned(m["lat"] * 1e-7, m["lon"] * 1e-7)
        error = math.remainder(math.atan2(wp_e - e, wp_n - n) - math.atan2(m["vy"], m["vx"]),
                               2 * math.pi)
        assert abs(roll) <= 35.0 + 0.5  # ROLL_LIMIT_DEG of the scenario
        # update_loiter(): far from its circle ArduPlane heads for the point, turning
        # towards it (with the point almost astern either sense is right, as in
        # AP_L1_Control's indecision guard). Within two radii the loiter direction rules:
        # clockwise is a right bank, and it never strays far.
        dist = math.hypot(wp_n - n, wp_e - e)
        if dist > 3.0 * radius and math.radians(45) < abs(error) < math.radians(150):
            assert math.copysign(1.0, roll) == math.copysign(1.0, error), (t_ms, roll, error)
            turning_back += 1
        elif dist < 2.0 * radius:
            assert sense * roll > -2.0, (t_ms, roll, dist)
            turning_back += 1
        if min_dist is not None:
            assert dist < max(2.5 * radius, min_dist + 1.5 * radius), (t_ms, dist)
        min_dist = dist if min_dist is None else min(min_dist, dist)
    assert turning_back > 0
    assert s["guided_timeouts"] >= 1
    # The sim re-locked onto the restarted companion (a new source port) once the old
    # one had been silent for 3 s; the new one commands, and tracks, within two
    # decision periods of its first heartbeat exchange.
    assert "re-locked onto" in (tmp_path / "sim.log").read_text()
    hb = first(rig.messages(TO_CLIENT, mc.MSG_ID_HEARTBEAT, session=1))
    assert hb is not None
    exchange = clock(hb[0])
    assert first_new[1]["time_boot_ms"] * 1e-3 - exchange <= 2 * T
    tracking = first([(t, txt) for t, txt in rig.statustexts(session=1)],
                        lambda txt: txt in ("TRACK", "AVOID"))
    assert tracking is not None and clock(tracking[0]) - exchange <= 2 * T
    assert rig.decisions(1) and rig.decisions(1)[0]["commanded"]
    assert s["nofly_waypoints"] == 0


async def test_autopilot_clock_restart_resets_the_track_and_flies_on(tmp_path: Path) -> None:
    out = await run_clock_restart(tmp_path, at_s=20.0, duration_s=45.0)
    rig, s = out.finished()
    texts = [txt for _, txt in rig.statustexts()]
    assert texts.count("FAULT autopilot clock restarted: track reset") == 1
    times = [d["time"] for d in rig.decisions(0)]
    back = [i for i in range(1, len(times)) if times[i] < times[i - 1]]
    assert len(back) == 1  # one restart, then the new clock's instants
    before, after = times[: back[0]], times[back[0]:]
    assert before[-1] == pytest.approx(19.0) and after[0] < 3.0
    assert all(b - a == pytest.approx(T) for a, b in itertools.pairwise(after))
    # Two positions confirm the restart (one late packet never resets the track): in
    # lockstep each costs a decision; nothing else is lost, and the estimates stamped
    # on the new clock score against the truth (mapped back by the proxy).
    assert s["decisions_missed"] <= 3
    assert s["nofly_waypoints"] == 0
    assert s["mean_distance_error_m"] is not None and s["mean_distance_error_m"] < 5.0
    new = rig.decisions(0)[back[0]]
    assert new["target"] is not None and new["mode"] in ("TRACK", "AVOID")


#: The network faults' acceptance is a statistic (sim_autopilot/testing/network_median.py):
#: one fault run ranged 1.15-2.14x the median clean run's error, and the clean run's own
#: error 0.50-0.66 m (docs/reliability.md: a radar report lost during acquisition, or a
#: lost second near the obstacle, costs metres), so the median error of twelve seeded
#: fault runs is held to the issue's 2x of the median of four clean runs, three rigs at
#: a time (each batch mixing both, so every run sees the same load).
NETWORK_SEEDS = tuple(range(1, 13))
CLEAN_RUNS = 4
#: The network faults of the issue: 30 % loss, duplicates, reordering, 200 ms jitter.
NETWORK = Faults(loss=0.30, duplicate=0.10, reorder=0.10, jitter_s=0.200)
#: The issue's target: the median error with network faults at most twice the clean one.
NETWORK_TARGET = 2.0


@pytest.mark.timeout(420)
async def test_network_faults_no_nofly_and_median_error_at_most_twice_clean(
        tmp_path: Path) -> None:
    acc = await network_acceptance(tmp_path, NETWORK, NETWORK_SEEDS, clean_runs=CLEAN_RUNS)
    assert len(acc.clean) == CLEAN_RUNS and len(acc.faults) == len(NETWORK_SEEDS)
    for clean in acc.clean:
        c = clean.summary
        assert c is not None and c["nofly_waypoints"] == 0
    sim_time = acc.clean[0].summary["sim_time_s"]  # type: ignore[index]
    for faulty in acc.faults:
        f = faulty.summary
        assert f is not None and f["nofly_waypoints"] == 0
        instants = math.floor(faulty.rig.scenario.duration_s / T)  # type: ignore[union-attr]
        assert f["sim_time_s"] == pytest.approx(sim_time)
        assert f["decisions_applied"] >= 0.9 * instants
        lost = faulty.proxy[TO_CLIENT]["lost"] / faulty.proxy[TO_CLIENT]["received"]
        assert 0.25 < lost < 0.35  # the faults did happen
        assert faulty.proxy[TO_SERVER]["duplicated"] > 0
        assert faulty.proxy[TO_SERVER]["reordered"] > 0
    print("network faults:", acc.describe())
    assert acc.ratio <= NETWORK_TARGET, f"{acc.describe()} (target {NETWORK_TARGET:g}x)"
