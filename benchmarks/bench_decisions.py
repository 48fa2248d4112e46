"""The paper's figure of merit, "the largest time required to compute vehicle control actions",
for examples 1-3 and a seeded random scenario of 30 vehicles and 40 targets (``random30x40``)
on the kinematic backend, with plain map (one core) and with a process pool (both cores), side
by side in one run; plus total time and worst spread beside the paper's.

    python benchmarks/bench_decisions.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from sitl_bridge.runner import run, worker_pool
from sitl_bridge.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = {"example1": (254.42, 0.18), "example2": (None, None), "example3": (290.11, 0.19)}
PAPER["random30x40"] = (None, None)


def random_scenario(n_vehicles: int = 30, n_targets: int = 40, seed: int = 3040) -> str:
    """A seeded scenario: vehicles in a 16 km square, targets in a 30 km one, 1-3 required."""
    rng = np.random.default_rng(seed)
    lines = [f"name: random{n_vehicles}x{n_targets}", f"seed: {seed}", "vehicles:"]
    for i in range(n_vehicles):
        typ = ("type1", "type2")[i % 2]
        lines.append(
            f"  - {{id: {i + 1}, type: {typ}, x_m: {rng.uniform(-8000, 8000):.1f}, "
            f"y_m: {rng.uniform(-8000, 8000):.1f}, heading_deg: {rng.uniform(0, 360):.1f}, "
            f"speed_mps: {rng.uniform(121, 148):.1f}}}"
        )
    lines.append("targets:")
    for j in range(n_targets):
        lines.append(
            f"  - {{id: {j + 1}, x_m: {rng.uniform(-15000, 15000):.1f}, "
            f"y_m: {rng.uniform(-15000, 15000):.1f}, required: {int(rng.integers(1, 4))}}}"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"{'scenario':>11} {'total s':>8} {'paper s':>8} {'worst spread s':>14} "
        f"{'max miss m':>10} {'max decision s (1 core)':>24} {'(2 cores, pool)':>16} "
        f"{'paper s':>8} {'median decision s 1/2':>22}"
    )
    with worker_pool(None) as (pool_map, n):
        for name in ("example1", "example2", "example3", "random30x40"):
            if name.startswith("random"):
                sc = parse_scenario(random_scenario(), name)
            else:
                sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
            one, both, med1, med2 = [], [], [], []
            for _ in range(args.repeats):
                r1 = run(sc)
                r2 = run(sc, map_fn=pool_map, parallel_tasks=n)
                one.append(r1.max_decision_compute_s)
                both.append(r2.max_decision_compute_s)
                med1.append(statistics.median(d.compute_s for d in r1.decisions))
                med2.append(statistics.median(d.compute_s for d in r2.decisions))
            spread = max((a.spread_s for a in r1.attempts if a.engaged), default=float("nan"))
            miss = max(
                (d for a in r1.attempts if a.engaged for _, d in a.miss_m), default=float("nan")
            )
            p_total, p_dec = PAPER[name]
            total = r1.total_time_s or float("nan")
            print(
                f"{name:>11} {total:>8.2f} {p_total or '-':>8} {spread:>14.4f} "
                f"{miss:>10.2f} {statistics.median(one):>24.4f} "
                f"{statistics.median(both):>16.4f} {p_dec or '-':>8} "
                f"{statistics.median(med1):>10.4f} / {statistics.median(med2):.4f}"
            )
    print("(medians over repeats; faults drawn from each scenario's seed)")


if __name__ == "__main__":
    main()
