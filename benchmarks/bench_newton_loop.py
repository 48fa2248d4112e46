"""Newton's loop, chunked against one compiled call a step, on the same Newton calls.

    python benchmarks/bench_newton_loop.py [--cases 500] [--problem3-cases 300] [--repeats 3]
        [--chunks 40]

Every Newton start (one ``planners.newton._newton_one`` call) that the decisions' solves of
``bench_planners.py --baseline``'s cases make (Problem 2: the whole-range cases, groups of
1-5, T / T_min in [1, 3], no IPOPT, the decision's starts; Problem 3: its whole-range cases;
Problem 1: the same cases' vehicle-target pairs solved without IPOPT, whose close pairs are
Newton's) is recorded once, then replayed by both loops (``newton.FAST_CHUNKS`` False and
True; with ``--chunks`` several chunk lengths), interleaved, each call's CPU time the median
of ``--repeats``. Prints, per problem: the calls, how many answers (z, f, ok) differ at all
between the loops (z compared bit for bit) and the largest difference, the CPU time per call
(median, and the sum over all calls), and the ratios per-step / chunked.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_planners as bp

from planners import cptd, newton
from sitl_bridge import compiled


def record(n2: int, n3: int, rng: np.random.Generator) -> list[tuple]:
    """The Newton starts the decisions' solves make: (problem, n, z0, p, rate0, q0, rho0)."""
    cases2, cases3 = bp.group_cases(n2, rng), bp.problem3_cases(n3, rng)
    calls: list[tuple] = []
    real = newton._newton_one

    def recording(ev, z0, p, rate0, q0, rho0=newton.RHO0):
        arrays = [np.array(a, dtype=float) for a in (z0, p, rate0, q0)]
        calls.append((ev.problem, ev.n, *arrays, float(rho0)))
        return real(ev, z0, p, rate0, q0, rho0)

    newton._newton_one = recording
    try:
        for s, t, vt, T, _p1 in cases2:
            p1 = cptd.solve_problem1(s, t, vt, ipopt=False)
            cptd.solve_problem2(s, t, vt, T, min_time=p1, ipopt=False,
                                max_starts=bp.DECISION_STARTS)  # fmt: skip
        for s, c, r, vt in cases3:
            cptd.solve_problem3(s, c, r, vt, 0, ipopt=False)
    finally:
        newton._newton_one = real
    return calls


def replay(call, chunked: bool):
    problem, n, z0, p, rate0, q0, rho0 = call
    newton.FAST_CHUNKS = chunked
    ev = newton.kkt_function(problem, n)
    t0 = time.thread_time()
    z, f, ok = newton._newton_one(ev, z0, p, rate0, q0, rho0)
    return time.thread_time() - t0, (np.array(z), float(f), bool(ok))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--cases", type=int, default=500)
    parser.add_argument("--problem3-cases", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunks", default=str(newton.CHUNK_STEPS),
                        help="chunk lengths, comma-separated (default: the module's)")  # fmt: skip
    args = parser.parse_args()
    compiled.install()
    cptd.warm_up(ipopt=False)
    lengths = [int(x) for x in args.chunks.split(",")]
    rng = np.random.default_rng(args.seed)
    calls = record(args.cases, args.problem3_cases, rng)
    print(f"== Newton's loop: {len(calls)} Newton starts recorded from {args.cases} Problem 2 and "
          f"{args.problem3_cases} Problem 3 whole-range cases (and their Problem 1 pairs), "
          f"replayed; CPU per call, median of {args.repeats}")  # fmt: skip
    saved = newton.CHUNK_STEPS
    try:
        for length in lengths:
            if length != newton.CHUNK_STEPS:
                newton.CHUNK_STEPS = length
                newton._build_kkt.cache_clear()
                newton._built.clear()
                newton.use_compiler(newton._compiler)
            for problem, n in {(c[0], c[1]) for c in calls}:  # built (and compiled) first
                newton.kkt_function(problem, n)
            report(calls, args.repeats, length)
    finally:
        newton.CHUNK_STEPS = saved
        newton.FAST_CHUNKS = True


def report(calls, repeats: int, length: int) -> None:
    times = {False: [], True: []}
    outs = {}
    for i, call in enumerate(calls):
        per = {False: [], True: []}
        for _ in range(repeats):
            for mode in (False, True):
                dt, out = replay(call, mode)
                per[mode].append(dt)
                outs[i, mode] = out
        for mode in (False, True):
            times[mode].append(statistics.median(per[mode]))
    print(f"\n-- chunk of {length} steps")
    print(f"{'problem':>7} {'calls':>6} {'z differs':>9} {'max |dz|':>9} {'f differs':>9} "
          f"{'ok differs':>10} {'ok':>5} {'step us':>8} {'chunk us':>8} {'ratio':>6} "
          f"{'sum ratio':>9}")  # fmt: skip
    for problem in (1, 2, 3):
        idx = [i for i, c in enumerate(calls) if c[0] == problem]
        if not idx:
            continue
        zd = fd = okd = 0
        dmax = 0.0
        for i in idx:
            (za, fa, oa), (zb, fb, ob) = outs[i, False], outs[i, True]
            if za.tobytes() != zb.tobytes():
                zd += 1
                with np.errstate(invalid="ignore"):
                    dmax = max(dmax, float(np.nanmax(np.abs(za - zb))))
            fd += not (fa == fb or (np.isnan(fa) and np.isnan(fb)))
            okd += oa != ob
        old = np.array([times[False][i] for i in idx]) * 1e6
        new = np.array([times[True][i] for i in idx]) * 1e6
        ratio = old / np.maximum(new, 1e-9)
        print(
            f"{'P' + str(problem):>7} {len(idx):>6} {zd:>9} {dmax:>9.2g} {fd:>9} {okd:>10} "
            f"{sum(outs[i, True][2] for i in idx):>5} {np.median(old):>8.1f} "
            f"{np.median(new):>8.1f} {np.median(ratio):>6.2f} {old.sum() / new.sum():>9.2f}"
        )


if __name__ == "__main__":
    main()
