"""Hostile traffic on real UDP (issue 17): every table a stranger can add to stays bounded, the
planner's and the allowed peers are kept, and a .tlog records only what was accepted."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time

import pytest
from mav_client import Client
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import PAIR

from sitl_bridge.mavlink.codec import MAX_ADDRESSES, TlogWriter, split_frames
from sitl_bridge.mavlink.signing import Signing
from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.world.world import World

KEY = bytes(range(1, 33))


def _world() -> World:
    return World(parse_scenario(PAIR, "pair"), "kinematic")


def _strangers(n: int):
    """``n`` sockets, each on its own loopback address 127.0.x.y (all of 127/8 is loopback)."""
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((f"127.0.{1 + i // 250}.{1 + i % 250}", 0))
        yield s


def _drain(server: VehicleServer, received: int) -> None:
    deadline = time.monotonic() + 10.0  # hang guard
    while server.stats()["datagrams_received"] < received and time.monotonic() < deadline:
        server.poll()
        server.publish()


def _heartbeat(sysid: int) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 190)
    return mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)


def test_tables_stay_bounded_under_many_source_addresses_and_the_planner_is_kept():
    server = VehicleServer(_world())
    try:
        planner = Client(server, 1)
        planner.send(planner.mav.heartbeat_encode(6, 8, 0, 0, 4))  # sysid 255: allowed
        _drain(server, 1)
        n = 1500
        hb = _heartbeat(7)  # a stranger's sysid
        received = 1
        for k, s in enumerate(_strangers(n)):
            s.sendto(hb if k % 2 else b"\x00", server.address(1))  # a heartbeat, or junk
            s.close()
            received += 1
            if k % 100 == 99:
                _drain(server, received)
        _drain(server, received)
        ep = server.endpoints[1]
        st = server.stats()
        assert st["datagrams_received"] == n + 1
        assert len(ep.rx) <= MAX_ADDRESSES and len(ep.tx) <= MAX_ADDRESSES
        assert len(ep.peers) <= ep.max_peers
        assert st["addresses_dropped"] >= n + 1 - MAX_ADDRESSES  # counted
        assert st["peers_dropped"] >= n // 2 - ep.max_peers
        me = planner.sock.getsockname()
        assert me in ep.rx and ep.peers.get(me) is True  # the allowed peer was never evicted
        assert sum(map(len, server._announced.values())) <= 2 * ep.max_peers
        # and the planner still commands
        planner.read()
        assert planner.command(43002, 0, 45.0, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    finally:
        server.close()


def test_with_signing_unsigned_strangers_add_nothing_that_stays():
    server = VehicleServer(_world(), signing=Signing(KEY))
    try:
        n = 800
        hb = _heartbeat(255)  # unsigned, even with the planner's sysid
        for k, s in enumerate(_strangers(n)):
            s.sendto(hb, server.address(1 + k % 2))
            s.close()
            if k % 100 == 99:
                _drain(server, k + 1)
        _drain(server, n)
        for ep in server.endpoints.values():
            assert len(ep.rx) <= MAX_ADDRESSES and not ep.peers
        assert not server.signing.streams
        assert server.stats()["signing_unsigned"] == n
    finally:
        server.close()


def test_the_tlog_records_only_accepted_frames(tmp_path):
    path = tmp_path / "serve.tlog"
    writer = TlogWriter(path)
    server = VehicleServer(_world(), tlog=writer)
    try:
        c = Client(server, 1)
        junk = bytes(60_000)
        for _ in range(50):
            c.sock.sendto(junk, c.to)
            c.sock.sendto(b"\xfd\x09" + junk[:30], c.to)  # looks like a frame, is not one
        _drain(server, 100)
        assert c.command(43002, 0, 45.0, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        st = server.stats()
        assert st["tlog_skipped_datagrams"] == 100
        assert st["tlog_skipped_bytes"] == 50 * (60_000 + 32)
    finally:
        server.close()
        writer.close()
    data = path.read_bytes()
    assert len(data) < 5_000  # the command, its ACK and some telemetry (about 1 KB), not 3 MB
    frames = []
    i = 0
    while i < len(data):  # 8-byte stamp, then one frame
        frame = split_frames(data[i + 8 :])[0]
        frames.append(frame)
        i += 8 + len(frame)
    ids = [f[7] | f[8] << 8 | f[9] << 16 for f in frames]
    assert mavlink.MAVLINK_MSG_ID_COMMAND_INT in ids and mavlink.MAVLINK_MSG_ID_COMMAND_ACK in ids


def test_with_signing_the_tlog_records_only_verified_fresh_frames(tmp_path):
    path = tmp_path / "serve.tlog"
    writer = TlogWriter(path)
    server = VehicleServer(_world(), tlog=writer, signing=Signing(KEY))
    try:
        c = Client(server, 1)
        unsigned = c.mav.command_int_encode(1, 1, 3, 43002, 0, 0, 0, 45.0, 0, 0, 0, 0, 0)
        unsigned = unsigned.pack(c.mav)
        tx = Signing(KEY)
        signed = tx.sign(unsigned)
        wrong = Signing(bytes(range(2, 34))).sign(unsigned)
        for data in [unsigned] * 20 + [wrong] * 20 + [signed] * 3:  # the signed one replayed
            c.sock.sendto(data, c.to)
        _drain(server, 43)
        st = server.stats()
        assert st["signing_unsigned"] == 20 and st["signing_bad_signature"] == 20
        assert st["signing_accepted"] == 1 and st["signing_replayed"] == 2
        assert st["tlog_skipped_datagrams"] == 42
    finally:
        server.close()
        writer.close()
    data = path.read_bytes()
    stamped_in = data.count(signed)
    assert stamped_in == 1  # once: the accepted frame, not its replays or the refused ones
    assert unsigned not in data.replace(signed, b"")


def test_signing_streams_stay_bounded_and_drops_are_counted():
    from sitl_bridge.mavlink.signing import MAX_STREAMS

    rx, tx = Signing(KEY), Signing(KEY)
    n = MAX_STREAMS + 1000
    for k in range(n):  # key holders on many links and sysids: each its own stream
        signed = (k // 250, 1 + k % 250, 190, tx._next_timestamp())  # as verify reads a frame
        assert rx.fresh(signed)
    assert len(rx.streams) == MAX_STREAMS
    assert rx.stats.streams_dropped == n - MAX_STREAMS


@pytest.mark.slow
def test_junk_cannot_fill_the_disk_through_serve_tlog(tmp_path):
    scen = tmp_path / "pair.yaml"
    scen.write_text(PAIR)
    tlog = tmp_path / "serve.tlog"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "serve", str(scen), "--backend", "kinematic",
         "--realtime", "2", "--max-time-s", "10", "--base-port", "0", "--gcs",
         "udpout:127.0.0.1:9", "--tlog", str(tlog)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = ""
        deadline = time.monotonic() + 60.0  # hang guard
        while "vehicle 1:" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        host, port = re.search(r"udpout:([\d.]+):(\d+)", line).groups()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(300):  # 19.5 MB of junk
                s.sendto(bytes(65_000), (host, int(port)))
                time.sleep(0.005)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    m = re.search(r"tlog: (\d+) datagrams arrived with junk or refused frames", out)
    # measured 227 of the 300: the rest overflowed the socket's buffer while serve parsed
    assert m and int(m.group(1)) >= 100, out
    size = tlog.stat().st_size
    print(f"tlog {size} bytes for 10 s of 2 vehicles' telemetry and 300 junk datagrams")
    assert size < 200_000  # telemetry only (measured 31.7 kB), not the 19.5 MB of junk
