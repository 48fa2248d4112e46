"""MAVLink 2 signing: the wire format against pymavlink both ways, replay protection, the key
file, vehicles that obey only signed commands (over real UDP), and whole runs signed on both
sides of the link."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from mav_client import Client
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import PAIR

from sitl_bridge.mavlink import fast
from sitl_bridge.mavlink.codec import new_mav, split_frames
from sitl_bridge.mavlink.signing import (
    NEW_STREAM_WINDOW,
    Signing,
    SigningKeyError,
    read_key,
    wall_timestamp,
)
from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.runner import run
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.world.world import World

pytestmark = [pytest.mark.network]

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def _heartbeat(sysid: int = 3) -> bytes:
    return fast.pack(new_mav(sysid, 1), mavlink.MAVLINK_MSG_ID_HEARTBEAT, 1, 3, 0, 15, 4, 3)


def _pymavlink_signer(key: bytes, sysid: int = 255, timestamp: int | None = None):
    mav = mavlink.MAVLink(None, sysid, 190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 1
    mav.signing.timestamp = wall_timestamp() if timestamp is None else timestamp
    return mav


def test_signed_frames_are_mavlinks_own_both_ways():
    ours = Signing(KEY)
    frame = ours.sign_frame(_heartbeat())
    assert frame[2] & 0x01 and len(frame) == len(_heartbeat()) + 13
    checker = mavlink.MAVLink(None, 0, 0)
    checker.signing.secret_key = KEY
    (msg,) = checker.parse_buffer(frame)
    assert msg.get_type() == "HEARTBEAT" and msg.custom_mode == 15  # pymavlink verified it
    wrong = mavlink.MAVLink(None, 0, 0)
    wrong.signing.secret_key = OTHER
    wrong.robust_parsing = True
    assert [m.get_type() for m in wrong.parse_buffer(frame) or []] == ["BAD_DATA"]
    assert fast.message(frame).custom_mode == 15  # the fast path decodes signed frames

    theirs = _pymavlink_signer(KEY)
    cmd = theirs.command_int_encode(3, 1, 3, 43002, 0, 0, 0, 90.0, 0, 0, 0, 0, 0).pack(theirs)
    receiver = Signing(KEY)
    assert receiver.check(cmd)
    assert receiver.stats.accepted == 1


def test_unsigned_wrongly_signed_replayed_and_stale_frames_are_refused_and_counted():
    rx = Signing(KEY)
    tx = Signing(KEY)
    good = tx.sign_frame(_heartbeat())
    assert not rx.check(_heartbeat())  # unsigned
    assert not rx.check(Signing(OTHER).sign_frame(_heartbeat()))  # another key
    flipped = bytearray(tx.sign_frame(_heartbeat()))
    flipped[12] ^= 0x40  # a payload bit: the signature no longer matches
    assert not rx.check(bytes(flipped))
    assert rx.check(good)
    assert not rx.check(good)  # the same frame again: a replay
    assert rx.check(tx.sign_frame(_heartbeat()))  # the next one is fresh
    # a stream first heard with a timestamp over a minute old: a capture replayed later
    old = _pymavlink_signer(KEY, sysid=9, timestamp=wall_timestamp() - NEW_STREAM_WINDOW - 100)
    assert not rx.check(old.heartbeat_encode(6, 8, 0, 0, 4).pack(old))
    s = rx.stats
    assert (s.unsigned, s.bad_signature, s.replayed, s.accepted) == (1, 2, 2, 2)


def test_a_forged_frame_cannot_block_a_stream():
    """pymavlink records a stream's timestamp before checking the signature, so one forged
    frame stamped far ahead would shut out the real sender; here it changes nothing."""
    rx = Signing(KEY)
    tx = Signing(KEY)
    assert rx.check(tx.sign_frame(_heartbeat()))
    forged = bytearray(tx.sign_frame(_heartbeat()))
    forged[-12:-6] = (2**48 - 1).to_bytes(6, "little")  # timestamp far ahead, signature stale
    assert not rx.check(bytes(forged))
    assert rx.check(tx.sign_frame(_heartbeat()))


def test_streams_are_per_receiver_and_timestamps_strictly_increase():
    rx = Signing(KEY)
    t0 = time.time()
    tx = Signing(KEY, clock=lambda: t0)  # a clock that stands still
    frames = [tx.sign_frame(_heartbeat()) for _ in range(3)]
    stamps = [int.from_bytes(f[-12:-6], "little") for f in frames]
    assert stamps[0] < stamps[1] < stamps[2]
    # one heartbeat sent to two vehicles' endpoints is fresh at each
    assert rx.check(frames[0], scope=("127.0.0.1", 1)) and rx.check(frames[0], ("127.0.0.1", 2))
    assert not rx.check(frames[0], scope=("127.0.0.1", 1))


@pytest.mark.parametrize(
    "text, why",
    [
        ("00" * 31, "64 hexadecimal digits"),
        ("zz" * 32, "64 hexadecimal digits"),
        ("00" * 32 + "\n" + "00" * 32, "64 hexadecimal digits"),
        ("0" * 5000, "too large"),
    ],
)
def test_key_files_that_are_not_one_key_are_refused(tmp_path, text, why):
    path = tmp_path / "key"
    path.write_text(text)
    with pytest.raises(SigningKeyError, match=why):
        read_key(path)


def test_a_key_file_reads_as_openssl_writes_it(tmp_path):
    path = tmp_path / "key"
    path.write_text(KEY.hex().upper() + "\n")
    assert read_key(path) == KEY
    with pytest.raises(SigningKeyError, match="not a file"):
        read_key(tmp_path / "missing")


def _signed_client(server: VehicleServer, key: bytes | None) -> Client:
    c = Client(server, 1)
    if key is not None:
        c.mav = _pymavlink_signer(key)
    return c


@pytest.mark.slow
def test_with_signing_vehicles_obey_only_signed_fresh_commands():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    server = VehicleServer(world, signing=Signing(KEY))
    try:
        sysm = server.systems[1]
        owner = _signed_client(server, KEY)
        result, replies = owner.command(43002, 0, 200.0, 20.0)
        assert result == mavlink.MAV_RESULT_ACCEPTED and sysm.heading_deg == 200.0
        checker = mavlink.MAVLink(None, 0, 0)
        checker.signing.secret_key = KEY
        ack = next(m for m in replies if m.get_type() == "COMMAND_ACK")
        assert checker.parse_buffer(ack.get_msgbuf())[0].get_type() == "COMMAND_ACK"  # signed
        signed_bytes = owner.mav.command_int_encode(
            1, 1, 3, 43002, 0, 0, 0, 10.0, 20.0, 0, 0, 0, 0
        ).pack(owner.mav)
        before = sysm.state()
        stranger = _signed_client(server, None)  # unsigned, from the planner's own sysid 255
        assert stranger.command(43002, 0, 30.0, 20.0)[0] is None
        forger = _signed_client(server, OTHER)
        assert forger.command(43002, 0, 40.0, 20.0)[0] is None
        assert forger.command(176, 1, 12)[0] is None  # nor a mode change
        assert sysm.state() == before
        owner._rx = server.stats()["datagrams_received"]
        owner.sock.sendto(signed_bytes, owner.to)  # fresh: accepted
        owner.exchange(owner.mav.heartbeat_encode(6, 8, 0, 0, 4))
        assert sysm.heading_deg == 10.0
        assert owner.command(43002, 0, 50.0, 20.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        owner._rx = server.stats()["datagrams_received"]
        owner.sock.sendto(signed_bytes, owner.to)  # the same bytes again: a replay
        owner.exchange(owner.mav.heartbeat_encode(6, 8, 0, 0, 4))
        assert sysm.heading_deg == 50.0
        st = server.stats()
        assert st["signing_unsigned"] == 1 and st["signing_bad_signature"] == 2
        assert st["signing_replayed"] == 1 and st["rejected"] == 0
        # telemetry is signed too: every frame a listener gets verifies with the key
        world.advance(1.0)
        server.publish()
        frames = [f for d in _raw(owner) for f in split_frames(d)]
        assert frames and all(f[2] & 0x01 for f in frames)
        assert all(checker.parse_buffer(f)[0].get_type() != "BAD_DATA" for f in frames)
    finally:
        server.close()


def _raw(client: Client) -> list[bytes]:
    out = []
    client.sock.settimeout(0.2)
    try:
        while True:
            out.append(client.sock.recv(65535))
    except TimeoutError:
        return out


def test_a_run_signed_on_both_sides_flies_as_an_unsigned_one():
    scenario = parse_scenario(PAIR, "pair")
    plain = run(scenario, "kinematic", link="mavlink")
    signed = run(scenario, "kinematic", link="mavlink", link_options={"signing_key": KEY})
    assert signed.all_engaged
    assert [(a.target, a.vehicles, a.arrivals_s) for a in signed.attempts] == [
        (a.target, a.vehicles, a.arrivals_s) for a in plain.attempts
    ]
    st = signed.link_stats["own"]  # the MAVLink link's own counters
    assert st["vehicles_signing_accepted"] > 100 and st["ground_signing_accepted"] > 1000
    for side in ("vehicles", "ground"):
        for refused in ("unsigned", "bad_signature", "replayed"):
            assert st[f"{side}_signing_{refused}"] == 0, (side, refused)
    assert st["ground_acks_accepted"] == plain.link_stats["own"]["ground_acks_accepted"]


@pytest.mark.slow
def test_the_signing_key_option_is_checked_before_anything_flies(tmp_path):
    bad = tmp_path / "key"
    bad.write_text("not a key\n")
    scen = tmp_path / "pair.yaml"
    scen.write_text(PAIR)
    for args in (
        ["run", str(scen), "--link", "mavlink", "--signing-key", str(bad), "--out",
         str(tmp_path / "out")],
        ["serve", str(scen), "--backend", "kinematic", "--signing-key", str(bad)],
        ["plan", str(scen), "--connect", "udpout:127.0.0.1:9", "--signing-key", str(bad)],
        ["run", str(scen), "--link", "direct", "--signing-key", str(bad)],
    ):  # fmt: skip
        p = subprocess.run([sys.executable, "-m", "sitl_bridge.cli", *args],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert p.returncode == 2, (args, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "--signing-key" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_key_others_can_read_is_warned_about(tmp_path):
    key = tmp_path / "key"
    key.write_text(KEY.hex())
    os.chmod(key, 0o644)
    scen = tmp_path / "pair.yaml"
    scen.write_text(PAIR)
    p = subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", "run", str(scen), "--link", "mavlink",
         "--signing-key", str(key), "--out", str(tmp_path / "out"), "--no-plot"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "readable by other users" in p.stderr
    assert (tmp_path / "out" / "summary.json").exists()


def test_a_signed_command_replayed_to_another_endpoint_is_still_a_replay():
    """Found in review: freshness was judged per receiving socket, so a captured command sent
    again to the ground-station endpoint (which routes by target sysid) was obeyed there. It
    is judged per vehicle now. Nor do a vehicle's own signed frames, sent back to it, make the
    sender a peer (they did: a way to point telemetry at any address without the key)."""
    import socket

    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    server = VehicleServer(world, gcs=["udpin:127.0.0.1:0"], signing=Signing(KEY))
    try:
        sysm = server.systems[1]
        owner = _signed_client(server, KEY)
        captured = owner.mav.command_int_encode(
            1, 1, 3, 43002, 0, 0, 0, 200.0, 20.0, 0, 0, 0, 0
        ).pack(owner.mav)
        owner._rx = server.stats()["datagrams_received"]
        owner.sock.sendto(captured, owner.to)
        owner.exchange(owner.mav.heartbeat_encode(6, 8, 0, 0, 4))
        assert sysm.heading_deg == 200.0
        assert owner.command(43002, 0, 50.0, 20.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        attacker.settimeout(0.5)
        try:
            before = server.stats()["signing_replayed"]
            for to in (server.gcs[0].address, server.address(2), owner.to):
                attacker.sendto(captured, to)
            deadline = time.monotonic() + 2.0
            while server.stats()["signing_replayed"] < before + 2 and time.monotonic() < deadline:
                server.poll()
            assert sysm.heading_deg == 50.0  # not turned back to 200
            assert server.stats()["signing_replayed"] == before + 2  # vehicle 2: not its own
            # vehicle 2's own signed heartbeat, sent back from strangers' ports
            world.advance(1.0)
            server.publish()
            own = next(f for d in _raw(owner) for f in split_frames(d)
                       if f[7] == 0 and f[5] == 1)  # fmt: skip
            peers = dict(server.endpoints[2].peers)
            attacker.sendto(own, server.address(2))
            time.sleep(0.1)
            server.poll()
            assert server.endpoints[2].peers == peers
        finally:
            attacker.close()
    finally:
        server.close()


def test_a_timestamp_a_day_ahead_is_never_adopted():
    """A key holder with a wrong clock must not push this side's 48-bit timestamp to wrap."""
    rx = Signing(KEY)
    ahead = _pymavlink_signer(KEY, timestamp=wall_timestamp() + 2 * 8_640_000_000)
    assert not rx.check(ahead.heartbeat_encode(6, 8, 0, 0, 4).pack(ahead))
    assert rx.timestamp < wall_timestamp() + 100_000
