"""The paper's figure of merit, "the largest time required to compute vehicle control actions",
for examples 1-3 and a seeded random scenario of 30 vehicles and 40 targets (``random30x40``)
on the kinematic backend, with plain map (one core) and with a process pool (both cores), side
by side in one run; plus total time and worst spread beside the paper's.

    python benchmarks/bench_decisions.py [--repeats 3] [--scenarios example1,example2]

Distribution mode (issue 16): scenarios nobody tuned for, each flown through the CLI
(``sitl-bridge run --workers 1``, kinematic, direct link: one core, as the goals are stated, and
every solve in the measured process) in a fresh process, the code under test and the
code before it (``--before DIR``, e.g. main's checkout, put first on PYTHONPATH) alternated
scenario by scenario in the same run:

    python benchmarks/bench_decisions.py --distribution [--per-size 10] [--before /work/main]

Scenarios come from ``sitl-bridge scenario random`` at 5x10, 10x15, 20x25 and 30x40 (m_j 1-4,
fewer at 30x40), each seed's placement then varied in turn: as drawn, clustered (targets
pulled to 0.4 of their distance), spread out (pushed to 2x), behind (every vehicle heading
away from the targets) and close (targets at 0.25 of their distance, among the vehicles).
Each run reports its largest decision (wall time, the paper's figure; and the thread's CPU
time, which a loaded machine inflates less), its first decision against the same decision made
again in that process once warm (a run cut at 0.1 s), the IPOPT solves inside decisions and
replans (counted by wrapping the NLP solver in the measuring process), anything built during
the run, its total time and worst spread.

Replay mode (issue 16, tracing where a decision's time goes): each scenario is flown once in a
fresh process per code (``--before DIR`` beside the code under test, alternated), every
decision captured (a deep copy of the strategy and its telemetry just before it decides) and
then made again ``--repeats`` times from that copy, timed by the thread's CPU time, with the
stages inside it timed too: step (i) (the Problem 1 matrix; of it, the closed form and the
pairs it does not settle), the allocation (steps 2-6), step (iii) (of it, Problem 2 for the
members and Problem 3 for the loiterers) and the rest (Python around them). The same inputs
for both codes, so the ratios are the code's, not the load's:

    python benchmarks/bench_decisions.py --replay [example1,example2,example3] [--before DIR]
    python benchmarks/bench_decisions.py --replay random --sizes 5x10,10x15 --per-size 10
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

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


SIZES = ((5, 10), (10, 15), (20, 25), (30, 40))
PLACEMENTS = ("drawn", "clustered", "spread", "behind", "close")


def place(text: str, placement: str) -> str:
    """A random scenario's text with its placement varied (see the module's docstring)."""
    doc = yaml.safe_load(text)
    scale = {"clustered": 0.4, "spread": 2.0, "close": 0.25}.get(placement)
    if scale is not None:
        for t in doc["targets"]:
            t["x_m"], t["y_m"] = round(t["x_m"] * scale, 1), round(t["y_m"] * scale, 1)
    if placement == "behind":
        cx = statistics.fmean(t["x_m"] for t in doc["targets"])
        cy = statistics.fmean(t["y_m"] for t in doc["targets"])
        for v in doc["vehicles"]:  # compass heading from the targets' centre to the vehicle
            hdg = math.degrees(math.atan2(v["x_m"] - cx, v["y_m"] - cy)) % 360.0
            v["heading_deg"] = round(hdg, 1)
    doc["name"] = f"{doc['name']}-{placement}"
    return yaml.safe_dump(doc, sort_keys=False)


def one_run(scenario: str, out: str) -> None:
    """``--one``: fly ``scenario`` through the CLI in this (fresh) process, measuring, and print
    one JSON line. Works on the code before issue 16 too (it only wraps names both have)."""
    import io
    from contextlib import redirect_stdout

    import casadi as ca

    from planners import newton, nlp, strategy
    from sitl_bridge import cli

    state = {"in": "", "ipopt": {"decision": 0, "replan": 0}, "builds": 0, "decisions": [],
             "cpu": []}  # fmt: skip
    # (named _default_nlp before issue 18 made the planners' shared names public)
    solver_name = "default_nlp" if hasattr(nlp, "default_nlp") else "_default_nlp"
    real_solver = getattr(nlp, solver_name)

    class Counted:
        def __init__(self, solver):
            self.solver = solver

        def __call__(self, *a, **k):
            if state["in"]:
                state["ipopt"][state["in"]] += 1
            return self.solver(*a, **k)

        def stats(self):
            return self.solver.stats()

    setattr(nlp, solver_name, lambda *a, **k: Counted(real_solver(*a, **k)))
    real_nlpsol, real_ev = ca.nlpsol, newton._Evaluator.__init__

    def nlpsol(*a, **k):
        state["builds"] += bool(state["in"])
        return real_nlpsol(*a, **k)

    def ev_init(self, *a, **k):
        state["builds"] += bool(state["in"])
        real_ev(self, *a, **k)

    ca.nlpsol, newton._Evaluator.__init__ = nlpsol, ev_init
    allocate, resolve = strategy.Strategy._allocate, strategy.Strategy._resolve_member

    def wrapped(kind, fn):
        def inner(self, *a, **k):
            state["in"], n, cpu0 = kind, len(self.decisions), time.thread_time()
            try:
                return fn(self, *a, **k)
            finally:
                state["in"] = ""
                if len(self.decisions) > n:
                    state["decisions"].append(self.decisions[-1].compute_s)
                    state["cpu"].append(time.thread_time() - cpu0)

        return inner

    strategy.Strategy._allocate = wrapped("decision", allocate)
    strategy.Strategy._resolve_member = wrapped("replan", resolve)
    with redirect_stdout(io.StringIO()):
        rc = cli.main(["run", scenario, "--out", out, "--no-plot", "--workers", "1"])
    # the same first decision again, warm (this process has run it once): a fresh process
    # should be as fast
    from dataclasses import replace

    from sitl_bridge.runner import run
    from sitl_bridge.scenario import load_scenario

    decisions, cpu, ipopt = list(state["decisions"]), list(state["cpu"]), dict(state["ipopt"])
    sc = load_scenario(scenario)
    again = run(replace(sc, planner=replace(sc.planner, max_time_s=0.1)))
    warm_first = again.decisions[0].compute_s if again.decisions else None
    summary = json.loads((Path(out) / "summary.json").read_text())
    engaged = [e for e in summary["engagements"] if e["engaged"]]
    print(json.dumps({
        "rc": rc, "max_decision_s": summary["max_decision_compute_s"],
        "decisions_s": decisions, "max_decision_cpu_s": max(cpu, default=0.0),
        "first_warm_s": warm_first,
        "ipopt": ipopt, "builds": state["builds"],
        "all_engaged": summary["all_engaged"], "total_s": summary["total_time_s"],
        "spread_s": max((e["spread_s"] for e in engaged), default=None),
    }))  # fmt: skip


def _fresh_run(code: str, scenario: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=code)
    cmd = [sys.executable, __file__, "--one", str(scenario), "--out", str(out)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode or not lines:
        raise SystemExit(f"{scenario} with {code}: {res.stderr[-2000:]}")
    return json.loads(lines[-1])


def distribution(
    per_size: int, before: str | None, seed0: int, sizes=SIZES, verbose: bool = False
) -> None:
    """The distribution mode (see the module's docstring)."""
    codes = {"after": str(ROOT)}
    if before:
        codes["before"] = before
    print(f"== distribution: {per_size} scenarios a size (30x40: {max(2, per_size // 3)}), "
          f"placements {', '.join(PLACEMENTS)} in turn; fresh CLI processes; "
          f"codes: {codes}")  # fmt: skip
    head = (f"{'size':>6} {'code':>6} {'n':>3} {'max decision s: median':>23} {'p95':>7} "
            f"{'max':>7} {'<=0.019':>8} {'first: fresh/warm':>12} {'IPOPT dec/rep':>14} "
            f"{'builds':>7} {'engaged':>8} {'total s med':>12} {'spread max':>11}")  # fmt: skip
    print(head)
    with tempfile.TemporaryDirectory() as tmp:
        by_size: dict[tuple[int, int], list[tuple[str, Path]]] = {}
        for m, q, placement, path in random_scenarios(sizes, per_size, seed0, tmp):
            by_size.setdefault((m, q), []).append((placement, path))
        for (m, q), scenarios in by_size.items():
            n = len(scenarios)
            rows: dict[str, list[dict]] = {c: [] for c in codes}
            for k, (placement, path) in enumerate(scenarios):
                for c, code in codes.items():  # alternated: drift hits both alike
                    r = _fresh_run(code, path, Path(tmp) / f"out-{c}-{m}-{k}")
                    rows[c].append(r)
                    if verbose:
                        print(f"   {path.stem} {placement:>9} {c:>6}: "
                              f"largest {r['max_decision_s']:.4f} s (CPU "
                              f"{r['max_decision_cpu_s']:.4f} s), first "
                              f"{r['decisions_s'][0] if r['decisions_s'] else 0:.4f} s (warm "
                              f"{r['first_warm_s'] or 0:.4f} s), IPOPT "
                              f"{r['ipopt']['decision']}/{r['ipopt']['replan']}, builds "
                              f"{r['builds']}, engaged {r['all_engaged']}, total "
                              f"{r['total_s']}, spread {r['spread_s']}", flush=True)  # fmt: skip
            for c, rs in rows.items():
                mx = np.array([r["max_decision_s"] for r in rs])
                cpu = np.array([r["max_decision_cpu_s"] for r in rs])
                firsts = [r["decisions_s"][0] / r["first_warm_s"] for r in rs
                          if r["decisions_s"] and r.get("first_warm_s")]  # fmt: skip
                first = f"{statistics.median(firsts):.2f}" if firsts else "-"
                totals = [r["total_s"] for r in rs if r["total_s"] is not None]
                spreads = [r["spread_s"] for r in rs if r["spread_s"] is not None]
                print(f"{m}x{q:<3} {c:>6} {len(rs):>3} {np.median(mx):>23.4f} "
                      f"{np.percentile(mx, 95):>7.4f} {mx.max():>7.4f} "
                      f"{int((mx <= 0.019).sum()):>4}/{len(rs):<3} {first:>12} "
                      f"{sum(r['ipopt']['decision'] for r in rs):>7}/"
                      f"{sum(r['ipopt']['replan'] for r in rs):<6} "
                      f"{sum(r['builds'] for r in rs):>7} "
                      f"{sum(r['all_engaged'] for r in rs):>4}/{len(rs):<3} "
                      f"{statistics.median(totals) if totals else float('nan'):>12.2f} "
                      f"{max(spreads, default=float('nan')):>11.4f}   CPU: median "
                      f"{np.median(cpu):.4f}, p95 {np.percentile(cpu, 95):.4f}, max "
                      f"{cpu.max():.4f}", flush=True)  # fmt: skip
            if "before" in rows:
                same = sum(
                    a["all_engaged"] >= b["all_engaged"]
                    for a, b in zip(rows["after"], rows["before"], strict=True)
                )
                ratio = _ratio(rows, "total_s")
                print(f"{'':>6} engaged no worse than before in {same}/{n}; totals after/"
                      f"before (median ratio): {ratio:.4f}", flush=True)  # fmt: skip


STAGES = (("strategy", "min_time_matrix"), ("cptd", "closed_form_min_time"),
          ("cptd", "solve_problem1"), ("strategy", "allocate"),
          ("strategy", "run_control_batch"), ("cptd", "solve_problem2_batch"),
          ("cptd", "solve_problem3_batch"))  # fmt: skip


def one_replay(scenario: str, repeats: int) -> None:
    """``--one-replay``: fly ``scenario`` in this process capturing every decision, make each
    again ``repeats`` times from its copy (thread CPU time, per stage too), print one JSON
    line. Works on the code before issue 16 too (it only wraps names both have)."""
    import copy

    from planners import cptd, strategy
    from sitl_bridge import runner
    from sitl_bridge.scenario import load_scenario

    captured: list = []
    decide = strategy.Strategy._allocate

    def capture(self, states, t, events):
        captured.append(copy.deepcopy((self, states, t)))
        return decide(self, states, t, events)

    spent: dict[str, float] = {}

    def timed(name, fn):
        def inner(*a, **k):
            c0 = time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + time.thread_time() - c0

        return inner

    mods = {"strategy": strategy, "cptd": cptd}
    for mod, name in STAGES:
        setattr(mods[mod], name, timed(name, getattr(mods[mod], name)))
    path = Path(scenario)
    if not path.exists():
        path = ROOT / "scenarios" / f"{scenario}.yaml"
    sc = load_scenario(path)
    warm = getattr(runner, "warm_up", None) or runner._warm_solvers
    warm()
    runner.run(sc)  # a run before, as a warm process has had
    strategy.Strategy._allocate = capture
    result = runner.run(sc)
    strategy.Strategy._allocate = decide
    rows = []
    for strat, states, t in captured:
        cpu, stages, shape = [], [], None
        for _ in range(repeats):
            s2, st2 = copy.deepcopy((strat, states))
            spent.clear()
            c0 = time.thread_time()
            decide(s2, st2, t, [])
            cpu.append(time.thread_time() - c0)
            stages.append(dict(spent))
            if not s2.decisions:
                break  # nothing was decided: not a decision
        if not s2.decisions:
            continue
        d = s2.decisions[-1]
        shape = ([len(a[1]) for a in d.assignments], len(d.loiter))
        rows.append({
            "t": t, "cpu_s": statistics.median(cpu), "groups": shape[0], "loiter": shape[1],
            "stages": {n: statistics.median(x.get(n, 0.0) for x in stages) for _, n in STAGES},
        })  # fmt: skip
    spreads = [a.spread_s for a in result.attempts if a.engaged]
    print(json.dumps({"decisions": rows, "all_engaged": result.all_engaged,
                      "total_s": result.total_time_s,
                      "spread_s": max(spreads, default=None)}))  # fmt: skip


def _replay_run(code: str, scenario: str, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=code)
    cmd = [sys.executable, __file__, "--one-replay", scenario, "--repeats", str(repeats)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode or not lines:
        raise SystemExit(f"{scenario} with {code}: {res.stderr[-2000:]}")
    return json.loads(lines[-1])


def replay(names: list[str], before: str | None, repeats: int) -> None:
    """The replay mode (see the module's docstring)."""
    codes = {"after": str(ROOT)}
    if before:
        codes["before"] = before
    short = {"min_time_matrix": "P1 matrix", "closed_form_min_time": "closed form",
             "solve_problem1": "P1 pairs", "allocate": "allocation",
             "run_control_batch": "step iii", "solve_problem2_batch": "P2",
             "solve_problem3_batch": "P3"}  # fmt: skip
    print(f"== replay: each decision made {repeats} times from its captured copy, thread CPU "
          f"time (median of the repeats); codes {codes}")  # fmt: skip
    largest: dict[str, list[float]] = {c: [] for c in codes}
    sums: dict[str, list[float]] = {c: [] for c in codes}
    for name in names:
        got = {c: _replay_run(code, name, repeats) for c, code in codes.items()}
        for c, r in got.items():
            ds = r["decisions"]
            if not ds:
                continue
            top = max(ds, key=lambda d: d["cpu_s"])
            largest[c].append(top["cpu_s"])
            sums[c].append(sum(d["cpu_s"] for d in ds))
            st = top["stages"]
            rest = top["cpu_s"] - st["min_time_matrix"] - st["allocate"] - st["run_control_batch"]
            parts = ", ".join(f"{short[k]} {v:.4f}" for k, v in st.items() if v >= 5e-5)
            print(f"{Path(name).stem:>16} {c:>6}: {len(ds):>2} decisions, largest "
                  f"{top['cpu_s']:.4f} s at t={top['t']:.1f} (groups {top['groups']}, "
                  f"{top['loiter']} loiter: "
                  f"{parts}, rest {rest:.4f}); all {sum(d['cpu_s'] for d in ds):.4f} s; "
                  f"engaged {r['all_engaged']}, total {r['total_s']:.2f}, spread "
                  f"{r['spread_s'] or 0:.4f}", flush=True)  # fmt: skip
        if "before" in got and got["before"]["decisions"] and got["after"]["decisions"]:
            a, b = got["after"]["decisions"], got["before"]["decisions"]
            if len(a) == len(b):
                ratios = [x["cpu_s"] / y["cpu_s"] for x, y in zip(a, b, strict=True)
                          if y["cpu_s"] > 0]  # fmt: skip
                print(f"{'':>16} after/before, decision by decision: median "
                      f"{statistics.median(ratios):.3f}, min {min(ratios):.3f}, max "
                      f"{max(ratios):.3f}", flush=True)  # fmt: skip
    for c in codes:
        if largest[c]:
            mx = np.array(largest[c])
            print(f"{c:>6}: largest decision over {len(mx)} scenarios: median "
                  f"{np.median(mx):.4f}, p95 {np.percentile(mx, 95):.4f}, max {mx.max():.4f} s "
                  f"(<= 0.019 s: {int((mx <= 0.019).sum())}/{len(mx)}); all decisions: median "
                  f"{np.median(sums[c]):.4f} s a run")  # fmt: skip
    if "before" in codes and largest["before"] and len(largest["before"]) == len(largest["after"]):
        r = [a / b for a, b in zip(largest["after"], largest["before"], strict=True)]
        print(f"largest after/before: median {statistics.median(r):.3f}")


def random_scenarios(sizes, per_size: int, seed0: int, tmp: str):
    """The seeded random scenarios of the distribution and replay modes, written to ``tmp``:
    ``per_size`` a size (30x40: a third of it, at least 2) from ``sitl-bridge scenario
    random`` (m_j 1-4), each seed's placement varied in turn (:data:`PLACEMENTS`); yields
    (vehicles, targets, placement, path) one scenario at a time."""
    for m, q in sizes:
        n = per_size if m < 30 else max(2, per_size // 3)
        for k in range(n):
            seed = seed0 + 100 * m + k
            text = subprocess.run(
                [sys.executable, "-m", "sitl_bridge.cli", "scenario", "random", "--vehicles",
                 str(m), "--targets", str(q), "--required", "1:4", "--seed", str(seed)],
                env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
                check=True,
            ).stdout  # fmt: skip
            placement = PLACEMENTS[k % len(PLACEMENTS)]
            path = Path(tmp) / f"s{m}x{q}-{k}.yaml"
            path.write_text(place(text, placement))
            yield m, q, placement, path


def _ratio(rows: dict[str, list[dict]], key: str) -> float:
    r = [a[key] / b[key] for a, b in zip(rows["after"], rows["before"], strict=True)
         if a[key] and b[key]]  # fmt: skip
    return statistics.median(r) if r else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--distribution", action="store_true", help="the distribution mode")
    parser.add_argument("--per-size", type=int, default=10, help="scenarios a size")
    parser.add_argument("--before", help="the code before, as a PYTHONPATH (e.g. /work/main)")
    parser.add_argument("--seed", type=int, default=16000, help="first seed of the scenarios")
    parser.add_argument("--sizes", help="e.g. 5x10,10x15 (default: all four)")
    parser.add_argument("--verbose", action="store_true", help="a line per run too")
    parser.add_argument(
        "--scenarios", default="example1,example2,example3,random30x40",
        help="the default mode's scenarios, comma-separated (default: the examples and "
        "random30x40)",
    )  # fmt: skip
    parser.add_argument(
        "--replay",
        metavar="NAMES",
        nargs="?",
        const="example1,example2,example3",
        help="the replay mode: scenario names or files, comma-separated, or "
        "'random' (the distribution's scenarios, --sizes and --per-size)",
    )
    parser.add_argument("--one", metavar="SCENARIO", help=argparse.SUPPRESS)
    parser.add_argument("--one-replay", metavar="SCENARIO", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        one_run(args.one, args.out)
        return
    if args.one_replay:
        one_replay(args.one_replay, args.repeats)
        return
    if args.replay:
        sizes = SIZES[:2]
        if args.sizes:
            sizes = tuple(tuple(int(x) for x in sz.split("x")) for sz in args.sizes.split(","))
        with tempfile.TemporaryDirectory() as tmp:
            names = args.replay.split(",")
            if args.replay == "random":
                names = [str(p) for *_, p in random_scenarios(sizes, args.per_size, args.seed, tmp)]
            replay(names, args.before, args.repeats)
        return
    if args.distribution:
        t0 = time.perf_counter()
        sizes = SIZES
        if args.sizes:
            sizes = tuple(tuple(int(x) for x in sz.split("x")) for sz in args.sizes.split(","))
        distribution(args.per_size, args.before, args.seed, sizes, args.verbose)
        print(f"({time.perf_counter() - t0:.0f} s)")
        return
    from sitl_bridge.runner import run, worker_pool
    from sitl_bridge.scenario import load_scenario, parse_scenario

    print(
        f"{'scenario':>11} {'total s':>8} {'paper s':>8} {'worst spread s':>14} "
        f"{'max miss m':>10} {'max decision s (1 core)':>24} {'(2 cores, pool)':>16} "
        f"{'paper s':>8} {'median decision s 1/2':>22}"
    )
    with worker_pool(None) as (pool_map, n):
        for name in args.scenarios.split(","):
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
            p_total, p_dec = PAPER.get(name, (None, None))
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
