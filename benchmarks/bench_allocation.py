"""Beyond the paper: the paper's greedy allocation (Section III-C) against the best schedule and
against the schedule-search policy (`planner.allocation: schedule-search`).

Three parts, each printing a table and a summary:

* ``--instances N`` (default 100): small seeded instances (3-7 vehicles, 2-6 targets, m_j 1-3)
  scored in the abstract engagement model of :mod:`planners.schedule` (docs/planners.md, "The
  engagement model"): the greedy (steps 2-6 at the start and after every engagement, over the
  free vehicles), the schedule-search policy at time 0, and the exhaustive optimum (branch and
  bound over all schedules). Also the policy run as it flies, re-deciding over the free vehicles
  at every engagement ("closed loop").
* ``--flown N``: N random scenarios (`sitl-bridge scenario random`, seeds 0..N-1) at each of
  ``--sizes`` (default 5x10,10x15), flown on the kinematic backend with both policies one after
  the other in this run: totals, ratio, spreads, every target engaged, largest decision.
* ``--decisions``: the policy's own time (one core) at the first decision of random scenarios
  at 5x10, 10x15 and 30x40 (the largest decision is the first, with every vehicle free).

    python benchmarks/bench_allocation.py [--instances 100] [--flown 0] [--decisions]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np

from planners import schedule
from planners.allocation import TargetNow, VehicleNow, min_time_matrix
from planners.model import TYPE1, TYPE2, State, compass_deg_to_theta

SMALL_VEHICLES = (3, 7)
SMALL_TARGETS = (2, 6)
SMALL_REQUIRED = (1, 3)


def instance(rng: np.random.Generator):
    """One small instance: vehicles within 6 km of the origin at 135 m/s, targets within 12 km."""
    n_v = int(rng.integers(SMALL_VEHICLES[0], SMALL_VEHICLES[1] + 1))
    n_t = int(rng.integers(SMALL_TARGETS[0], SMALL_TARGETS[1] + 1))
    types = [(TYPE1, TYPE2)[int(rng.integers(0, 2))] for _ in range(n_v)]
    vehicles = [
        VehicleNow(
            i + 1,
            types[i],
            State(
                rng.uniform(-6000, 6000),
                rng.uniform(-6000, 6000),
                rng.uniform(-math.pi, math.pi),
                135.0,
            ),
        )
        for i in range(n_v)
    ]
    targets = [
        TargetNow(
            j + 1,
            rng.uniform(-12000, 12000),
            rng.uniform(-12000, 12000),
            int(rng.integers(SMALL_REQUIRED[0], SMALL_REQUIRED[1] + 1)),
        )
        for j in range(n_t)
    ]
    return vehicles, targets


def build_model(vehicles, targets) -> schedule.Model:
    """The model of a decision at time 0: step (i)'s matrix (Problem 1 from every vehicle to
    every target) and its paths' arrival headings."""
    times, pieces = min_time_matrix(vehicles, targets, with_plans=True)
    heads = schedule.arrival_headings(vehicles, pieces, times, targets)
    return schedule.model_from_matrix(times, heads, [(v.vehicle, v.vtype) for v in vehicles],
                                      targets)  # fmt: skip


def _legs_from(model: schedule.Model, i: int, j: int, heading: float):
    """Vehicle ``i``'s legs to every target from target ``j``, arrived there with ``heading``."""
    vt = model.vehicles[i].vtype
    x, y = model.xy[j]
    rows = [
        schedule.dubins_leg(x, y, heading, vt.v_max_mps, vt.turn_rate_max_rps, *model.xy[q])
        for q in range(len(model.targets))
    ]
    return [r[0] for r in rows], [r[1] for r in rows]


def closed_loop(model: schedule.Model, policy) -> float:
    """The total time when ``policy`` (model -> plan) decides at the start and after every
    engagement over the vehicles free then (the others: busy until their engagement), as the
    strategy does, committing only the first wave of its schedule each time; a vehicle told
    to wait flies to that target and waits there (as the strategy's loiter does)."""
    n = model.n
    free = list(model.free)
    first = [list(r) for r in model.first]
    first_h = [list(r) for r in model.first_h]
    open_t = list(range(len(model.targets)))
    pending: list[tuple[float, int, tuple[int, ...]]] = []
    busy: set[int] = set()
    makespan = 0.0
    t_now = 0.0
    while open_t:
        # a vehicle that waited is told to go now: it leaves no earlier than now
        free = [f if i in busy else max(f, t_now) for i, f in enumerate(free)]
        sub = schedule.Model(
            [
                schedule.ModelVehicle(
                    i,
                    model.vehicles[i].vtype,
                    free[i],
                    tuple(first[i][j] for j in open_t),
                    tuple(first_h[i][j] for j in open_t),
                )
                for i in range(n)
            ],
            [model.targets[j] for j in open_t],
        )
        idle = [i for i in range(n) if i not in busy]
        plan = policy(sub)
        alloc = schedule.first_wave(sub, plan, idle)
        for a in alloc.assignments:
            k = next(q for q, tg in enumerate(sub.targets) if tg.target == a.target)
            j = next(q for q, tg in enumerate(model.targets) if tg.target == a.target)
            legs = [sub.leg(i, -1, 0.0, k) for i in a.vehicles]
            t = max(free[i] + lg[0] for i, lg in zip(a.vehicles, legs, strict=True))
            pending.append((t, j, a.vehicles))
            for i, lg in zip(a.vehicles, legs, strict=True):
                busy.add(i)
                first[i], first_h[i] = _legs_from(model, i, j, lg[1])
                free[i] = t
            open_t.remove(j)
        for i, target in alloc.loiter:
            # a vehicle told to wait flies to that target and waits there
            k = next(q for q, tg in enumerate(sub.targets) if tg.target == target)
            j = next(q for q, tg in enumerate(model.targets) if tg.target == target)
            leg_s, heading = sub.leg(i, -1, 0.0, k)
            free[i] += leg_s
            first[i], first_h[i] = _legs_from(model, i, j, heading)
        if not pending:
            return math.inf
        pending.sort()
        t, j, members = pending.pop(0)
        busy.difference_update(members)
        makespan = max(makespan, t)
        t_now = t
    while pending:
        makespan = max(makespan, pending.pop()[0])
    return makespan


def small(n_instances: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    print(
        f"{'#':>3} {'veh':>3} {'tgt':>3} {'greedy s':>9} {'policy s':>9} {'best s':>9} "
        f"{'greedy gap %':>12} {'policy gap %':>12} {'closed loop s':>13} {'policy ms':>9} "
        f"{'b&b s':>6}"
    )
    rows = []
    for k in range(n_instances):
        vehicles, targets = instance(rng)
        model = build_model(vehicles, targets)
        g = model.total_s(schedule.greedy_plan(model))
        model._legs.clear()
        t0 = time.process_time()
        p = model.total_s(schedule.search_plan(model))
        dt = time.process_time() - t0
        t0 = time.process_time()
        opt = schedule.optimal_plan(model, g + 1e-6)
        dt_opt = time.process_time() - t0
        b = opt[0] if opt is not None else g
        loop = closed_loop(model, schedule.ScheduleSearch().plan)
        loop_g = closed_loop(model, schedule.greedy_plan)
        rows.append((g, p, b, loop, loop_g, dt))
        print(
            f"{k:>3} {len(vehicles):>3} {len(targets):>3} {g:>9.1f} {p:>9.1f} {b:>9.1f} "
            f"{100 * (g - b) / b:>12.2f} {100 * (p - b) / b:>12.2f} {loop:>13.1f} "
            f"{1e3 * dt:>9.2f} {dt_opt:>6.2f}",
            flush=True,
        )
    n = len(rows)
    gaps_g = [100 * (g - b) / b for g, _, b, *_ in rows]
    gaps_p = [100 * (p - b) / b for _, p, b, *_ in rows]
    print(
        f"greedy: optimal in {sum(x < 1e-6 for x in gaps_g)} of {n}, within 2 % in "
        f"{sum(x <= 2.0 for x in gaps_g)}, gap median {statistics.median(gaps_g):.2f} %, "
        f"mean {statistics.mean(gaps_g):.2f} %, max {max(gaps_g):.2f} %"
    )
    print(
        f"schedule-search: optimal in {sum(x < 1e-6 for x in gaps_p)} of {n}, within 2 % in "
        f"{sum(x <= 2.0 for x in gaps_p)}, gap median {statistics.median(gaps_p):.2f} %, "
        f"mean {statistics.mean(gaps_p):.2f} %, max {max(gaps_p):.2f} %; worse than the greedy "
        f"in {sum(p > g + 1e-9 for g, p, *_ in rows)}; policy time median "
        f"{1e3 * statistics.median(r[5] for r in rows):.2f} ms, "
        f"max {1e3 * max(r[5] for r in rows):.2f} ms (CPU time)"
    )
    ratio = [lp / lg for *_, lp, lg, _ in rows]
    print(
        f"closed loop (re-deciding at every engagement): schedule-search / greedy median "
        f"{statistics.median(ratio):.4f}, worst {max(ratio):.4f}, worse than the greedy in "
        f"{sum(r > 1 + 1e-9 for r in ratio)} of {n}"
    )


def _with_policy(text: str, policy: str) -> str:
    import yaml

    doc = yaml.safe_load(text)
    doc.setdefault("planner", {})["allocation"] = policy
    return yaml.safe_dump(doc, sort_keys=False)


class _Meter:
    """Wraps the strategy's decision and its allocation call to measure, per run, the CPU time
    (this thread's) of the largest decision and of the largest allocation alone, and how many
    schedule-search decisions the CPU-time deadline cut."""

    def __init__(self) -> None:
        from planners import strategy

        self.reset()
        real_decide, real_paper = strategy.Strategy._allocate, strategy.allocate
        real_search, real_plan = schedule.allocate_by_search, schedule.ScheduleSearch.plan
        real_batch = strategy.run_control_batch
        meter = self

        def batch(tasks):
            sols = real_batch(tasks)
            for tk, sol in zip(tasks, sols, strict=True):
                if tk.problem in (1, 2):  # a decision's group members (replans go elsewhere)
                    t_min = tk.min_time.time_s if tk.min_time is not None else None
                    meter.solves[(tk.vehicle, round(tk.t0_s, 6))] = (
                        tk.problem,
                        sol.status,
                        tk.time_s,
                        t_min,
                    )
            return sols

        def timed(fn, field):
            def inner(*a, **k):
                t0 = time.thread_time()
                try:
                    return fn(*a, **k)
                finally:
                    setattr(meter, field, max(getattr(meter, field), time.thread_time() - t0))

            return inner

        def plan(self_, model, deadline=None):
            out = real_plan(self_, model, deadline)
            meter.searches += 1
            meter.cut = self_.deadline_hits
            return out

        strategy.Strategy._allocate = timed(real_decide, "decision_cpu_s")
        strategy.allocate = timed(real_paper, "policy_cpu_s")
        schedule.allocate_by_search = timed(real_search, "policy_cpu_s")
        schedule.ScheduleSearch.plan = plan
        strategy.run_control_batch = batch

    def reset(self) -> None:
        self.decision_cpu_s = self.policy_cpu_s = 0.0
        self.searches = self.cut = 0
        self.solves: dict[tuple[int, float], tuple] = {}  # (vehicle, t0) -> problem, status..


def _members(r, a, meter: _Meter) -> list[dict]:
    """Each member of an attempt at its decision: the problem it solved (1: the slowest, 2:
    the others), how (Problem 2 'optimal' or the verified 'feasible' plan), its slack (the
    group's time over its own minimum time) and whether it came from a loiter circle."""
    loitered = {v for d in r.decisions if d.time_s < a.assigned_at_s + 1e-6 for v, _ in d.loiter}
    out = []
    for v in a.vehicles:
        problem, status, time_s, t_min = meter.solves.get((v, round(a.assigned_at_s, 6)),
                                                          (None, None, None, None))  # fmt: skip
        slack = time_s / t_min if problem == 2 and t_min else 1.0
        out.append({"vehicle": v, "problem": problem, "status": status, "slack": slack,
                    "from_loiter": v in loitered})  # fmt: skip
    return out


def _row_json(r, policy: str, seed: int, size: str, meter: _Meter) -> dict:
    """One flown run as a JSON line: totals, spreads, misses, decision times, every attempt."""
    return {
        "size": size, "seed": seed, "policy": policy, "backend": r.backend, "link": r.link,
        "total_s": r.total_time_s, "all_engaged": r.all_engaged,
        "max_decision_s": r.max_decision_compute_s, "max_decision_cpu_s": meter.decision_cpu_s,
        "max_policy_cpu_s": meter.policy_cpu_s, "searches": meter.searches,
        "deadline_cut": meter.cut, "wall_s": r.wall_s,
        "attempts": [
            {"target": a.target, "vehicles": list(a.vehicles), "assigned_at_s": a.assigned_at_s,
             "planned_arrival_s": a.planned_arrival_s, "spread_s": a.spread_s,
             "engaged": a.engaged, "arrivals_s": dict(a.arrivals_s), "miss_m": dict(a.miss_m),
             "members": _members(r, a, meter)}
            for a in r.attempts
        ],
    }  # fmt: skip


def flown(
    n: int,
    sizes: list[tuple[int, int]],
    backend: str = "kinematic",
    first_seed: int = 0,
    jsonl: str | None = None,
) -> None:
    from sitl_bridge.runner import run
    from sitl_bridge.scenario import parse_scenario
    from sitl_bridge.scenario_gen import random_scenario

    meter = _Meter()
    for nv, nt in sizes:
        print(f"--- {nv} x {nt}, {backend}: paper | schedule-search (decision: largest, CPU s)")
        print(
            f"{'seed':>4} {'paper s':>8} {'search s':>8} {'ratio':>6} {'spread p':>8} "
            f"{'spread s':>8} {'miss p':>7} {'miss s':>7} {'engaged':>7} {'maxdec p':>8} "
            f"{'maxdec s':>8} {'policy p':>8} {'policy s':>8} {'failed':>6} {'cut':>5}"
        )
        rows = []
        for seed in range(first_seed, first_seed + n):
            text = random_scenario(nv, nt, seed=seed)
            out = []
            for policy in ("paper", "schedule-search"):
                sc = parse_scenario(_with_policy(text, policy), f"random-{nv}x{nt}-{seed}")
                meter.reset()
                r = run(sc, backend)
                eng = [a for a in r.attempts if a.engaged and a.spread_s is not None]
                out.append(
                    (r.total_time_s, max((a.spread_s for a in eng), default=0.0),
                     max((m for a in eng for _, m in a.miss_m), default=0.0), r.all_engaged,
                     meter.decision_cpu_s, meter.policy_cpu_s,
                     sum(not a.engaged for a in r.attempts), meter.cut, meter.searches)
                )  # fmt: skip
                if jsonl:
                    with open(jsonl, "a") as f:
                        row = _row_json(r, policy, seed, f"{nv}x{nt}", meter)
                        f.write(json.dumps(row) + "\n")
            (tp, sp, mp, ep, dp, pp, fp, _, _), (ts, ss, ms, es, ds, ps, fs, cut, ns) = out
            ratio = ts / tp if tp and ts else math.nan
            rows.append((tp, ts, ratio, sp, ss, ep, es, dp, ds, mp, ms, pp, ps, fp, fs, cut, ns))
            print(
                f"{seed:>4} {tp or math.nan:>8.1f} {ts or math.nan:>8.1f} {ratio:>6.3f} "
                f"{sp:>8.4f} {ss:>8.4f} {mp:>7.2f} {ms:>7.2f} {str(ep)[0]}/{str(es)[0]:>5} "
                f"{dp:>8.4f} {ds:>8.4f} {pp:>8.4f} {ps:>8.4f} {fp:>2}/{fs:<3} {cut:>2}/{ns:<2}",
                flush=True,
            )
        _summary(nv, nt, rows)


def _summary(nv: int, nt: int, rows: list) -> None:
    med = statistics.median
    ratios = [r[2] for r in rows if not math.isnan(r[2])]
    print(
        f"{nv} x {nt}: {len(rows)} scenarios; all engaged: paper {sum(r[5] for r in rows)}, "
        f"schedule-search {sum(r[6] for r in rows)}; failed attempts paper "
        f"{sum(r[13] for r in rows)}, search {sum(r[14] for r in rows)}; total time median "
        f"paper {med(r[0] for r in rows if r[0]):.1f} s, search "
        f"{med(r[1] for r in rows if r[1]):.1f} s; ratio (search / paper) median "
        f"{med(ratios):.4f}, best {min(ratios):.4f}, worst {max(ratios):.4f}, longer in "
        f"{sum(x > 1 for x in ratios)}; worst spread paper {max(r[3] for r in rows):.4f} s, "
        f"search {max(r[4] for r in rows):.4f} s; median worst spread paper "
        f"{med(r[3] for r in rows):.4f} s, search {med(r[4] for r in rows):.4f} s; larger with "
        f"search in {sum(r[4] > r[3] for r in rows)}; worst miss paper "
        f"{max(r[9] for r in rows):.2f} m, search {max(r[10] for r in rows):.2f} m; largest "
        f"decision (CPU) <= 0.019 s: paper {sum(r[7] <= 0.019 for r in rows)}, search "
        f"{sum(r[8] <= 0.019 for r in rows)} of {len(rows)} (median {med(r[7] for r in rows):.4f}"
        f" / {med(r[8] for r in rows):.4f} s, max {max(r[7] for r in rows):.4f} / "
        f"{max(r[8] for r in rows):.4f} s); the allocation alone, largest: median "
        f"{1e3 * med(r[11] for r in rows):.2f} / {1e3 * med(r[12] for r in rows):.2f} ms, max "
        f"{1e3 * max(r[11] for r in rows):.2f} / {1e3 * max(r[12] for r in rows):.2f} ms; "
        f"search decisions cut by the deadline {sum(r[15] for r in rows)} of "
        f"{sum(r[16] for r in rows)}",
        flush=True,
    )


def spreads(files: list[str]) -> None:
    """``--spreads FILE...``: where the spreads of flown runs (``--jsonl``) come from, by
    policy: the attempts of groups (two or more members) by how their members started
    (a Problem 2 that ended as the verified feasible plan, a member from a loiter circle, the
    largest slack), with the spreads of each kind."""
    rows = []
    for name in files:
        with open(name) as f:
            rows += [json.loads(line) for line in f]
    for policy in ("paper", "schedule-search"):
        atts = [a for r in rows if r["policy"] == policy for a in r["attempts"]
                if a["engaged"] and len(a["vehicles"]) > 1 and "members" in a]  # fmt: skip
        if not atts:
            continue
        kinds = {
            "all groups": lambda a: True,
            "a feasible Problem 2": lambda a: any(m["status"] == "feasible" for m in a["members"]),
            "Problem 2 all optimal": lambda a: all(m["status"] != "feasible" for m in a["members"]),
            "a member from a loiter circle": lambda a: any(m["from_loiter"] for m in a["members"]),
            "none from a loiter circle": lambda a: not any(m["from_loiter"] for m in a["members"]),
            "slack >= 1.3": lambda a: max(m["slack"] for m in a["members"]) >= 1.3,
            "slack >= 2": lambda a: max(m["slack"] for m in a["members"]) >= 2.0,
        }
        print(f"{policy}: {len(atts)} group attempts in {sum(r['policy'] == policy for r in rows)}"
              " runs")  # fmt: skip
        for name, test in kinds.items():
            sp = sorted(a["spread_s"] for a in atts if test(a))
            if sp:
                print(f"  {name:<30} {len(sp):>4} ({100 * len(sp) / len(atts):3.0f} %): spread "
                      f"median {statistics.median(sp):.4f} s, p90 "
                      f"{sp[int(0.9 * (len(sp) - 1))]:.4f} s, max {sp[-1]:.4f} s")  # fmt: skip


def decisions(n: int) -> None:
    from sitl_bridge.scenario import parse_scenario
    from sitl_bridge.scenario_gen import random_scenario

    for nv, nt in ((5, 10), (10, 15), (30, 40)):
        alloc_s, search_s, cut, loss = [], [], 0, []
        for seed in range(n):
            sc = parse_scenario(random_scenario(nv, nt, seed=seed), "r")
            vehicles = [
                VehicleNow(v.id, sc.vehicle_type(v), State(v.x_m, v.y_m,
                           compass_deg_to_theta(v.heading_deg), v.speed_mps))
                for v in sc.vehicles
            ]  # fmt: skip
            targets = [TargetNow(t.id, t.x_m, t.y_m, t.required) for t in sc.targets]
            times, pieces = min_time_matrix(vehicles, targets, with_plans=True)
            best_a, best_s = math.inf, math.inf
            for _ in range(3):  # the least of 3 (the machine is shared)
                t0 = time.process_time()
                from planners.allocation import allocate

                allocate(times, [v.vehicle for v in vehicles], targets)
                t1 = time.process_time()
                heads = schedule.arrival_headings(vehicles, pieces, times, targets)
                memory = schedule.ScheduleSearch()
                schedule.allocate_by_search(
                    times, heads, [(v.vehicle, v.vtype) for v in vehicles], targets,
                    memory=memory,
                )  # fmt: skip
                t2 = time.process_time()
                cut += memory.deadline_hits
                best_a, best_s = min(best_a, t1 - t0), min(best_s, t2 - t1)
                # what a cut cost: the model's total of this schedule against the uncut one's
                model = schedule.model_from_matrix(
                    times, heads, [(v.vehicle, v.vtype) for v in vehicles], targets
                )
                got = model.total_s(memory._seed(model))  # the schedule it chose
                free = model.total_s(schedule.ScheduleSearch(budget_s=math.inf).plan(model))
                loss.append(got / free)
            alloc_s.append(best_a)
            search_s.append(best_s)
        print(
            f"{nv} x {nt}, first decision, {n} scenarios: paper's allocate median "
            f"{1e3 * statistics.median(alloc_s):.2f} ms, max {1e3 * max(alloc_s):.2f} ms; "
            f"schedule-search median {1e3 * statistics.median(search_s):.2f} ms, max "
            f"{1e3 * max(search_s):.2f} ms (with the arrival headings; budget "
            f"{1e3 * schedule.budget_s(nv, nt):.0f} ms, cut by it in {cut} of {3 * n}; model "
            f"total / uncut's: median {statistics.median(loss):.4f}, worst {max(loss):.4f})",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=100, help="small instances (0: none)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--flown", type=int, default=0, help="random scenarios per size")
    parser.add_argument("--sizes", default="5x10,10x15")
    parser.add_argument("--backend", default="kinematic", help="for --flown: kinematic, jsbsim")
    parser.add_argument("--first-seed", type=int, default=0, help="for --flown")
    parser.add_argument("--jsonl", help="for --flown: append every run (attempts too) here")
    parser.add_argument("--spreads", nargs="+", metavar="FILE", help="analyse --jsonl files")
    parser.add_argument("--decisions", type=int, default=0, help="scenarios per size")
    args = parser.parse_args()
    if args.instances:
        small(args.instances, args.seed)
    if args.flown:
        sizes = [tuple(int(a) for a in s.split("x")) for s in args.sizes.split(",")]
        flown(args.flown, sizes, args.backend, args.first_seed, args.jsonl)
    if args.decisions:
        decisions(args.decisions)
    if args.spreads:
        spreads(args.spreads)


if __name__ == "__main__":
    main()
