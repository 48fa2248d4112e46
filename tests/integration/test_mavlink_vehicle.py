"""The vehicle side of MAVLink, commanded over real UDP sockets on loopback by a pymavlink
encoder (in-process, kinematic world: quick), and the wire format of the fast path against
pymavlink itself."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from mav_client import Client
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import PAIR

from planners.records import Setpoint
from sitl_bridge.link import DirectLink, check_link, make_link
from sitl_bridge.mavlink import fast
from sitl_bridge.mavlink.codec import TLOG_EPOCH_S, parse_datagram, split_frames
from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.world.base import VehicleInit, check_backend
from sitl_bridge.world.world import World

pytestmark = [pytest.mark.network]


@pytest.fixture
def served():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    server = VehicleServer(world)
    yield world, server
    server.close()


@pytest.mark.slow
def test_guided_commands_are_acknowledged_and_range_checked(served):
    world, server = served
    c = Client(server, 1)
    sysm = server.systems[1]
    assert c.command(43002, 0, 200.0, 20.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert sysm.heading_deg == 200.0
    before = sysm.state()
    for bad in ((0, 400.0, 20.0), (0, math.nan, 20.0), (0, 360.0, 0.0), (0, -10.0, 0.0),
                (2, 100.0, 0.0), (0, 100.0, -1.0), (0, math.inf, 0.0)):  # fmt: skip
        assert c.command(43002, *bad)[0] == mavlink.MAV_RESULT_DENIED, bad
        assert sysm.state() == before
    assert c.command(43000, 0, 130.0, as_int=False)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert sysm.speed_mps == 130.0
    assert c.command(43000, 0, 300.0)[0] == mavlink.MAV_RESULT_DENIED
    assert c.command(43000, 0, math.nan)[0] == mavlink.MAV_RESULT_DENIED
    assert c.command(178, 0, 125.0, -1)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert sysm.speed_mps == 125.0
    assert c.command(178, 0, -1.0)[0] == mavlink.MAV_RESULT_ACCEPTED  # -1: no change
    assert sysm.speed_mps == 125.0
    assert c.command(43001, 0, 0, 0, 0, 0, 0, 1200.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert sysm.altitude_m == 1200.0
    assert c.command(43001, 0, 0, 0, 0, 0, 0, 1e9)[0] == mavlink.MAV_RESULT_DENIED
    assert c.command(31337)[0] == mavlink.MAV_RESULT_UNSUPPORTED
    assert sysm.state()[1:4] == (200.0, 125.0, 1200.0)
    # the commanded setpoint reaches the aircraft
    world.advance(5.0)
    assert abs(world.truth()[0].course_deg - 90.0) > 40.0


def test_commands_for_another_system_are_ignored(served):
    _, server = served
    c = Client(server, 1)
    before = server.systems[1].state()
    result, _ = c.command(43002, 0, 10.0, 0.0, target=2)  # sent to vehicle 1's endpoint
    assert result is None and server.systems[1].state() == before
    assert server.systems[2].heading_deg == 90.0
    assert server.systems[1].stats.ignored == 1


@pytest.mark.slow
def test_modes_parameters_missions_and_requests(served):
    world, server = served
    c = Client(server, 2)
    sysm = server.systems[2]
    assert c.command(176, 1, 12, target=2)[0] == mavlink.MAV_RESULT_ACCEPTED  # LOITER
    assert sysm.mode == 12 and world.circling(2)
    assert c.command(43002, 0, 10.0, 0.0, target=2)[0] == mavlink.MAV_RESULT_FAILED
    assert c.command(176, 1, 99, target=2)[0] == mavlink.MAV_RESULT_DENIED
    c._rx = server.stats()["datagrams_received"]
    replies = c.exchange(c.mav.set_mode_encode(2, 1, 15))  # SET_MODE back to GUIDED
    assert any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in replies)
    assert sysm.mode == 15 and not world.circling(2)
    c._rx = server.stats()["datagrams_received"]
    params = c.exchange(c.mav.param_request_list_encode(2, 1))
    names = {m.param_id: m.param_value for m in params if m.get_type() == "PARAM_VALUE"}
    assert names["AIRSPEED_MIN"] == 121.0 and names["AIRSPEED_MAX"] == 148.0
    assert names["SYSID_THISMAV"] == 2.0 and len(names) == params[0].param_count
    c._rx = server.stats()["datagrams_received"]
    (count,) = [m for m in c.exchange(c.mav.mission_request_list_encode(2, 1))
                if m.get_type() == "MISSION_COUNT"]  # fmt: skip
    assert count.count == 0 and count.target_system == 255
    result, replies = c.command(512, 242, target=2)  # REQUEST_MESSAGE HOME_POSITION
    assert result == 0 and any(m.get_type() == "HOME_POSITION" for m in replies)
    result, replies = c.command(520, 1, target=2)
    assert result == 0 and any(m.get_type() == "AUTOPILOT_VERSION" for m in replies)
    assert c.command(511, 33, 200_000, target=2)[0] == 0  # GLOBAL_POSITION_INT at 5 Hz
    assert sysm.intervals[33] == pytest.approx(0.2)
    assert c.command(511, 33, 1, target=2)[0] == mavlink.MAV_RESULT_DENIED
    assert c.command(400, 0, target=2)[0] == mavlink.MAV_RESULT_DENIED  # no disarm in flight


def test_telemetry_rates_follow_simulated_time(served):
    world, server = served
    c = Client(server, 1)
    c._rx = server.stats()["datagrams_received"]
    c.exchange(c.mav.heartbeat_encode(6, 8, 0, 0, 4))  # become a peer
    counts: dict[str, int] = {}
    for _ in range(200):  # 10 s of simulated time
        server.publish()
        world.advance(0.05)
    for m in c.read():
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["GLOBAL_POSITION_INT"] == counts["ATTITUDE"] == counts["VFR_HUD"] == 100
    assert counts["SYS_STATUS"] == counts["GPS_RAW_INT"] == 20
    assert counts["HEARTBEAT"] == 10 and counts["HOME_POSITION"] == 1


def test_ten_thousand_hostile_datagrams_change_nothing(served):
    _, server = served
    rng = np.random.default_rng(7)
    c = Client(server, 1)
    good = [
        c.mav.command_int_encode(1, 1, 3, 43002, 0, 0, 0, 123.0, 0, 0, 0, 0, 0).pack(c.mav),
        c.mav.command_long_encode(1, 1, 176, 0, 1, 12, 0, 0, 0, 0, 0).pack(c.mav),
        c.mav.set_mode_encode(1, 1, 11).pack(c.mav),
        c.mav.param_request_list_encode(1, 1).pack(c.mav),
    ]
    before = {v: s.state() for v, s in server.systems.items()}
    sent = 0
    for k in range(10_000):
        kind = k % 3
        if kind == 0:  # random bytes, some starting like a frame
            data = rng.bytes(int(rng.integers(1, 300)))
            if k % 2:
                data = b"\xfd" + data
        else:
            base = bytearray(good[k % len(good)])
            if kind == 1:  # truncated
                base = base[: int(rng.integers(1, len(base)))]
            else:  # bit-flipped (1-3 distinct bits)
                for bit in rng.choice(8 * len(base), size=int(rng.integers(1, 4)), replace=False):
                    base[bit // 8] ^= 1 << (bit % 8)
            data = bytes(base)
        c.sock.sendto(data, c.to)
        sent += 1
        if k % 200 == 0:
            server.poll()
    deadline = time.monotonic() + 5
    while (
        server.endpoints[1].rx.get(c.sock.getsockname(), 0) < sent and time.monotonic() < deadline
    ):
        server.poll()
    assert server.endpoints[1].rx[c.sock.getsockname()] == sent
    assert {v: s.state() for v, s in server.systems.items()} == before
    assert server.bad_datagrams > 9_000
    # and it still answers
    assert c.command(43002, 0, 45.0, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED


def test_fast_path_matches_pymavlink_both_ways():
    mav = mavlink.MAVLink(None, 7, 1)
    cases = {
        0: (1, 3, 137, 15, 4, 3),
        33: (1234, -339500000, 1511800000, 1000000, 999000, -123, 456, 7, 35999),
        30: (1234, 0.1, -0.2, 3.0, 0.01, -0.02, 0.03),
        74: (135.5, 134.0, 270, 55, 1000.0, -0.5),
        1: (0x2F, 0x2F, 0x2F, 100, 12600, -1, 99, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        24: (5_000_000, 3, -339500000, 1511800000, 1000, 80, 120, 13500, 9000, 14, 0, 0, 0, 0,
             0, 0),
        77: (43002, 2, 0, 0, 255, 190),
    }  # fmt: skip
    for msgid, values in cases.items():
        frame = fast.pack(mav, msgid, *values)
        (msg,), bad = parse_datagram(frame)
        assert bad == 0 and msg.get_msgId() == msgid and msg.get_srcSystem() == 7
        cls = mavlink.mavlink_map[msgid]
        for name, v in zip(cls.fieldnames, values, strict=True):
            assert getattr(msg, name) == pytest.approx(v, rel=1e-6), (msgid, name)
        ref = cls(*values).pack(mav)  # pymavlink's own frame decodes the same
        mid, sysid, compid, fields = fast.decode(ref)
        assert (mid, sysid, compid) == (msgid, 7, 1)
        idx = fast.field_index(msgid)
        for name, v in zip(cls.fieldnames, values, strict=True):
            assert fields[idx[name]] == pytest.approx(v, rel=1e-6)
        corrupt = bytearray(ref)
        corrupt[-3] ^= 0x10
        assert fast.decode(bytes(corrupt)) is None
    with pytest.raises(ValueError):
        fast.pack(mav, 33, 1, 2)  # wrong number of fields


def test_tlog_frames_and_stamps(tmp_path):
    from pymavlink import mavutil

    from sitl_bridge.mavlink.codec import TlogWriter

    mav = mavlink.MAVLink(None, 3, 1)
    a = mav.heartbeat_encode(1, 3, 137, 15, 4).pack(mav)
    b = fast.pack(mav, 74, 130.0, 130.0, 90, 50, 1000.0, 0.0)
    assert split_frames(a + b) == [a, b]
    w = TlogWriter(tmp_path / "x.tlog")
    w.write(1.5, a + b)
    w.write(2.25, a)
    assert not (tmp_path / "x.tlog").exists()  # complete or absent
    w.close()
    log = mavutil.mavlink_connection(str(tmp_path / "x.tlog"))
    got = []
    while (m := log.recv_match()) is not None:
        got.append((m.get_type(), m._timestamp - TLOG_EPOCH_S))
    assert got == [("HEARTBEAT", 1.5), ("VFR_HUD", 1.5), ("HEARTBEAT", 2.25)]


def test_every_backend_passes_the_conformance_check():
    from planners.model import TYPE1
    from sitl_bridge.world.jsbsim_backend import JSBSimBackend
    from sitl_bridge.world.kinematic import KinematicBackend

    vehicles = [
        VehicleInit(1, TYPE1, 0, 0, 90, 135, 1000),
        VehicleInit(2, TYPE1, 900, 0, 0, 130, 1150),
    ]
    for backend in (KinematicBackend(), JSBSimBackend()):
        check_backend(backend, vehicles)


@pytest.mark.parametrize("latency_s", [0.0, 0.1])
@pytest.mark.parametrize("backend", ["kinematic", "jsbsim"])
def test_every_link_passes_the_conformance_check(backend, latency_s):
    # latency wraps either link: the direct link's own, the MAVLink link's impairment delay
    delayed = {"impair": f"delay={latency_s}"} if latency_s else {}
    for name, opts in (("direct", {"latency_s": latency_s}), ("mavlink", delayed)):
        world = World(parse_scenario(PAIR, "pair"), backend)
        link = make_link(name, world, **opts)
        try:
            check_link(link, world, latency_s=latency_s)
        finally:
            link.close()


def test_the_conformance_check_catches_a_link_that_breaks_its_rules():
    from dataclasses import replace

    sc = parse_scenario(PAIR, "pair")
    world = World(sc, "kinematic")
    wide = {v.vehicle: replace(v.vtype, v_max_mps=1000.0) for v in world.starts}
    with pytest.raises(AssertionError, match="not clamped"):  # setpoints beyond the envelope
        check_link(DirectLink(world, envelope=wide), world)
    world = World(sc, "kinematic")
    with pytest.raises(AssertionError, match="arrived at"):  # later than it says
        check_link(DirectLink(world, latency_s=0.2), world, latency_s=0.05)


def test_only_allowed_systems_command_the_vehicles():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    server = VehicleServer(world, allow_sysids=(255, 42))
    try:
        stranger = Client(server, 1, sysid=77)
        before = server.systems[1].state()
        result, replies = stranger.command(43002, 0, 10.0, 0.0)
        assert result is None and server.systems[1].state() == before
        warn = [m for m in replies if m.get_type() == "STATUSTEXT"]
        assert warn and "sysid 77" in warn[0].text
        assert server.systems[1].stats.rejected == 1
        stranger.command(176, 1, 12)  # a mode change is a command too
        assert server.systems[1].mode == 15 and server.systems[1].stats.rejected == 2
        c = stranger.mav  # reading is anyone's: parameters answer
        stranger._rx = server.stats()["datagrams_received"]
        params = stranger.exchange(c.param_request_list_encode(1, 1))
        assert any(m.get_type() == "PARAM_VALUE" for m in params)
        friend = Client(server, 1, sysid=42)
        assert friend.command(43002, 0, 10.0, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        assert server.systems[1].heading_deg == 10.0
        assert server.stats()["rejected"] == 2
    finally:
        server.close()


@pytest.mark.slow
def test_a_flood_of_commands_neither_stops_telemetry_nor_grows_memory(served):
    """10,000 commands in one second of simulated time at one vehicle (valid, NaN, infinite and
    out of range, from 50 source ports): every bad one DENIED, telemetry keeps its rate, and
    the vehicle side's memory does not grow with the flood."""
    import tracemalloc

    world, server = served
    listener = Client(server, 1)
    listener._rx = server.stats()["datagrams_received"]
    listener.exchange(listener.mav.heartbeat_encode(6, 8, 0, 0, 4))  # a peer that listens
    floods = [Client(server, 1) for _ in range(50)]
    values = [123.0, math.nan, math.inf, -math.inf, 400.0, -5.0]
    frames = [
        floods[0]
        .mav.command_int_encode(1, 1, 3, 43002, 0, 0, 0, v, 0, 0, 0, 0, 0)
        .pack(floods[0].mav)
        for v in values
    ]
    denied0 = server.systems[1].stats.denied

    def flood_second(k0: int) -> None:
        listener.send(listener.mav.heartbeat_encode(6, 8, 0, 0, 4))  # a GCS's 1 Hz heartbeat
        for step in range(20):  # 20 steps of 0.05 s, 500 commands each
            for k in range(500):
                c = floods[(k0 + step * 500 + k) % len(floods)]
                c.sock.sendto(frames[k % len(frames)], c.to)
            server.poll()
            server.publish()
            world.advance(0.05)

    flood_second(0)  # warm: peers, caches
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    listener.read()
    flood_second(10_000)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert grown < 200_000, grown  # bytes: nothing kept per command
    got = [m for m in listener.read() if m.get_type() == "GLOBAL_POSITION_INT"]
    assert len(got) >= 9  # 10 Hz of simulated time, through the flood (commands do not make
    # their senders peers: only heartbeats do, and allowed systems' peers are kept first)
    st = server.systems[1].stats
    good = 2 * 20 * sum(1 for k in range(500) if k % len(frames) == 0)  # the valid 123.0s
    assert st.accepted == good and st.denied - denied0 == 20_000 - good  # every bad one
    assert server.systems[1].heading_deg == 123.0


def test_a_link_outage_is_the_worlds_fault_on_the_direct_link_too():
    world = World(parse_scenario(PAIR, "pair"), "kinematic", outages={1: (0.5, 1.0)})
    link = make_link("direct", world)
    dt = 0.05
    seen = {}
    cut_steps = 0
    for _ in range(30):
        t = world.time_s
        link.to_planner()
        seen[round(t, 2)] = {tm.vehicle: tm for tm in link.telemetry(t)}
        if t < 0.5:
            last_heard = seen[round(t, 2)][1]
        before = world.commanded(1)
        link.send([Setpoint(1, 10.0 * t % 360.0, 130.0, 1000.0)], t)
        link.to_world()
        if 0.5 <= t < 1.0:  # the cut vehicle hears nothing
            assert world.commanded(1) == before
            cut_steps += 1
        else:
            assert world.commanded(1).heading_deg == pytest.approx(10.0 * t % 360.0)
        world.advance(dt)
    cut = seen[0.75][1]
    assert not cut.active and cut == replace(last_heard, active=False)  # its last, inactive
    assert seen[0.75][2].active  # the other flies on, heard
    assert seen[1.05][1].active and seen[1.05][1].x_m != cut.x_m  # back, where it really is
    assert world.truth()[0].active and not world.faults  # the aircraft flew on
    assert cut_steps >= 9 and link.stats()["setpoints_cut"] == cut_steps


@pytest.mark.jsbsim
def test_the_link_reads_no_airframe_file_the_backend_has_read(monkeypatch):
    # the link's construction asks the backend what each aircraft accepts; JSBSim's answer
    # comes from the identification file it read at reset (parsing it again cost ~0.11 s of
    # every mavlink run, three times the YAML)
    import sitl_bridge.world.jsbsim_backend as jb
    from sitl_bridge.mavlink.link import MavlinkLink

    reads: list[str] = []
    real = jb.load_identified
    monkeypatch.setattr(jb, "load_identified", lambda config: reads.append(config) or real(config))
    world = World(parse_scenario(PAIR, "pair"), "jsbsim")
    at_reset = len(reads)
    link = MavlinkLink(world)
    link.close()
    assert at_reset >= 1
    assert len(reads) == at_reset


def _steer_through(link, world, steps: int, dt: float = 0.05) -> dict[float, dict]:
    """A new heading for vehicle 1 every step; the link's stats after each step, by time (and
    under ``"cut"`` the steps at which the world had vehicle 1's link cut, under ``"sent_in_cut"``
    the commands sent at those steps)."""
    seen: dict = {"cut": 0, "sent_in_cut": 0}
    for _ in range(steps):
        t = world.time_s
        cut = world.link_cut(1, t)
        sent = link.stats()["setpoints_sent"]
        link.to_planner()
        link.telemetry(t)
        link.send([Setpoint(1, 10.0 * t % 360.0, 130.0, 1000.0)], t)
        link.to_world()
        seen[round(t, 2)] = link.stats()
        seen["cut"] += cut
        seen["sent_in_cut"] += cut * (seen[round(t, 2)]["setpoints_sent"] - sent)
        world.advance(dt)
    return seen


def test_the_mavlink_link_counts_what_an_outage_kept_from_the_aircraft():
    world = World(parse_scenario(PAIR, "pair"), "kinematic", outages={1: (0.5, 1.0)})
    link = make_link("mavlink", world)
    try:
        seen = _steer_through(link, world, 30)
    finally:
        link.close()
    st = seen[1.45]
    # vehicle 1's telemetry held back at every step of the cut (9 or 10 steps of 0.5-1.0 s, as
    # floating-point time falls); every command sent in them arrived (lockstep) and was
    # dropped, and none before or after
    assert seen["cut"] >= 9 and st["telemetry_cut"] == seen["cut"]
    assert seen["sent_in_cut"] >= seen["cut"] and st["setpoints_cut"] == seen["sent_in_cut"]
    assert seen[0.45]["setpoints_cut"] == 0
    assert st["setpoints_delivered"] + st["setpoints_cut"] == st["setpoints_sent"]


def test_the_mavlink_link_counts_the_commands_the_impairment_lost():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    link = make_link("mavlink", world, impair="loss=0.3")
    try:
        st = _steer_through(link, world, 40)[1.95]
    finally:
        link.close()
    # every command was handled or lost on its way (no delay, no duplicates; a datagram may
    # carry several commands, measured 11 in 9 lost datagrams)
    assert st["setpoints_lost"] > 0 and st["to_vehicles_lost"] > 0
    assert st["setpoints_delivered"] + st["setpoints_lost"] == st["setpoints_sent"]
    assert st["setpoints_cut"] == st["telemetry_cut"] == 0
