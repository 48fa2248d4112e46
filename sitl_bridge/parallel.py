"""Worker processes: when a process pool pays for a decision's parallel work, and when plain
``map`` is faster (issue 9, item 4; pure: the caller passes the scenario's size and the
machine's core count), how many workers a command may start, and how a pool's workers are
started and ended (Ctrl-C is the parent's; it ends them).

A decision's parallel work is step (i) (Problem 1 for every free vehicle-target pair: the
vectorised closed form, about ``per_pair_s`` a pair, the NLP for the pairs it does not settle)
and step (iii) (Problems 2 and 3 for the assigned vehicles). A pool splits it over ``workers``
processes but costs ``pool_call_s`` per map call (pickling, inter-process round trips; measured
by ``benchmarks/bench_parallel.py``). The pool is chosen only when the time it saves is larger
than what it costs, with a margin.
"""

from __future__ import annotations

import contextlib
import os
import signal
from dataclasses import dataclass
from typing import Any

# Measured on the 2-core development machine (kinematic backend, default formulation):
# step (i) costs about 0.1 ms per vehicle-target pair on one core (bench_planners: 150 pairs in
# 13-16 ms); the per-member and pool costs are fitted to bench_decisions' largest decisions:
# example3 (10 vehicles x 15 targets) 0.082 s on one core, 0.087 s through the pool (no gain);
# 30 x 40, 0.417 s and 0.257 s. The paper's formulation solves an NLP for every pair (about
# 14 ms each, bench_planners), so the pool pays there at any size worth a second core.
PER_PAIR_S = {"default": 1.0e-4, "paper": 1.4e-2}
PER_MEMBER_S = {"default": 7.7e-3, "paper": 2.2e-2}
POOL_CALL_S = 2.5e-2
MARGIN = 1.5  # the saving must exceed the pool's cost by half as much again


@dataclass(frozen=True)
class MapChoice:
    """Which map a run should use: the pool (with ``workers`` processes) or plain map."""

    use_pool: bool
    workers: int
    expected_saving_s: float
    reason: str


def choose_map(
    n_vehicles: int,
    n_targets: int,
    cpu_count: int,
    formulation: str = "default",
    *,
    pool_call_s: float = POOL_CALL_S,
    per_pair_s: float | None = None,
    per_member_s: float | None = None,
) -> MapChoice:
    """Plain map unless a pool of ``cpu_count`` workers is expected to make the largest
    decision (all vehicles free, all targets open) faster by more than its own cost."""
    if n_vehicles < 0 or n_targets < 0 or cpu_count < 1:
        raise ValueError("n_vehicles and n_targets must be >= 0 and cpu_count >= 1")
    if formulation not in PER_PAIR_S:
        raise ValueError(f"unknown formulation {formulation!r}; choose from {tuple(PER_PAIR_S)}")
    pair = PER_PAIR_S[formulation] if per_pair_s is None else per_pair_s
    member = PER_MEMBER_S[formulation] if per_member_s is None else per_member_s
    workers = min(cpu_count, max(n_vehicles, 1))
    if workers < 2:
        return MapChoice(False, 1, 0.0, "one core (or one vehicle): nothing to share")
    work_s = n_vehicles * n_targets * pair + n_vehicles * member
    saving_s = work_s * (1.0 - 1.0 / workers)
    cost_s = 2.0 * pool_call_s  # step (i) and step (iii): one map call each
    if saving_s > MARGIN * cost_s:
        return MapChoice(
            True, workers, saving_s - cost_s,
            f"{work_s * 1e3:.0f} ms of parallel work: the pool saves {saving_s * 1e3:.0f} ms "
            f"for {cost_s * 1e3:.0f} ms",
        )  # fmt: skip
    return MapChoice(
        False, 1, 0.0,
        f"{work_s * 1e3:.0f} ms of parallel work: the pool would save {saving_s * 1e3:.0f} ms "
        f"and cost {cost_s * 1e3:.0f} ms",
    )  # fmt: skip


def max_workers() -> int:
    """The most worker processes a command starts: 4 per core (more only costs memory)."""
    return 4 * (os.cpu_count() or 1)


def ignore_sigint() -> None:
    """Pool worker initializer: Ctrl-C goes to the whole foreground process group; the parent
    handles it (ends the workers), the workers ignore it (no traceback from each). SIGTERM, the
    parent's way to end them, kills a worker at once (a forked worker would otherwise inherit
    the parent's handler and take it as an interrupt of its run)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def terminate_pool(pool: Any) -> None:
    """End a :class:`concurrent.futures.ProcessPoolExecutor` now: cancel what has not started
    and terminate the workers (which ignore SIGINT) instead of waiting for their runs."""
    processes = list(getattr(pool, "_processes", {}).values())  # before shutdown clears it
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(OSError, ValueError):
            p.terminate()
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            p.join(timeout=5)
