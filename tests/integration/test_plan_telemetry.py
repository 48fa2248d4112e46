"""What ``plan`` believes and what it says when it cannot start (issue 17): impossible telemetry
is dropped, counted and warned about once a vehicle; a sysid heard at two endpoints keeps the
first; discovery failures say what was heard, what was refused for signing, and what to do.
Real UDP on loopback: a real ``serve`` (in a thread) or a socket sending pymavlink's bytes."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import PAIR

from planners.model import TYPE1
from sitl_bridge import plan, serve
from sitl_bridge.frames import FlatEarth
from sitl_bridge.mavlink.ground import GroundStation
from sitl_bridge.mavlink.signing import Signing
from sitl_bridge.scenario import parse_scenario

KEY = bytes(range(1, 33))
OTHER = bytes(range(2, 34))
ORIGIN = FlatEarth(-33.95, 151.18)


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Sender:
    """A socket that speaks as vehicle ``sysid`` (compid 1) with pymavlink's encoder."""

    def __init__(self, sysid: int, to: tuple[str, int], signing: Signing | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, sysid, 1)
        self.to, self.signing = to, signing

    def send(self, msg) -> None:
        data = msg.pack(self.mav)
        self.sock.sendto(self.signing.sign(data) if self.signing else data, self.to)

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(1, 3, 217, 15, 4))

    def position(self, lat_deg: float, lon_deg: float, vn=0.0, ve=135.0) -> None:
        self.send(self.mav.global_position_int_encode(
            1000, round(lat_deg * 1e7), round(lon_deg * 1e7), 1_000_000, 1_000_000,
            round(vn * 100), round(ve * 100), 0, 9000))  # fmt: skip

    def airspeed(self, v: float) -> None:
        self.send(self.mav.vfr_hud_encode(v, v, 90, 50, 1000.0, 0.0))


def _ground(port: int) -> GroundStation:
    return GroundStation(ORIGIN, 0.0, {1: TYPE1, 2: TYPE1}, [f"udpin:127.0.0.1:{port}"],
                         max_distance_m=500_000.0)  # fmt: skip


def _pump(ground: GroundStation, until, now=1.0) -> None:
    deadline = time.monotonic() + 5.0  # hang guard
    while not until() and time.monotonic() < deadline:
        ground.poll(now)
        time.sleep(0.01)


def test_impossible_telemetry_is_dropped_counted_and_warned_once_a_vehicle():
    port = _port()
    ground = _ground(port)
    v1, v2 = _Sender(1, ("127.0.0.1", port)), _Sender(2, ("127.0.0.1", port))
    try:
        for v in (v1, v2):
            v.heartbeat()
        _pump(ground, lambda: len(ground.views) == 2)
        far_lat, _ = ORIGIN.to_latlon(0.0, 16_000_000.0)  # 16,000 km north
        v1.position(min(far_lat, 89.0), 151.18)
        v1.position(214.0, 151.18)  # not a latitude
        v1.airspeed(0.0)
        v2.position(-33.95, 151.18, vn=327.0, ve=327.0)  # 462 m/s: far beyond type1
        v2.airspeed(2000.0)
        _pump(ground, lambda: ground.stats.implausible >= 5)
        assert ground.stats.implausible == 5 and ground.stats.positions == 0
        assert ground.telemetry(1.0) == []  # nothing believed
        assert len(ground.notices) == 2  # one a vehicle
        assert "vehicle 1" in ground.notices[0] and "vehicle 2" in ground.notices[1]
        # a plausible position is believed
        v1.position(-33.95, 151.19)
        v1.airspeed(135.0)
        _pump(ground, lambda: ground.stats.positions == 1)
        (tm,) = ground.telemetry(1.0)
        assert tm.vehicle == 1 and tm.speed_mps == 135.0
        assert tm.x_m == pytest.approx(ORIGIN.to_xy(-33.95, 151.19)[0], abs=0.5)
    finally:
        ground.close()


def test_a_sysid_heard_at_two_endpoints_keeps_the_first_and_warns():
    port = _port()
    ground = _ground(port)
    first, second = _Sender(1, ("127.0.0.1", port)), _Sender(1, ("127.0.0.1", port))
    try:
        first.heartbeat()
        _pump(ground, lambda: 1 in ground.views)
        lat, lon = ORIGIN.to_latlon(1000.0, 0.0)
        far_lat, far_lon = ORIGIN.to_latlon(70_000.0, 0.0)  # 70 km away: another aircraft
        for _ in range(3):
            second.heartbeat()
            second.position(far_lat, far_lon)
        first.position(lat, lon)
        _pump(ground, lambda: ground.stats.positions >= 1 and ground.stats.other_endpoint >= 6)
        assert ground.stats.other_endpoint == 6 and ground.stats.positions == 1
        assert ground.views[1].address == first.sock.getsockname()
        (tm,) = ground.telemetry(1.0)
        assert tm.x_m == pytest.approx(1000.0, abs=0.5)
        assert len(ground.notices) == 1 and "also heard from" in ground.notices[0]
    finally:
        ground.close()


def _feeder(sender: _Sender, stop: threading.Event, positions: bool) -> threading.Thread:
    def loop():
        while not stop.is_set():
            sender.heartbeat()
            if positions:
                sender.position(-33.95, 151.18)
                sender.airspeed(135.0)
            time.sleep(0.05)

    t = threading.Thread(target=loop, daemon=True)
    t.start()
    return t


def _discovery_error(connect, signing_key=None, timeout_s=1.5) -> str:
    sc = parse_scenario(PAIR, "pair")
    with pytest.raises(plan.DiscoveryError) as e:
        plan.plan(sc, connect, "kinematic", discover_timeout_s=timeout_s, announce=lambda _: None,
                  signing_key=signing_key)  # fmt: skip
    return str(e.value)


@pytest.mark.slow
def test_heartbeats_without_positions_are_not_called_heard_vehicles():
    port = _port()
    stop = threading.Event()
    feeders = [_feeder(_Sender(v, ("127.0.0.1", port)), stop, positions=False) for v in (1, 2)]
    try:
        text = _discovery_error([f"udpin:127.0.0.1:{port}"])
    finally:
        stop.set()
        for f in feeders:
            f.join()
    assert "vehicles [1, 2] were not located" in text, text
    assert "heartbeats came from [1, 2] of [1, 2]" in text
    assert "positions (GLOBAL_POSITION_INT) from none" in text


@pytest.mark.slow
def test_a_signed_plan_against_unsigned_vehicles_says_it_refused_their_frames():
    port = _port()
    stop = threading.Event()
    feeders = [_feeder(_Sender(v, ("127.0.0.1", port)), stop, positions=True) for v in (1, 2)]
    try:
        text = _discovery_error([f"udpin:127.0.0.1:{port}"], signing_key=KEY)
    finally:
        stop.set()
        for f in feeders:
            f.join()
    assert "heard no vehicle of [1, 2]" in text and "unsigned frames" in text, text
    assert "the vehicles do not sign" in text


@pytest.mark.slow
def test_another_key_is_named_as_the_reason():
    port = _port()
    stop = threading.Event()
    senders = [_Sender(v, ("127.0.0.1", port), Signing(OTHER)) for v in (1, 2)]
    feeders = [_feeder(s, stop, positions=True) for s in senders]
    try:
        text = _discovery_error([f"udpin:127.0.0.1:{port}"], signing_key=KEY)
    finally:
        stop.set()
        for f in feeders:
            f.join()
    assert "signed with another key" in text and "same --signing-key" in text, text


@pytest.mark.slow
def test_an_unsigned_plan_against_a_signed_serve_says_what_to_do():
    sc = parse_scenario(PAIR, "pair")
    lines: list[str] = []
    stop = threading.Event()
    served = threading.Thread(
        target=serve.serve, daemon=True,
        kwargs=dict(scenario=sc, backend="kinematic", base_port=0, announce=lines.append,
                    stop=stop, signing_key=KEY),
    )  # fmt: skip
    served.start()
    try:
        deadline = time.monotonic() + 10.0
        while not any("serving" in line for line in lines) and time.monotonic() < deadline:
            time.sleep(0.05)
        urls = [line.split("connect with ")[1].rstrip(")") for line in lines if "connect" in line]
        assert len(urls) == 2
        text = _discovery_error(urls)
    finally:
        stop.set()
        served.join(timeout=10)
    assert "heard no vehicle of [1, 2]" in text and "nothing arrived" in text, text
    assert "give plan the same --signing-key" in text
