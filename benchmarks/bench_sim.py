"""Real-time factor of the JSBSim backend (F-16 + our Python autopilot at 120 Hz) for 1, 5, 10
and 20 aircraft, beside bare JSBSim stepping of the same aircraft in the same run.

Run: ``python benchmarks/bench_sim.py [--seconds 20] [--repeats 5]``."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planners.model import TYPE1
from planners.records import Setpoint
from sitl_bridge.world.base import VehicleInit
from sitl_bridge.world.jsbsim_backend import RATE_HZ, JSBSimBackend


def _backend(n: int) -> JSBSimBackend:
    b = JSBSimBackend()
    b.reset(
        [VehicleInit(i, TYPE1, 500.0 * i, 0.0, 0.0, 135.0, 1000.0 + 20.0 * i) for i in range(n)]
    )
    b.apply([Setpoint(i, 90.0 * (i % 4), 121.0 + (i % 3) * 13.0, 1000.0) for i in range(n)])
    return b


def full_rtf(n: int, seconds: float) -> float:
    b = _backend(n)
    t0 = time.perf_counter()
    b.advance(seconds)
    b.telemetry()
    return seconds / (time.perf_counter() - t0)


def bare_rtf(n: int, seconds: float) -> float:
    """The same initialised aircraft, stepped with fdm.run() only (controls held)."""
    b = _backend(n)
    fdms = [b.fdm(i) for i in range(n)]
    frames = round(seconds * RATE_HZ)
    t0 = time.perf_counter()
    for f in fdms:
        run = f.run
        for _ in range(frames):
            run()
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'aircraft':>8} {'full RTF':>10} {'bare RTF':>10} {'cost ratio':>11}")
    for n in (1, 5, 10, 20):
        full, bare = [], []
        for _ in range(args.repeats):
            full.append(full_rtf(n, args.seconds))
            bare.append(bare_rtf(n, args.seconds))
        f, b = statistics.median(full), statistics.median(bare)
        print(f"{n:>8} {f:>10.1f} {b:>10.1f} {b / f:>11.2f}", flush=True)


if __name__ == "__main__":
    main()
