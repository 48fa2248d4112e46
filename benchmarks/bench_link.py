"""What the MAVLink link costs.

1. The same scenario and backend in lockstep over ``direct`` and ``mavlink`` (and ``mavlink``
   with message signing), runs alternated in one process so that all see the same machine
   load: median wall time of each and the ratio (goal: MAVLink adds at most 15 % on JSBSim
   example1).
2. Command-to-ACK round trip in real-time mode: a ``sitl-bridge serve`` process at 1x and a UDP
   client sending COMMAND_INT 43002 to one vehicle, waiting for each COMMAND_ACK.
3. ``--against DIR``: old code against new side by side instead: child processes alternate
   between the tree at DIR (say a checkout of the previous commit) and this one; each warms up
   and then times a direct run and a mavlink run without latency (in alternating order): wall
   and CPU ratios, and the CPU spent inside the links' methods (the link's own work, which the
   load of a shared machine disturbs far less than the wall time of a whole run), and the
   kernel's floor for it: the run's datagrams (same count and mean sizes each way) through bare
   ``sendto``/``recvfrom`` pairs on loopback, in thread CPU.

Run: ``python benchmarks/bench_link.py [--scenario scenarios/example1.yaml] [--backend jsbsim]
[--repeats 3] [--commands 200] [--against DIR]``."""

from __future__ import annotations

import argparse
import re
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from sitl_bridge.mavlink.codec import parse_datagram  # noqa: E402
from sitl_bridge.runner import run  # noqa: E402
from sitl_bridge.scenario import load_scenario  # noqa: E402


def lockstep(path: str, backend: str, repeats: int) -> None:
    scenario = load_scenario(path)
    run(scenario, "kinematic", link="direct")  # warm the solvers and imports
    signed = {"signing_key": bytes(range(32))}
    kinds = {"direct": ("direct", None, None), "mavlink": ("mavlink", 0.0, None),
             "mavlink+0.05s": ("mavlink", None, None),
             "+signing": ("mavlink", None, signed)}  # fmt: skip
    walls: dict[str, list[float]] = {k: [] for k in kinds}
    cpus: dict[str, list[float]] = {k: [] for k in kinds}
    last = {}
    for _ in range(repeats):
        for kind, (link, latency, options) in kinds.items():
            t0, c0 = time.perf_counter(), time.process_time()
            result = run(scenario, backend, link=link, latency_s=latency, link_options=options)
            walls[kind].append(time.perf_counter() - t0)
            cpus[kind].append(time.process_time() - c0)
            last[kind] = result
    print(f"{scenario.name} on {backend}, lockstep, {repeats} runs each (alternated); mavlink "
          "without latency, with the default 0.05 s each way, and that signed (MAVLink 2 "
          "signing on both sides):")  # fmt: skip
    d = statistics.median(walls["direct"])
    for kind in kinds:
        m = statistics.median(walls[kind])
        ratios = [b / a for a, b in zip(walls["direct"], walls[kind], strict=True)]
        cpu = statistics.median(cpus[kind]) / statistics.median(cpus["direct"])
        print(
            f"  {kind:14s} median {m:6.2f} s (runs {', '.join(f'{w:.2f}' for w in walls[kind])})"
            f"  ratio {m / d:.3f} (pairs {', '.join(f'{r:.3f}' for r in ratios)}; CPU {cpu:.3f})"
        )
    print("  goal: mavlink / direct <= 1.15")
    s = last["mavlink+0.05s"].link_stats["own"]  # the MAVLink link's own counters
    print(f"  mavlink traffic: {s['vehicles_datagrams_sent']} datagrams from the vehicles, "
          f"{s['vehicles_datagrams_received']} to them, {s['ground_commands_sent']} commands, "
          f"{s['ground_acks_accepted']} accepted")  # fmt: skip
    for link, r in last.items():
        print(
            f"  {link}: total {r.total_time_s} s, simulated {r.end_time_s:.1f} s "
            f"({r.end_time_s / statistics.median(walls[link]):.1f} sim s per wall s)"
        )


def round_trip(commands: int) -> None:
    scen = ROOT / "scenarios" / "example1.yaml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "serve", str(scen), "--base-port", "0",
         "--realtime", "1", "--gcs", "udpout:127.0.0.1:9"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    target = None
    assert proc.stdout is not None
    for line in proc.stdout:
        m = re.match(r"vehicle 1: .*udpout:([\d.]+):(\d+)", line)
        if m:
            target = (m.group(1), int(m.group(2)))
        if line.startswith("serving"):
            break
    assert target is not None
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    mav = mavlink.MAVLink(None, 255, 190)
    rtts = []
    try:
        for k in range(commands):
            heading = float(90 + (k % 2))
            frame = mav.command_int_encode(1, 1, 3, 43002, 0, 0, 0, heading, 0, 0, 0, 0, 0)
            t0 = time.perf_counter()
            sock.sendto(frame.pack(mav), target)
            while True:
                msgs, _ = parse_datagram(sock.recv(65535))
                if any(x.get_type() == "COMMAND_ACK" and x.command == 43002 for x in msgs):
                    break
            rtts.append(time.perf_counter() - t0)
            time.sleep(0.01)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=10)
    rtts.sort()
    p95 = rtts[int(0.95 * (len(rtts) - 1))]
    print(f"command-to-ACK round trip, serve at 1x (example1, JSBSim), {len(rtts)} commands: "
          f"median {1e3 * statistics.median(rtts):.2f} ms, p95 {1e3 * p95:.2f} ms, max "
          f"{1e3 * rtts[-1]:.2f} ms")  # fmt: skip


_CHILD = """
import json, sys, time
from sitl_bridge.link import DirectLink
from sitl_bridge.mavlink.link import MavlinkLink
from sitl_bridge.runner import run
from sitl_bridge.scenario import load_scenario
spent = [0.0]
def timed(cls, name):  # the CPU this thread spends inside the link's methods
    f = getattr(cls, name)
    def g(*a, **k):
        c0 = time.thread_time()
        try:
            return f(*a, **k)
        finally:
            spent[0] += time.thread_time() - c0
    setattr(cls, name, g)
for cls in (DirectLink, MavlinkLink):
    for name in ("to_planner", "telemetry", "send", "to_world"):
        timed(cls, name)
traffic = {}
close = MavlinkLink.close
def close_counted(self, ok=True):  # the run's datagrams and bytes, each way
    v = list(self.vehicles.endpoints.values())
    traffic.update(up=[sum(e.tx_datagrams for e in v), sum(e.tx_bytes for e in v)],
                   down=[sum(e.tx_datagrams for e in self.ground.endpoints),
                         sum(e.tx_bytes for e in self.ground.endpoints)])
    return close(self, ok)
MavlinkLink.close = close_counted
sc = load_scenario(sys.argv[1])
run(sc, "kinematic", link="direct")  # warm the solvers and imports
out = {}
order = ("direct", "mavlink") if sys.argv[3] == "0" else ("mavlink", "direct")
for link in order:
    spent[0] = 0.0
    t0, c0 = time.perf_counter(), time.thread_time()
    r = run(sc, sys.argv[2], link=link, latency_s=0.0 if link == "mavlink" else None)
    out[link] = [time.perf_counter() - t0, time.thread_time() - c0, r.end_time_s, spent[0]]
out["traffic"] = traffic
print(json.dumps(out))
"""


def against(path: str, backend: str, other: str, repeats: int) -> None:
    """Old (``other``) against new (this tree), alternated child processes."""
    import json
    import os

    trees = {"old": str(Path(other).resolve()), "new": str(ROOT)}
    got: dict[str, list[dict]] = {k: [] for k in trees}
    for k in range(repeats):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=tree)
            cmd = [sys.executable, "-c", _CHILD, path, backend, str(k % 2)]
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True,
                                  cwd=tree)  # fmt: skip
            got[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"{Path(path).stem} on {backend}, lockstep, mavlink without latency; {repeats} child "
          f"processes a tree, alternated (old: {trees['old']}, new: {trees['new']})")  # fmt: skip
    for name, rows in got.items():
        d = [r["direct"][0] for r in rows]
        m = [r["mavlink"][0] for r in rows]
        dc = [r["direct"][1] for r in rows]
        mc = [r["mavlink"][1] for r in rows]
        ratios = [b / a for a, b in zip(d, m, strict=True)]
        cpu = [b / a for a, b in zip(dc, mc, strict=True)]
        print(f"  {name}: direct median {statistics.median(d):6.2f} s, mavlink "
              f"{statistics.median(m):6.2f} s; mavlink / direct median "
              f"{statistics.median(ratios):.3f} (runs {', '.join(f'{r:.3f}' for r in ratios)}; "
              f"CPU {statistics.median(cpu):.3f}); simulated "
              f"{rows[-1]['mavlink'][2]:.1f} s")  # fmt: skip
        own = [r["mavlink"][3] for r in rows]
        est = [(r["direct"][1] + r["mavlink"][3] - r["direct"][3]) / r["direct"][1] for r in rows]
        print(f"    CPU inside the MAVLink link's methods: median {statistics.median(own):.2f} s "
              f"(runs {', '.join(f'{x:.2f}' for x in own)}); the direct run's CPU plus that "
              f"(less the direct link's own), over the direct run's: median "
              f"{statistics.median(est):.3f}")  # fmt: skip
    old_m = statistics.median(r["mavlink"][3] for r in got["old"])
    new_m = statistics.median(r["mavlink"][3] for r in got["new"])
    print(f"  the MAVLink link's own CPU, new / old: {new_m / old_m:.3f} ({old_m:.2f} s -> "
          f"{new_m:.2f} s)")  # fmt: skip
    traffic = got["new"][-1].get("traffic")
    if traffic:
        t = floor(traffic, repeats)
        print(f"    the kernel's floor for it: {t:.2f} s of thread CPU for the same datagrams, "
              f"each sendto then recvfrom on loopback ({floor_text(traffic)}) = "
              f"{100 * t / new_m:.0f} % of the new link's own CPU")  # fmt: skip
    print("  goal: mavlink / direct <= 1.15")


def floor_text(traffic: dict) -> str:
    (nu, bu), (nd, bd) = traffic["up"], traffic["down"]
    return (f"{nu} vehicle datagrams of {bu / max(nu, 1):.0f} bytes on average, "
            f"{nd} planner-side ones of {bd / max(nd, 1):.0f}")  # fmt: skip


def floor(traffic: dict, repeats: int) -> float:
    """Thread CPU of the bare socket work of a run's traffic: as many datagrams of the same mean
    sizes, each way, from 5 vehicle sockets to one planner-side socket and back, each
    ``sendto`` followed by the ``recvfrom`` that reads it (what lockstep does); median of
    ``repeats``."""
    socks = []
    for _ in range(6):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    ground, vehicles = socks[0], socks[1:]
    g_at, v_at = ground.getsockname(), [v.getsockname() for v in vehicles]
    (nu, bu), (nd, bd) = traffic["up"], traffic["down"]
    up, down = bytes(round(bu / max(nu, 1))), bytes(round(bd / max(nd, 1)))
    times = []
    try:
        for _ in range(max(repeats, 1)):
            c0 = time.thread_time()
            for k in range(nu):
                vehicles[k % 5].sendto(up, g_at)
                ground.recvfrom(65535)
            for k in range(nd):
                ground.sendto(down, v_at[k % 5])
                vehicles[k % 5].recvfrom(65535)
            times.append(time.thread_time() - c0)
    finally:
        for s in socks:
            s.close()
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "example1.yaml"))
    ap.add_argument("--backend", default="jsbsim", choices=("kinematic", "jsbsim"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--commands", type=int, default=200)
    ap.add_argument("--against", metavar="DIR", help="old code against new, side by side")
    args = ap.parse_args()
    if args.against:
        against(args.scenario, args.backend, args.against, args.repeats)
        return
    lockstep(args.scenario, args.backend, args.repeats)
    round_trip(args.commands)


if __name__ == "__main__":
    main()
