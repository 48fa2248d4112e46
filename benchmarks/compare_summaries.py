"""No behaviour changes: the same runs on two source trees give the same summaries.

Flies the paper's examples 1-3 and N seeded random scenarios (``sitl-bridge scenario random``, 6
vehicles, 4 targets, m_j 1-3, type1/type2/f16-agile, seeds 1..N, the scenarios of
``tests/system/test_simultaneity.py``) on every backend and link asked for, once with each
source tree (``--old DIR``, ``--new DIR``; each run is a fresh ``python -m sitl_bridge.cli run``
process with ``PYTHONPATH=DIR``, writing into a temporary directory), then compares every
``summary.json`` field by field and ``trajectory.csv`` byte for byte. Fields measured by a clock
(``wall_s``, ``max_decision_compute_s``, any key naming wall, compute or CPU time) are left out;
everything else, simulated times included, must be equal. The runs are deterministic: lockstep
(the default of ``run``, on both links) and decision time not charged to the simulation (no
``--charge-compute``), so a difference is a change of behaviour, not noise.

The random scenarios are written by each tree's own ``scenario random``; a difference between
the two files is reported too (and the old tree's file is flown by both).

Prints one row a run (same / differs, with the first differing fields) and exits 1 when any
run differs or failed, 0 when all are the same, 2 for bad arguments.

Run: ``python benchmarks/compare_summaries.py --old /work/main --new . [--backends
kinematic,jsbsim] [--links direct,mavlink] [--random 10] [--jobs 2] [--quick]``.

Measured on the 2-core machine shared with other jobs (load 15-20), wall time a run: kinematic
examples 39-51 s on direct and 51-127 s on mavlink, the random scenarios 33-70 s and 77-120 s;
jsbsim example1 90 s on direct and 139 s on mavlink, a random one 142 s and 254 s. So
``--quick`` (kinematic, the examples and 3 random scenarios: 24 runs) took 14 min with
``--jobs 2``, and the whole comparison (13 scenarios x 4 kinds x 2 trees = 104 runs) takes
one to two hours under that load (less on a quiet machine, where example1 on jsbsim takes
20-30 s)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ("kinematic", "jsbsim")
LINKS = ("direct", "mavlink")
EXAMPLES = ("example1", "example2", "example3")
# a key measured by a clock (not by the simulation): never compared
TIMING_KEY = re.compile(r"(^|_)(wall|compute|cpu|elapsed|clock)(_|$)")
RANDOM_ARGS = ("--vehicles", "6", "--targets", "4", "--required", "1:3",
               "--types", "type1,type2,f16-agile")  # fmt: skip


@dataclass(frozen=True)
class Job:
    scenario: str  # a name for the table
    path: Path  # the scenario file both trees fly
    backend: str
    link: str


@dataclass(frozen=True)
class Outcome:
    """One tree's run: its summary (None when it failed), trajectory text and error line."""

    summary: dict[str, Any] | None
    trajectory: str | None
    error: str
    wall_s: float


def fail(message: str) -> None:
    """Bad arguments (or a tree that cannot write a scenario): one ``error:`` line, exit 2."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def timing_key(key: str) -> bool:
    return bool(TIMING_KEY.search(key))


def differences(old: Any, new: Any, path: str = "", ignore: tuple[str, ...] = ()) -> list[str]:
    """Dotted paths where ``old`` and ``new`` differ (timing keys and ``ignore`` prefixes left
    out), in document order. Floats compare exactly: the runs are deterministic."""
    if path and any(path == p or path.startswith(p + ".") for p in ignore):
        return []
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in list(old) + [k for k in new if k not in old]:
            if timing_key(str(k)):
                continue
            sub = f"{path}.{k}" if path else str(k)
            if k not in old or k not in new:
                if not any(sub == p or sub.startswith(p + ".") for p in ignore):
                    out.append(f"{sub} (only in {'new' if k not in old else 'old'})")
                continue
            out.extend(differences(old[k], new[k], sub, ignore))
        return out
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return [f"{path} (length {len(old)} vs {len(new)})"]
        out = []
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            out.extend(differences(a, b, f"{path}[{i}]", ignore))
        return out
    same = old == new or (
        isinstance(old, float) and isinstance(new, float) and math.isnan(old) and math.isnan(new)
    )
    if same and type(old) is type(new):
        return []
    return [f"{path} ({old!r} vs {new!r})"]


def first_line_difference(old: str, new: str) -> str:
    a, b = old.splitlines(), new.splitlines()
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return f"trajectory.csv line {i + 1}"
    return f"trajectory.csv length {len(a)} vs {len(b)} lines"


def env_for(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env.pop("MAVLINK20", None)  # each process sets up pymavlink itself
    return env


def run_one(
    tree: Path, job: Job, out: Path, timeout_s: float, extra: tuple[str, ...] = ()
) -> Outcome:
    cmd = [sys.executable, "-m", "sitl_bridge.cli", "run", str(job.path),
           "--backend", job.backend, "--link", job.link, "--out", str(out),
           "--no-plot", "--workers", "1", *extra]  # fmt: skip
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=tree, env=env_for(tree), capture_output=True,
                              text=True, timeout=timeout_s)  # fmt: skip
    except subprocess.TimeoutExpired:
        return Outcome(None, None, f"timed out after {timeout_s:.0f} s", timeout_s)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines() or ["(no output)"]
        return Outcome(None, None, f"exit {proc.returncode}: {lines[-1]}", wall)
    try:
        summary = json.loads((out / "summary.json").read_text())
        trajectory = (out / "trajectory.csv").read_text()
    except (OSError, ValueError) as e:
        return Outcome(None, None, f"unreadable output: {e}", wall)
    return Outcome(summary, trajectory, "", wall)


def random_scenarios(trees: dict[str, Path], count: int, work: Path) -> tuple[list, list[str]]:
    """Each tree writes seeds 1..count; the old tree's files are flown. Returns the (name,
    path) pairs and the notes on files that differ between the trees."""
    pairs, notes = [], []
    for seed in range(1, count + 1):
        texts = {}
        for label, tree in trees.items():
            proc = subprocess.run(
                [sys.executable, "-m", "sitl_bridge.cli", "scenario", "random", *RANDOM_ARGS,
                 "--seed", str(seed)],
                cwd=tree, env=env_for(tree), capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            if proc.returncode != 0:
                fail(f"{tree}: scenario random --seed {seed}: {proc.stderr.strip()}")
            texts[label] = proc.stdout
        if texts["old"] != texts["new"]:
            notes.append(f"scenario random --seed {seed}: the trees write different files")
        path = work / f"random-s{seed}.yaml"
        path.write_text(texts["old"])
        pairs.append((f"random s{seed}", path))
    return pairs, notes


def compare(job: Job, old: Outcome, new: Outcome, ignore: tuple[str, ...]) -> tuple[bool, str]:
    if old.error or new.error:
        return False, "; ".join(f"{k}: {o.error}" for k, o in (("old", old), ("new", new))
                                if o.error)  # fmt: skip
    diffs = differences(old.summary, new.summary, ignore=ignore)
    if old.trajectory != new.trajectory:
        diffs.append(first_line_difference(old.trajectory or "", new.trajectory or ""))
    if not diffs:
        return True, ""
    more = f" (+{len(diffs) - 3} more)" if len(diffs) > 3 else ""
    return False, ", ".join(diffs[:3]) + more


def parse_list(text: str, allowed: tuple[str, ...], flag: str) -> tuple[str, ...]:
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        fail(f"{flag}: {','.join(bad) or 'empty'}: choose from {','.join(allowed)}")
    return items


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="Fly examples 1-3 and seeded random scenarios with two source trees and "
        "compare every summary.json field (timing fields left out) and trajectory.csv; exit 1 "
        "on any difference.",
    )
    p.add_argument("--old", required=True, type=Path, help="source tree before (a checkout)")
    p.add_argument("--new", required=True, type=Path, help="source tree after")
    p.add_argument("--backends", default=",".join(BACKENDS), help="default kinematic,jsbsim")
    p.add_argument("--links", default=",".join(LINKS), help="default direct,mavlink")
    p.add_argument("--random", type=int, default=10, metavar="N",
                   help="random scenarios, seeds 1..N (default 10)")  # fmt: skip
    p.add_argument("--examples", default=",".join(EXAMPLES),
                   help="examples to fly (default all three; '' for none)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    p.add_argument("--quick", action="store_true",
                   help="kinematic only and 3 random scenarios (a few minutes)")  # fmt: skip
    p.add_argument("--ignore", action="append", default=[], metavar="KEY.PATH",
                   help="also leave out this field (link_stats, ...), repeatable")  # fmt: skip
    p.add_argument("--timeout-s", type=float, default=900.0, help="per run (default 900)")
    p.add_argument("--new-run-args", default="", metavar="ARGS",
                   help="extra arguments of the new tree's runs only, e.g. '--seed 7' to "
                   "check that a difference is caught")  # fmt: skip
    p.add_argument("--keep", type=Path, default=None, metavar="DIR",
                   help="write the runs here (kept) instead of a temporary directory")  # fmt: skip
    a = p.parse_args(argv)
    trees = {"old": a.old.resolve(), "new": a.new.resolve()}
    for label, tree in trees.items():
        if (
            not (tree / "sitl_bridge" / "cli").exists()
            and not (tree / "sitl_bridge" / "cli.py").exists()
        ):
            p.error(f"--{label} {tree}: not a sitl-bridge source tree (no sitl_bridge/cli)")
    if a.random < 0 or a.jobs < 1:
        p.error("--random must be >= 0 and --jobs >= 1")
    backends = ("kinematic",) if a.quick else parse_list(a.backends, BACKENDS, "--backends")
    links = parse_list(a.links, LINKS, "--links")
    examples = parse_list(a.examples, EXAMPLES, "--examples") if a.examples else ()
    count = min(a.random, 3) if a.quick else a.random

    holder = None
    if a.keep is None:
        holder = tempfile.TemporaryDirectory(prefix="compare-summaries-")
        work = Path(holder.name)
    else:
        work = a.keep.resolve()
        work.mkdir(parents=True, exist_ok=True)
    try:
        pairs = [(name, trees["old"] / "scenarios" / f"{name}.yaml") for name in examples]
        randoms, notes = random_scenarios(trees, count, work)
        pairs += randoms
        jobs = [Job(n, path, b, lk) for n, path in pairs for b in backends for lk in links]
        tasks = [(label, job) for job in jobs for label in trees]
        print(f"{len(jobs)} runs on each tree ({len(tasks)} in all), {a.jobs} at a time:\n"
              f"  old {trees['old']}\n  new {trees['new']}", flush=True)  # fmt: skip
        t0 = time.perf_counter()

        done = []

        def fly(task: tuple[str, Job]) -> Outcome:
            label, job = task
            name = f"{job.scenario.replace(' ', '-')}-{job.backend}-{job.link}"
            extra = tuple(shlex.split(a.new_run_args)) if label == "new" else ()
            outcome = run_one(trees[label], job, work / label / name, a.timeout_s, extra)
            done.append(task)
            print(f"[{len(done)}/{len(tasks)}] {label} {name}: {outcome.wall_s:.1f} s"
                  + (f" ({outcome.error})" if outcome.error else ""),
                  file=sys.stderr, flush=True)  # fmt: skip
            return outcome

        with ThreadPoolExecutor(max_workers=a.jobs) as pool:
            outcomes = dict(zip(tasks, pool.map(fly, tasks), strict=True))
        rows, failed = [], 0
        for job in jobs:
            old, new = outcomes[("old", job)], outcomes[("new", job)]
            same, detail = compare(job, old, new, tuple(a.ignore))
            failed += not same
            rows.append((job.scenario, job.backend, job.link, "same" if same else "DIFFERS",
                         f"{old.wall_s:.1f}/{new.wall_s:.1f}", detail))  # fmt: skip
        head = ("scenario", "backend", "link", "result", "wall s old/new", "first differences")
        widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(5)]
        for r in [head, *rows]:
            print("  ".join(str(c).ljust(w) for c, w in zip(r[:5], widths, strict=True)) + "  "
                  + r[5])  # fmt: skip
        for note in notes:
            print(f"note: {note}")
        ignored = "wall_s, max_decision_compute_s and keys naming wall/compute/cpu/elapsed/clock"
        extra = f", and {', '.join(a.ignore)}" if a.ignore else ""
        print(f"{len(jobs) - failed} of {len(jobs)} the same, {failed} differ ({ignored} left "
              f"out{extra}); {time.perf_counter() - t0:.0f} s")  # fmt: skip
        return 1 if failed or notes else 0
    finally:
        if holder is not None:
            holder.cleanup()


if __name__ == "__main__":
    sys.exit(main())
