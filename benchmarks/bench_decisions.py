"""The paper's figure of merit, "the largest time required to compute vehicle control actions",
for examples 1-3 on the kinematic backend, with plain map (one core) and with a process pool
(both cores), side by side in one run; plus total time and worst spread beside the paper's.

    python benchmarks/bench_decisions.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from sitl_bridge.runner import run, worker_pool
from sitl_bridge.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = {"example1": (254.42, 0.18), "example2": (None, None), "example3": (290.11, 0.19)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"{'scenario':>9} {'total s':>8} {'paper s':>8} {'worst spread s':>14} "
        f"{'max miss m':>10} {'max decision s (1 core)':>24} {'(2 cores, pool)':>16} "
        f"{'paper s':>8} {'median decision s 1/2':>22}"
    )
    with worker_pool(None) as (pool_map, n):
        for name in ("example1", "example2", "example3"):
            sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
            one, both, med1, med2 = [], [], [], []
            for _ in range(args.repeats):
                r1 = run(sc)
                r2 = run(sc, map_fn=pool_map, parallel_tasks=n)
                one.append(r1.max_decision_compute_s)
                both.append(r2.max_decision_compute_s)
                med1.append(statistics.median(d.compute_s for d in r1.decisions))
                med2.append(statistics.median(d.compute_s for d in r2.decisions))
            spread = max(a.spread_s for a in r1.attempts if a.engaged)
            miss = max(d for a in r1.attempts if a.engaged for _, d in a.miss_m)
            p_total, p_dec = PAPER[name]
            print(
                f"{name:>9} {r1.total_time_s:>8.2f} {p_total or '-':>8} {spread:>14.4f} "
                f"{miss:>10.2f} {statistics.median(one):>24.4f} "
                f"{statistics.median(both):>16.4f} {p_dec or '-':>8} "
                f"{statistics.median(med1):>10.4f} / {statistics.median(med2):.4f}"
            )
    print("(medians over repeats; faults drawn from each scenario's seed)")


if __name__ == "__main__":
    main()
