"""Flood: ``sitl-bridge serve`` under datagrams from many distinct loopback source addresses
(127.x.y.z, each its own socket), with and without message signing, and the serve process's
resident memory (VmRSS) before and after. Issue 17's goal: at most 5 MB of growth for 200k
sources.

Each source sends one datagram to vehicle 1's endpoint and closes: alternately one junk byte and
a stranger's (unsigned) HEARTBEAT, so that both the per-address counters and the peer table see
every source. The sender is paced by serve's socket queue (``/proc/net/udp``), so serve reads
what is sent; the kernel's drops for the socket are reported.

``--code DIR`` (repeatable) runs serve from other checkouts too (e.g. the code before the fix),
side by side in one run.

Run: ``python benchmarks/soak_flood.py [--sources 200000] [--code /work/main]``"""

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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def udp_queue(port: int) -> tuple[int, int]:
    """(bytes queued to read, datagrams dropped) of the UDP socket bound to ``port``."""
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if int(f[1].split(":")[1], 16) == port:
            return int(f[4].split(":")[1], 16), int(f[-1])
    return 0, 0


def free_base(n: int) -> int:
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + 10 * n < 65000:
            return base


def flood(code: Path, sources: int, signing: bool, tmp: Path) -> dict:
    scen = tmp / "flood.yaml"
    text = (ROOT / "scenarios" / "example1.yaml").read_text()
    scen.write_text(re.sub(r",\s*fault_probability:\s*[\d.eE+-]+", "", text))
    extra = []
    if signing:
        key = tmp / "key"
        key.write_text(os.urandom(32).hex())
        key.chmod(0o600)
        extra = ["--signing-key", str(key)]
    base = free_base(5)
    env = dict(os.environ, PYTHONPATH=str(code))
    cmd = [sys.executable, "-m", "sitl_bridge.cli", "serve", str(scen), "--backend",
           "kinematic", "--realtime", "1", "--base-port", str(base), "--gcs",
           "udpout:127.0.0.1:9", "--max-time-s", "3600", *extra]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=str(code))  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while proc.stdout.readline().find("serving") < 0:  # type: ignore[union-attr]
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"serve did not start: {proc.stderr.read()[-500:]}")  # type: ignore[union-attr]
        time.sleep(3.0)  # imports, first telemetry
        before = rss_kib(proc.pid)
        mav = mavlink.MAVLink(None, 7, 190)  # a stranger's sysid
        hb = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
        to = ("127.0.0.1", base)
        t0 = time.monotonic()
        for i in range(sources):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            j = i + 1
            s.bind((f"127.{1 + (j >> 16)}.{(j >> 8) & 255}.{j & 255}", 0))
            s.sendto(hb if i % 2 else b"\x00", to)
            s.close()
            if i % 1000 == 999:
                while udp_queue(base)[0] > 256 << 10:  # let serve read what is queued
                    time.sleep(0.005)
        while udp_queue(base)[0] > 0 and time.monotonic() - t0 < 600:
            time.sleep(0.01)
        send_s = time.monotonic() - t0
        time.sleep(2.0)
        after = rss_kib(proc.pid)
        drops = udp_queue(base)[1]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    return {"before": before, "after": after, "drops": drops, "send_s": send_s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", type=int, default=200_000)
    ap.add_argument("--code", action="append", default=[], help="another checkout to compare")
    args = ap.parse_args()
    codes = [ROOT, *map(Path, args.code)]
    with tempfile.TemporaryDirectory() as tmp:
        for signing in (False, True):
            for code in codes:
                r = flood(code, args.sources, signing, Path(tmp))
                growth = (r["after"] - r["before"]) / 1024
                print(f"{code}: signing {'on ' if signing else 'off'}, {args.sources} sources in "
                      f"{r['send_s']:.0f} s: RSS {r['before'] / 1024:.1f} -> "
                      f"{r['after'] / 1024:.1f} MiB ({growth:+.1f} MiB; goal <= 5), kernel "
                      f"drops {r['drops']}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
