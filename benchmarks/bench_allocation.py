"""Beyond the paper: how far is the paper's greedy allocation (Section III-C) from the best
allocation, on small instances (3-6 vehicles, 2-5 targets, m_j 1-2)?

Both are scored in one abstract engagement model, so the comparison is of the allocation rule
alone: a group engages its target at T = max over members of (member free time + its Problem 1
time from its state then); a member then waits at the target, heading as it arrived (the
final heading of its Problem 1 path), at v_max, until its next assignment. The total time is
the last engagement's T.

* greedy: the paper's steps 2-6 at time 0 and at every engagement, over the free vehicles;
* best: exhaustive branch and bound over all schedules (every target, every group of m_j
  vehicles), generated in non-decreasing engagement time so that each schedule appears once.

The greedy allocation flown by the real strategy on model (1) (the kinematic backend) is
printed beside, for scale.

    python benchmarks/bench_allocation.py [--instances 20]
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import statistics
import time

import numpy as np

from planners import cptd
from planners.allocation import TargetNow, allocate
from planners.model import TYPE1, TYPE2, State, VehicleType
from sitl_bridge.runner import run
from sitl_bridge.scenario import parse_scenario


@functools.cache
def p1(pose: tuple[float, float, float, float], vt: VehicleType, target: tuple[float, float]):
    """(time, final heading) of Problem 1 from a pose (x, y, theta, v)."""
    sol = cptd.solve_problem1(State(*pose), target, vt)
    if not sol.ok:
        return math.inf, pose[2]
    end = sol.plan.final_state(State(*pose), vt)
    return sol.time_s, end.theta_rad


def _key(pose) -> tuple[float, float, float, float]:
    return tuple(round(float(a), 6) for a in pose)


def greedy(poses, types, targets) -> float:
    free_at = [0.0] * len(poses)
    state = [_key(p) for p in poses]
    remaining = {t.target: t for t in targets}
    pending: list[tuple[float, int, tuple[int, ...]]] = []  # (T, target, members)
    busy: set[int] = set()
    t_now, makespan = 0.0, 0.0
    while remaining or pending:
        free = [i for i in range(len(poses)) if i not in busy]
        open_targets = [t for t in remaining.values()]
        if free and open_targets:
            times = np.array(
                [
                    [
                        max(free_at[i], t_now) - t_now + p1(state[i], types[i], (t.x_m, t.y_m))[0]
                        for t in open_targets
                    ]
                    for i in free
                ]
            )
            alloc = allocate(times, free, open_targets)
            for a in alloc.assignments:
                pending.append((t_now + a.time_s, a.target, a.vehicles))
                busy.update(a.vehicles)
                del remaining[a.target]
        if not pending:
            return math.inf  # nothing can be engaged any more
        pending.sort()
        T, j, members = pending.pop(0)
        tgt = next(t for t in targets if t.target == j)
        for i in members:
            _, heading = p1(state[i], types[i], (tgt.x_m, tgt.y_m))
            state[i] = _key((tgt.x_m, tgt.y_m, heading, types[i].v_max_mps))
            free_at[i] = T
            busy.discard(i)
        t_now, makespan = T, max(makespan, T)
    return makespan


def exhaustive(poses, types, targets) -> float:
    best = [math.inf]
    n = len(poses)
    start = tuple((_key(p), 0.0) for p in poses)

    def engage_time(states, members, tgt):
        return max(
            states[i][1] + p1(states[i][0], types[i], (tgt.x_m, tgt.y_m))[0] for i in members
        )

    def search(states, remaining, t_last, makespan):
        if not remaining:
            best[0] = min(best[0], makespan)
            return
        # bound: every remaining target needs at least its best group's time
        for tgt in remaining:
            lb = min(
                engage_time(states, g, tgt) for g in itertools.combinations(range(n), tgt.required)
            )
            if max(makespan, lb) >= best[0]:
                return
        options = []
        for k, tgt in enumerate(remaining):
            for g in itertools.combinations(range(n), tgt.required):
                T = engage_time(states, g, tgt)
                if t_last - 1e-9 <= T and best[0] > T:
                    options.append((T, k, g))
        for T, k, g in sorted(options):
            tgt = remaining[k]
            new = list(states)
            for i in g:
                _, heading = p1(states[i][0], types[i], (tgt.x_m, tgt.y_m))
                new[i] = (_key((tgt.x_m, tgt.y_m, heading, types[i].v_max_mps)), T)
            search(tuple(new), remaining[:k] + remaining[k + 1 :], T, max(makespan, T))

    search(start, tuple(targets), 0.0, 0.0)
    return best[0]


def instance(rng: np.random.Generator):
    n_v = int(rng.integers(3, 7))
    n_t = int(rng.integers(2, 6))
    types = [(TYPE1, TYPE2)[int(rng.integers(0, 2))] for _ in range(n_v)]
    poses = [
        (rng.uniform(-6000, 6000), rng.uniform(-6000, 6000), rng.uniform(-math.pi, math.pi), 135.0)
        for _ in range(n_v)
    ]
    targets = [
        TargetNow(
            j + 1, rng.uniform(-12000, 12000), rng.uniform(-12000, 12000), int(rng.integers(1, 3))
        )
        for j in range(n_t)
    ]
    return poses, types, targets


def as_scenario(k, poses, types, targets) -> str:
    lines = [f"name: alloc{k}", "seed: 0", "vehicles:"]
    for i, ((x, y, th, v), vt) in enumerate(zip(poses, types, strict=True)):
        hdg = (90.0 - math.degrees(th)) % 360.0
        lines.append(
            f"  - {{id: {i + 1}, type: {vt.name}, x_m: {x:.3f}, y_m: {y:.3f}, "
            f"heading_deg: {hdg:.4f}, speed_mps: {v}}}"
        )
    lines.append("targets:")
    for t in targets:
        lines.append(
            f"  - {{id: {t.target}, x_m: {t.x_m:.3f}, y_m: {t.y_m:.3f}, required: {t.required}}}"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=20)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(
        f"{'#':>3} {'veh':>3} {'tgt':>3} {'greedy s':>9} {'best s':>9} {'gap %':>7} "
        f"{'search s':>8} {'greedy flown s':>14}"
    )
    gaps = []
    for k in range(args.instances):
        poses, types, targets = instance(rng)
        g = greedy(poses, types, targets)
        t0 = time.perf_counter()
        b = exhaustive(poses, types, targets)
        dt = time.perf_counter() - t0
        flown = run(parse_scenario(as_scenario(k, poses, types, targets), f"alloc{k}"))
        gap = 100.0 * (g - b) / b
        gaps.append(gap)
        flown_s = "-" if flown.total_time_s is None else f"{flown.total_time_s:.1f}"
        print(
            f"{k:>3} {len(poses):>3} {len(targets):>3} {g:>9.1f} {b:>9.1f} {gap:>7.2f} "
            f"{dt:>8.2f} {flown_s:>14}"
        )
    print(
        f"gap of the greedy allocation over the best: median {statistics.median(gaps):.2f} %, "
        f"mean {statistics.mean(gaps):.2f} %, max {max(gaps):.2f} %, "
        f"optimal in {sum(g < 1e-6 for g in gaps)} of {len(gaps)}"
    )


if __name__ == "__main__":
    main()
