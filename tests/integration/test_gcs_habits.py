"""What ground stations do on connect and on a click, over real UDP on loopback (in-process,
kinematic world): a go-to (MAVProxy's ``guided LAT LON ALT``, QGroundControl's Go-to) flies the
vehicle there in GUIDED as ArduPlane does, SYS_STATUS claims no geofence, and MAVLink FTP gets
a clean NAK at once instead of a timeout."""

from __future__ import annotations

import math

import pytest
from mav_client import Client
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import PAIR

from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.world.world import World

GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


@pytest.fixture
def served():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    server = VehicleServer(world)
    yield world, server
    server.close()


def _fly(world: World, seconds: float) -> None:
    for _ in range(round(seconds / 0.5)):  # the world steers its circles every step
        world.advance(0.5)


def _distance_m(world: World, vehicle: int, x: float, y: float) -> float:
    tr = world.truth_of(vehicle)
    return math.hypot(tr.x_m - x, tr.y_m - y)


@pytest.mark.slow
def test_a_go_to_flies_there_in_guided_and_circles_until_a_heading(served):
    world, server = served
    c = Client(server, 1)
    sysm = server.systems[1]
    lat, lon = server.frame.to_latlon(0.0, 8000.0)  # 8 km north of vehicle 1's start
    result, _ = c.command(192, -1, 1, 0, 0, round(lat * 1e7), round(lon * 1e7), 1100.0,
                          frame=GLOBAL_RELATIVE_ALT_INT)  # fmt: skip
    assert result == mavlink.MAV_RESULT_ACCEPTED
    assert world.taken(1) == "GUIDED" and sysm.mode == 15 and sysm.altitude_m == 1100.0
    _fly(world, 150.0)
    radius = world.scenario.planner.loiter_radius_m
    d = _distance_m(world, 1, 0.0, 8000.0)
    assert abs(d - radius) < 42.0  # on its circle round the point (measured 20.73 m, 2026-12-16)
    _fly(world, 20.0)
    assert abs(_distance_m(world, 1, 0.0, 8000.0) - radius) < 42.0  # stays there (measured 20.73)
    # a guided heading takes it back from the ground station
    assert c.command(43002, 0, 90.0, 20.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert world.taken(1) is None
    assert [k.mode for k in world.takeovers] == ["GUIDED"] and world.takeovers[0].until_s


def test_a_go_to_outside_guided_needs_the_change_mode_flag(served):
    world, server = served
    c = Client(server, 2)
    assert c.command(176, 1, 12, target=2)[0] == mavlink.MAV_RESULT_ACCEPTED  # LOITER
    lat, lon = server.frame.to_latlon(5000.0, 5000.0)
    # COMMAND_LONG: p5/p6 in degrees, p7 metres above home; no flag: FAILED, nothing changed
    result, _ = c.command(192, -1, 0, 0, 0, lat, lon, 1200.0, as_int=False, target=2)
    assert result == mavlink.MAV_RESULT_FAILED and server.systems[2].mode == 12
    result, _ = c.command(192, -1, 1, 0, 0, lat, lon, 1200.0, as_int=False, target=2)
    assert result == mavlink.MAV_RESULT_ACCEPTED and server.systems[2].mode == 15
    assert world.taken(2) == "GUIDED"
    before = server.systems[2].state()
    for bad in (
        (-1, 1, 0, 0, 200.0, lon, 1200.0),
        (-1, 1, 0, 0, lat, lon, 1e7),
        (-1, 1, 0, 0, lat + 20.0, lon, 1200.0),
        (-1, math.nan, 0, 0, lat, lon, 1200.0),
    ):
        assert c.command(192, *bad, as_int=False, target=2)[0] == mavlink.MAV_RESULT_DENIED, bad
    assert server.systems[2].state() == before


@pytest.mark.slow
def test_set_position_target_global_int_is_a_go_to(served):
    world, server = served
    c = Client(server, 1)
    lat, lon = server.frame.to_latlon(6000.0, -3000.0)
    ignore = 0b1111_1111_1000  # position only (velocity, acceleration, yaw ignored)
    c._rx = server.stats()["datagrams_received"]
    replies = c.exchange(c.mav.set_position_target_global_int_encode(
        0, 1, 1, GLOBAL_RELATIVE_ALT_INT, ignore, round(lat * 1e7), round(lon * 1e7), 1000.0,
        0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert not [m for m in replies if m.get_type() == "COMMAND_ACK"]  # ArduPlane answers none
    assert world.taken(1) == "GUIDED"
    _fly(world, 120.0)
    radius = world.scenario.planner.loiter_radius_m
    assert abs(_distance_m(world, 1, 6000.0, -3000.0) - radius) < 42.0  # measured 20.72 m


def test_sys_status_reports_only_the_sensors_the_vehicle_has(served):
    _, server = served
    c = Client(server, 1)
    result, replies = c.command(512, 1)  # REQUEST_MESSAGE SYS_STATUS
    (status,) = [m for m in replies if m.get_type() == "SYS_STATUS"]
    assert result == 0
    fence = mavlink.MAV_SYS_STATUS_GEOFENCE
    for field in ("onboard_control_sensors_present", "onboard_control_sensors_enabled"):
        assert not getattr(status, field) & fence, field
    # not failed (as ArduPilot reports a fence it has not): MAVProxy says no "fence breach"
    assert status.onboard_control_sensors_health & fence
    gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert status.onboard_control_sensors_present & gps


def _ftp(c: Client, seq: int, opcode: int, data: bytes = b"") -> list:
    head = bytes((seq & 0xFF, seq >> 8, 0, opcode, len(data), 0, 0, 0, 0, 0, 0, 0))
    payload = list((head + data).ljust(251, b"\0"))
    c._rx = c.server.stats()["datagrams_received"]
    replies = c.exchange(c.mav.file_transfer_protocol_encode(0, 1, 1, payload))
    return [bytes(m.payload) for m in replies if m.get_type() == "FILE_TRANSFER_PROTOCOL"]


def test_ftp_requests_get_a_clean_nak_at_once(served):
    _, server = served
    c = Client(server, 1)
    # OpenFileRO @PARAM/param.pck (what MAVProxy asks first): NAK, FailErrno, ENOENT
    (reply,) = _ftp(c, 7, 4, b"@PARAM/param.pck")
    seq, opcode, size, req = reply[0] | reply[1] << 8, reply[3], reply[4], reply[5]
    assert (seq, opcode, size, req) == (8, 129, 2, 4)
    assert tuple(reply[12:14]) == (2, 2)
    (reply,) = _ftp(c, 9, 1)  # TerminateSession: ACK
    assert reply[3] == 128 and reply[5] == 1
    (reply,) = _ftp(c, 11, 77)  # an opcode nobody knows: NAK UnknownCommand
    assert (reply[3], reply[4], reply[12]) == (129, 1, 7)
