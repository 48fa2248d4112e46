"""Soak: ``sitl-bridge serve`` for an hour of simulated time at a high real-time factor, with a
ground station attached that sends random valid commands the whole time.

Measures the serve process's resident memory (VmRSS, sampled through the run) and checks that
it never crashes and that every vehicle still answers a command at the end. Memory growth is
taken from the first sample after a warm-up (``--warmup-s`` simulated, when imports, caches
and the first peers are settled) to the last; the goal is under 10 %.

The ground station (pymavlink, this process) sends, from one seeded generator: GUIDED heading
(43002), speed (43000) and altitude (43001) commands within the aircraft's limits, mode
changes (LOITER, RTL, back to GUIDED), DO_CHANGE_SPEED, parameter list and read requests,
REQUEST_MESSAGE, SET_MESSAGE_INTERVAL and mission-list requests, to random vehicles, and
reads every message the vehicles stream. The scenario's random fault draws are taken out (a
vehicle the world loses answers nothing, by design).

Run: ``python benchmarks/soak.py [--backend kinematic] [--sim-s 3600] [--realtime 60]
[--rate 20] [--signing]`` (about a minute of wall time per 3600 s at 60x on kinematic)."""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

GUIDED, LOITER, RTL = 15, 12, 11


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def random_command(rng: np.random.Generator, conn, sysid: int, limits: dict) -> None:
    mav = conn.mav
    kind = rng.integers(0, 10)
    v_min, v_max = limits["speed"]
    if kind <= 2:
        mav.command_int_send(sysid, 1, 3, 43002, 0, 0, 0, float(rng.uniform(0, 359.9)),
                             float(rng.uniform(0, 40)), 0, 0, 0, 0)  # fmt: skip
    elif kind == 3:
        mav.command_int_send(sysid, 1, 3, 43000, 0, 0, 0, float(rng.uniform(v_min, v_max)),
                             0, 0, 0, 0, 0)  # fmt: skip
    elif kind == 4:
        alt = float(limits["alt"][sysid] + rng.uniform(-300, 300))
        mav.command_int_send(sysid, 1, 6, 43001, 0, 0, 0, 0, 0, 0, 0, 0, alt)
    elif kind == 5:
        mode = int(rng.choice([GUIDED, GUIDED, LOITER, RTL]))
        mav.command_long_send(sysid, 1, 176, 0, 1, mode, 0, 0, 0, 0, 0)
    elif kind == 6:
        mav.command_long_send(sysid, 1, 178, 0, 0, float(rng.uniform(v_min, v_max)), -1, 0,
                              0, 0, 0)  # fmt: skip
    elif kind == 7:
        if rng.random() < 0.5:
            mav.param_request_list_send(sysid, 1)
        else:
            mav.param_request_read_send(sysid, 1, b"AIRSPEED_MIN", -1)
    elif kind == 8:
        msgid = int(rng.choice([33, 30, 74, 1, 24]))
        if rng.random() < 0.5:
            mav.command_long_send(sysid, 1, 512, 0, int(rng.choice([msgid, 242])), 0, 0, 0, 0,
                                  0, 0)  # fmt: skip
        else:
            interval = int(rng.choice([0, 100_000, 200_000, 1_000_000]))
            mav.command_long_send(sysid, 1, 511, 0, msgid, interval, 0, 0, 0, 0, 0)
    else:
        mav.mission_request_list_send(sysid, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "example1.yaml"))
    ap.add_argument("--backend", default="kinematic", choices=("kinematic", "jsbsim"))
    ap.add_argument("--sim-s", type=float, default=3600.0, help="simulated seconds to serve")
    ap.add_argument("--realtime", type=float, default=60.0, help="serve's real-time factor")
    ap.add_argument("--rate", type=float, default=20.0, help="commands a wall second")
    ap.add_argument("--warmup-s", type=float, default=300.0, help="simulated, before the base")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--signing", action="store_true", help="serve and the station sign")
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    port = free_port()
    extra = []
    tmp = tempfile.TemporaryDirectory()
    # the scenario without its fault draws: a vehicle the world loses would not answer
    scen = Path(tmp.name) / "soak.yaml"
    text = Path(args.scenario).read_text()
    scen.write_text(re.sub(r",\s*fault_probability:\s*[\d.eE+-]+", "", text))
    key = os.urandom(32)
    if args.signing:
        key_path = Path(tmp.name) / "key"
        key_path.write_text(key.hex())
        key_path.chmod(0o600)
        extra = ["--signing-key", str(key_path)]
    cmd = [sys.executable, "-m", "sitl_bridge.cli", "serve", str(scen), "--backend",
           args.backend, "--realtime", str(args.realtime), "--base-port", "0", "--gcs",
           f"udpout:127.0.0.1:{port}", "--max-time-s", str(args.sim_s), *extra]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190, dialect="ardupilotmega")  # fmt: skip
    if args.signing:
        conn.setup_signing(key, sign_outgoing=True)
    from sitl_bridge.scenario import load_scenario

    sc = load_scenario(scen)
    vids = [v.id for v in sc.vehicles]
    v_min = max(min(vt.v_min_mps for vt in sc.vehicle_types.values()), 0.0)
    v_max = min(vt.v_max_mps for vt in sc.vehicle_types.values())
    if args.backend == "jsbsim":
        v_min, v_max = 125.0, 145.0  # within every identified F-16 configuration's range
    limits = {"speed": (v_min, v_max), "alt": {v.id: v.altitude_m for v in sc.vehicles}}

    samples: list[tuple[float, int]] = []  # (simulated s, RSS KiB)
    sent = acks = 0
    results: dict[int, int] = {}
    last_heard: dict[int, float] = {}
    sim_now = 0.0
    wall0 = time.monotonic()
    next_cmd = next_sample = wall0
    try:
        while proc.poll() is None:
            now = time.monotonic()
            if now >= next_cmd:
                conn.mav.heartbeat_send(6, 8, 0, 0, 4)
                random_command(rng, conn, int(rng.choice(vids)), limits)
                sent += 1
                next_cmd += 1.0 / args.rate
            if now >= next_sample:
                try:
                    samples.append((sim_now, rss_kib(proc.pid)))
                except (OSError, RuntimeError):
                    break
                next_sample += 1.0
            m = conn.recv_match(blocking=True, timeout=0.02)
            while m is not None:
                kind = m.get_type()
                if kind == "COMMAND_ACK":
                    acks += 1
                    results[m.result] = results.get(m.result, 0) + 1
                elif kind == "GLOBAL_POSITION_INT":
                    sim_now = max(sim_now, m.time_boot_ms / 1000.0)
                    last_heard[m.get_srcSystem()] = sim_now
                m = conn.recv_match(blocking=False)
            if sim_now >= args.sim_s - 30.0:
                break
        # the end: every vehicle answers a command
        answered = set()
        deadline = time.monotonic() + 10.0
        for vid in vids:
            conn.mav.command_long_send(vid, 1, 176, 0, 1, GUIDED, 0, 0, 0, 0, 0)
        while time.monotonic() < deadline and len(answered) < len(vids):
            m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if m is not None and m.command == 176 and m.result == 0:
                answered.add(m.get_srcSystem())
    finally:
        alive = proc.poll() is None
        if alive:
            proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        conn.close()
    wall = time.monotonic() - wall0
    base = next((r for t, r in samples if t >= args.warmup_s), samples[0][1])
    peak = max(r for _, r in samples)
    last = samples[-1][1]
    faults = re.search(r"faults: (.*)", out)
    print(f"soak: serve {Path(args.scenario).name} on {args.backend} at {args.realtime:g}x, "
          f"{sim_now:.0f} s simulated in {wall:.0f} s wall, signing "
          f"{'on' if args.signing else 'off'}")  # fmt: skip
    print(f"  commands sent {sent} ({args.rate:g} a wall second), ACKs {acks}: "
          + ", ".join(f"{mavutil.mavlink.enums['MAV_RESULT'][k].name[11:]} {v}"
                      for k, v in sorted(results.items())))  # fmt: skip
    growth = 100.0 * (last - base) / base
    print(f"  RSS at {args.warmup_s:g} s simulated {base / 1024:.1f} MiB, peak "
          f"{peak / 1024:.1f} MiB, at the end {last / 1024:.1f} MiB: growth {growth:+.1f} % "
          f"(goal < 10 %), {len(samples)} samples")  # fmt: skip
    print(f"  serve alive until stopped: {alive}; exit status {proc.returncode}; "
          f"vehicles that answered at the end: {sorted(answered)} of {vids}")  # fmt: skip
    if faults:
        print(f"  faults in the world (the scenario's own): {faults.group(1)}")
    link = re.search(r"link: .*", out)
    if link:
        print(f"  {link.group(0)}")
    if err.strip() and "interrupted" not in err:
        print(f"  serve stderr: {err.strip()[:400]}")


if __name__ == "__main__":
    main()
