"""Where a run's wall time goes: the planner's share (Strategy.observe and act: allocation,
decisions, replans, setpoints) against the rest (backend stepping, the autopilot, recording).

    python benchmarks/bench_profile.py [--scenario example3] [--backend jsbsim]

Issue 9's goal: the planner at most 20 % of an example3 run on ``jsbsim``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from planners.strategy import Strategy
from sitl_bridge.runner import run
from sitl_bridge.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="example3")
    parser.add_argument("--backend", default="jsbsim")
    args = parser.parse_args()
    spent = {"observe": 0.0, "act": 0.0}
    originals = {name: getattr(Strategy, name) for name in spent}

    def timed(name):
        fn = originals[name]

        def wrapper(self, *a, **k):
            t0 = time.perf_counter()
            try:
                return fn(self, *a, **k)
            finally:
                spent[name] += time.perf_counter() - t0

        return wrapper

    for name in spent:
        setattr(Strategy, name, timed(name))
    try:
        sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
        t0 = time.perf_counter()
        result = run(sc, backend=args.backend)
        wall = time.perf_counter() - t0
    finally:
        for name, fn in originals.items():
            setattr(Strategy, name, fn)
    planner = sum(spent.values())
    decisions = sum(d.compute_s for d in result.decisions)
    print(f"{args.scenario} on {args.backend}: wall {wall:.2f} s, all engaged {result.all_engaged}")
    print(f"  planner (observe + act): {planner:.2f} s = {100 * planner / wall:.1f} % of the run")
    print(f"    decisions: {len(result.decisions)}, {decisions:.3f} s in all")
    print(f"    replans (Problem 1/2 re-solves): {result.replans}")
    print(f"  the rest (backend, autopilot, recording): {wall - planner:.2f} s")


if __name__ == "__main__":
    main()
