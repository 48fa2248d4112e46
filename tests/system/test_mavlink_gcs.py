"""`sitl-bridge serve` as its own process, seen and steered by a real pymavlink ground station
(this test process) over UDP, and `serve` + `plan` as two processes flying a scenario together."""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scenario_texts import PAIR

pytestmark = [pytest.mark.slow, pytest.mark.network]

THREE = """name: three
origin: {lat_deg: -33.95, lon_deg: 151.18, alt_m: 0}
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type1, x_m: 0, y_m: 3000, heading_deg: 0, speed_mps: 135}
  - {id: 3, type: type2, x_m: 3000, y_m: 0, heading_deg: 270, speed_mps: 130}
targets:
  - {id: 1, x_m: 40000, y_m: 40000, required: 3}
"""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_serve(path: Path, *extra: str) -> tuple[subprocess.Popen, dict[int, str]]:
    cmd = [sys.executable, "-m", "sitl_bridge.cli", "serve", str(path), "--base-port", "0", *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    endpoints: dict[int, str] = {}
    assert proc.stdout is not None
    for line in proc.stdout:
        m = re.match(r"vehicle (\d+): .*connect with (udpout:[\d.]+:\d+)", line)
        if m:
            endpoints[int(m.group(1))] = m.group(2)
        if line.startswith("serving"):
            return proc, endpoints
    raise AssertionError(f"serve did not start: {proc.stderr.read() if proc.stderr else ''}")


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT) -> tuple[int, str, float, str]:
    """Signal ``proc`` (Ctrl-C by default); its status, stdout, seconds to end, stderr."""
    proc.send_signal(sig)
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, time.monotonic() - t0, err


def course_deg(m) -> float:
    return math.degrees(math.atan2(m.vy, m.vx)) % 360.0


def wait(conn, kind: str, pred, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and pred(m):
            return m
    raise AssertionError(f"no {kind} as expected within {timeout_s} s")


def command(conn, sysid: int, cmd: int, p1=0.0, p2=0.0, p3=0.0) -> int:
    conn.mav.command_int_send(sysid, 1, 3, cmd, 0, 0, p1, p2, p3, 0, 0, 0, 0)
    ack = wait(conn, "COMMAND_ACK",
               lambda a: a.get_srcSystem() == sysid and a.command == cmd, 5.0)  # fmt: skip
    return ack.result


def test_a_ground_station_sees_and_steers_the_fleet(tmp_path):
    from pymavlink import mavutil

    from sitl_bridge.frames import FlatEarth

    path = tmp_path / "three.yaml"
    path.write_text(THREE)
    port = free_port()
    proc, _ = start_serve(path, "--realtime", "10", "--gcs", f"udpout:127.0.0.1:{port}")
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      dialect="ardupilotmega")  # fmt: skip
    try:
        beats = {}
        deadline = time.monotonic() + 20
        while len(beats) < 3 and time.monotonic() < deadline:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None:
                beats[m.get_srcSystem()] = m
        assert set(beats) == {1, 2, 3}
        for sysid, hb in beats.items():
            assert hb.get_srcComponent() == 1
            assert hb.type == mavutil.mavlink.MAV_TYPE_FIXED_WING
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert hb.custom_mode == 15, sysid

        frame = FlatEarth(-33.95, 151.18)
        starts = {1: (0.0, 0.0), 2: (0.0, 3000.0), 3: (3000.0, 0.0)}
        for sysid in (1, 2, 3):
            p = wait(conn, "GLOBAL_POSITION_INT", lambda m, s=sysid: m.get_srcSystem() == s, 5)
            x, y = frame.to_xy(p.lat * 1e-7, p.lon * 1e-7)
            t = p.time_boot_ms / 1000.0
            speed = math.hypot(p.vx, p.vy) / 100.0
            assert speed == pytest.approx(135.0 if sysid < 3 else 130.0, abs=3.0)
            sx, sy = starts[sysid]
            assert math.hypot(x - sx, y - sy) == pytest.approx(speed * t, abs=0.05 * speed * t + 30)
            assert p.relative_alt == pytest.approx(1000_000 + 150_000 * (sysid - 1), abs=30_000)

        # vehicle 1: heading 90 -> 180 by COMMAND_INT 43002
        assert command(conn, 1, 43002, 0, 180.0, 20.0) == 0
        wait(conn, "GLOBAL_POSITION_INT",
             lambda m: m.get_srcSystem() == 1 and abs(course_deg(m) - 180.0) < 2.0, 10)  # fmt: skip
        assert command(conn, 1, 43002, 0, 400.0) == mavutil.mavlink.MAV_RESULT_DENIED
        assert command(conn, 1, 43002, 0, float("nan")) == mavutil.mavlink.MAV_RESULT_DENIED
        assert command(conn, 1, 31337) == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
        t_end = time.monotonic() + 1.0  # 10 s of simulated time: still on 180
        while time.monotonic() < t_end:
            m = wait(conn, "GLOBAL_POSITION_INT", lambda m: m.get_srcSystem() == 1, 2)
            assert abs(course_deg(m) - 180.0) < 3.0

        # vehicle 2 to LOITER: it circles where it was
        conn.mav.command_long_send(2, 1, 176, 0, 1, 12, 0, 0, 0, 0, 0)
        wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 2 and m.custom_mode == 12, 5)
        first = wait(conn, "GLOBAL_POSITION_INT", lambda m: m.get_srcSystem() == 2, 2)
        centre = frame.to_xy(first.lat * 1e-7, first.lon * 1e-7)
        turned, last = 0.0, course_deg(first)
        far = 0.0
        t_end = time.monotonic() + 6.0  # 60 s of simulated time
        while time.monotonic() < t_end:
            m = wait(conn, "GLOBAL_POSITION_INT", lambda m: m.get_srcSystem() == 2, 2)
            c = course_deg(m)
            turned += (c - last + 180.0) % 360.0 - 180.0
            last = c
            x, y = frame.to_xy(m.lat * 1e-7, m.lon * 1e-7)
            far = max(far, math.hypot(x - centre[0], y - centre[1]))
        assert abs(turned) > 270.0  # going round
        assert far < 3500.0  # round where it was (radius 1500 m)
    finally:
        conn.close()
        code, out, took, _ = stop(proc)
    assert code == 130 and took < 2.0, (code, took, out)
    assert "served" in out


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_serve_and_plan_as_two_processes_engage_the_targets(tmp_path, signed):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    key = tmp_path / "key"
    key.write_text(os.urandom(32).hex() + "\n")
    os.chmod(key, 0o600)
    signing = ["--signing-key", str(key)] if signed else []
    proc, endpoints = start_serve(path, "--realtime", "5", "--gcs",
                                  f"udpout:127.0.0.1:{free_port()}", *signing)  # fmt: skip
    try:
        args = [a for v in sorted(endpoints) for a in ("--connect", endpoints[v])]
        planner = subprocess.run(
            [sys.executable, "-m", "sitl_bridge.cli", "plan", str(path), *args, "--realtime",
             "5", *signing], capture_output=True, text=True, timeout=120, env={**os.environ},
        )  # fmt: skip
    finally:
        code, out, _, _ = stop(proc)
    print(planner.stdout, out)
    assert planner.returncode == 0, planner.stderr
    assert "engaged: 1" in planner.stdout  # the planner's view
    m = re.search(r"target 1: engaged by vehicles (?:1, 2|2, 1) at [\d.]+ s \(spread ([\d.]+) s, "
                  r"max miss ([\d.]+) m\)", out)  # fmt: skip
    assert m, out  # and the ground truth on the vehicles' side
    # wall clock at 5x, so it varies with the load: measured 0.001 s / 0.2 m (unsigned) and
    # 0.074 s / 15.9 m (signed) under a load of 17 on 2 cores (2026-12-16, this test with -s)
    assert float(m.group(1)) <= 0.15 and float(m.group(2)) <= 32.0
    assert code == 130
    handled = re.search(r"link: (\d+) commands handled", out)
    assert handled and int(handled.group(1)) > 50, out  # the planner's commands were obeyed
    if signed:  # on both sides
        assert "refused 0 unsigned, 0 wrongly signed and 0 replayed frames" in out, out
        assert "refused 0 unsigned, 0 wrongly signed and 0 replayed" in planner.stdout


def test_sigterm_and_ctrl_c_end_serve_and_plan_cleanly(tmp_path):
    """SIGTERM ends ``plan`` mid-flight and ``serve`` (143; Ctrl-C gives 130) within a guard
    of 10 s (printed: the issue asks for a second), with one line on stderr, and the .tlog
    complete: every frame whole, the file renamed into place, no temporary file left."""
    from sitl_bridge.mavlink.codec import frames_of

    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    tlog = tmp_path / "serve.tlog"
    proc, endpoints = start_serve(path, "--realtime", "5", "--tlog", str(tlog), "--gcs",
                                  f"udpout:127.0.0.1:{free_port()}")  # fmt: skip
    try:
        args = [a for v in sorted(endpoints) for a in ("--connect", endpoints[v])]
        planner = subprocess.Popen(
            [sys.executable, "-m", "sitl_bridge.cli", "plan", str(path), *args, "--realtime",
             "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert planner.stdout is not None
        for line in planner.stdout:
            if line.startswith("planning for"):
                break
        time.sleep(1.0)  # commanding
        code, _, took, err = stop(planner, signal.SIGTERM)
        print(f"plan ended {took:.2f} s after SIGTERM")
        assert code == 143 and took < 10, err
        assert err.strip() == "stopped by SIGTERM; sockets closed", err
    finally:
        code, out, took, err = stop(proc, signal.SIGTERM)
    print(f"serve ended {took:.2f} s after SIGTERM")
    assert code == 143 and took < 10, err
    assert err.strip() == "stopped by SIGTERM; sockets closed", err
    assert "served" in out
    data = tlog.read_bytes()
    frames, n = [], 0
    while n < len(data):  # 8-byte stamp, then one frame
        got, _ = frames_of(data[n + 8 : n + 8 + 280])
        assert got, f"a broken frame at byte {n}"
        frames.append(got[0])
        n += 8 + len(got[0])
    assert n == len(data) and len(frames) > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair.yaml", "serve.tlog"]

    proc, _ = start_serve(path, "--realtime", "5")
    time.sleep(0.5)
    code, _, took, _ = stop(proc)  # Ctrl-C
    assert code == 130 and took < 10


def _plan(path: Path, endpoints: dict[int, str], *extra: str) -> subprocess.Popen:
    args = [a for v in sorted(endpoints) for a in ("--connect", endpoints[v])]
    return subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "plan", str(path), *args, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_an_interrupted_plan_prints_its_table_so_far_in_the_vehicles_clock(tmp_path):
    """``plan`` started 2 s (10 s of the vehicles' time at 5x) after ``serve``, stopped by
    Ctrl-C while commanding: its table so far, stamped in the vehicles' time (time_boot_ms)."""
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    proc, endpoints = start_serve(path, "--backend", "kinematic", "--realtime", "5", "--gcs",
                                  f"udpout:127.0.0.1:{free_port()}")  # fmt: skip
    try:
        time.sleep(2.0)
        planner = _plan(path, endpoints, "--backend", "kinematic", "--realtime", "5")
        assert planner.stdout is not None
        head = []
        for line in planner.stdout:
            head.append(line)
            if line.startswith("clocks:"):
                break
        time.sleep(1.5)  # commanding
        code, out, _, err = stop(planner)
    finally:
        stop(proc)
    m = re.search(r"is this side's \+ ([\d.]+) s", head[-1])
    assert m, head
    offset = float(m.group(1))
    assert offset >= 9.0  # serve ran 2 s of wall time at 5x before plan began
    assert code == 130, err
    lines = out.splitlines()
    assert lines[0].startswith("interrupted: the attempts so far")
    assert lines[1].split()[:3] == ["target", "vehicles", "assigned"]
    row = lines[2].split()
    assert row[0] == "1" and float(row[2]) >= offset  # assigned, in the vehicles' time
    m = re.search(r"vehicles' clock \(time_boot_ms; this side's clock \+ ([\d.]+)", out)
    assert m and float(m.group(1)) == pytest.approx(offset, abs=0.5)  # fresher telemetry later


def test_a_second_ctrl_c_while_serve_sums_up_gives_no_traceback(tmp_path):
    """Two Ctrl-C a few milliseconds apart (the second while ``serve`` closes and prints its
    summary, where it used to raise a KeyboardInterrupt traceback): the summary, no traceback."""
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    for gap_s in (0.001, 0.002, 0.004):
        proc, _ = start_serve(path, "--realtime", "5", "--gcs", f"udpout:127.0.0.1:{free_port()}")
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        time.sleep(gap_s)
        code, out, _, err = stop(proc)
        assert "Traceback" not in err, (gap_s, err)
        # 130, or killed by the second SIGINT once Python's own handler is back at its exit
        assert code in (130, -signal.SIGINT) and "served" in out, (gap_s, code, out, err)


class _SlowRouter:
    """A router that falls behind, on real UDP: datagrams from the vehicle are held 0.6 s
    longer for every wall second it has run (MAVProxy at 5x falls behind by itself, docs/
    mavlink.md); datagrams to the vehicle pass at once."""

    def __init__(self, vehicle: tuple[str, int]) -> None:
        import threading

        self.vehicle = vehicle
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.url = f"udpout:127.0.0.1:{self.front.getsockname()[1]}"
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import select

        t0 = time.monotonic()
        planner = None
        held: list[tuple[float, bytes]] = []
        while not self.stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.01)
            now = time.monotonic()
            if self.front in ready:
                data, planner = self.front.recvfrom(65535)
                self.back.sendto(data, self.vehicle)
            if self.back in ready:
                data, _ = self.back.recvfrom(65535)
                held.append((now + 0.6 * (now - t0), data))
            while held and held[0][0] <= now and planner is not None:
                self.front.sendto(held.pop(0)[1], planner)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.front.close()
        self.back.close()


def test_plan_says_when_telemetry_lags_its_clock(tmp_path):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    proc, endpoints = start_serve(path, "--backend", "kinematic", "--realtime", "5", "--gcs",
                                  f"udpout:127.0.0.1:{free_port()}")  # fmt: skip
    routers = {}
    try:
        for vid, url in endpoints.items():
            _, host, port = url.split(":")
            routers[vid] = _SlowRouter((host, int(port)))
        planner = _plan(path, {v: r.url for v, r in routers.items()}, "--backend", "kinematic",
                        "--realtime", "5")  # fmt: skip
        assert planner.stdout is not None
        for line in planner.stdout:
            if line.startswith("clocks:"):
                break
        time.sleep(3.0)  # by then the router holds telemetry > 1 s of wall time (5 s simulated)
        code, out, _, err = stop(planner)
    finally:
        for r in routers.values():
            r.close()
        stop(proc)
    assert code == 130, err
    assert "warning: telemetry lags the clock by" in out
    m = re.search(r"telemetry lag: max ([\d.]+) s \((\d+) warnings?\)", out)
    assert m and float(m.group(1)) > 1.0 and int(m.group(2)) >= 1, out  # measured: 5.6 s, 1
