"""Many scenario runs: local worker processes, or a Ray cluster (imported only when asked for).

Each run is independent (its own backend, strategy and seeded generator), so runs are the unit
of parallel work; inside a run the per-vehicle solves use plain ``map``."""

from __future__ import annotations

import csv
import io
import json
import os
import statistics
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from sitl_bridge.report import summary
from sitl_bridge.runner import run
from sitl_bridge.scenario import Scenario

BATCH_COLUMNS = (
    "scenario", "seed", "backend", "link", "all_engaged", "total_time_s", "max_decision_compute_s",
    "attempts", "engaged", "failed_attempts", "worst_spread_s", "worst_miss_m", "faults",
    "unengaged_targets", "end_time_s", "wall_s",
)  # fmt: skip


@dataclass(frozen=True)
class BatchRow:
    scenario: str
    seed: int
    backend: str
    link: str
    all_engaged: bool
    total_time_s: float | None
    max_decision_compute_s: float
    attempts: int
    engaged: int
    failed_attempts: int
    worst_spread_s: float | None
    worst_miss_m: float | None
    faults: int
    unengaged_targets: str
    end_time_s: float
    wall_s: float


def run_one(job: tuple[Scenario, str] | tuple[Scenario, str, str | None]) -> tuple[BatchRow, dict]:
    """One run (top-level so that worker processes and Ray can call it): ``(scenario, backend)``
    or ``(scenario, backend, link)`` (None: the backend's default link)."""
    scenario, backend, link = (*job, None)[:3]
    result = run(scenario, backend, link=link)
    engaged = [a for a in result.attempts if a.engaged]
    row = BatchRow(
        scenario.name, scenario.seed, backend, result.link, result.all_engaged, result.total_time_s,
        result.max_decision_compute_s, len(result.attempts), len(engaged),
        len(result.attempts) - len(engaged),
        max((a.spread_s for a in engaged), default=None),
        max((d for a in engaged for _, d in a.miss_m), default=None),
        len(result.faults), " ".join(str(j) for j, _ in result.unengaged),
        result.end_time_s, result.wall_s,
    )  # fmt: skip
    return row, summary(result)


def parse_seeds(text: str) -> range:
    """``A:B`` means seeds A, A+1, ..., B-1; ``N`` means the one seed N."""
    try:
        if ":" in text:
            a, b = (int(p) for p in text.split(":", 1))
        else:
            a = int(text)
            b = a + 1
    except ValueError:
        raise ValueError(f"--seeds: expected A:B or N with integers, got {text!r}") from None
    if a < 0 or b <= a:
        raise ValueError(f"--seeds: need 0 <= A < B, got {text!r}")
    return range(a, b)


def _local(jobs: Sequence[tuple], workers: int) -> Iterator[tuple[BatchRow, dict]]:
    if workers <= 1:
        yield from map(run_one, jobs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_one, j) for j in jobs]
        for f in as_completed(futures):
            yield f.result()


def _ray(jobs: Sequence[tuple], address: str | None):
    try:
        import ray
    except ImportError:
        raise RuntimeError(
            "Ray is not installed: pip install 'sitl-bridge[ray]' (or pip install ray)"
        ) from None
    ray.init(address=address or None, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(run_one)
    pending = [remote.remote(j) for j in jobs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


def run_batch(
    jobs: Sequence[tuple],
    out_dir: str | Path,
    workers: int | None = None,
    ray_address: str | None = None,
    use_ray: bool = False,
    on_done: Callable[[BatchRow], None] | None = None,
) -> list[BatchRow]:
    """Run every job; write ``batch.csv`` (one row a run, in job order) and one summary JSON a
    run under ``runs/``. Files are written when all runs are done."""
    n = (os.cpu_count() or 1) if workers is None else workers
    results = _ray(jobs, ray_address) if use_ray else _local(jobs, n)
    rows: dict[tuple[str, int, str], tuple[BatchRow, dict]] = {}
    for row, summ in results:
        rows[(row.scenario, row.seed, row.backend)] = (row, summ)
        if on_done is not None:
            on_done(row)
    ordered = [rows[(j[0].name, j[0].seed, j[1])] for j in jobs]
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    for row, summ in ordered:
        name = f"{row.scenario}_seed{row.seed}_{row.backend}.json"
        (out / "runs" / name).write_text(json.dumps(summ, indent=2))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=BATCH_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row, _ in ordered:
        w.writerow({k: ("" if v is None else v) for k, v in asdict(row).items()})
    tmp = out / ".batch.csv.tmp"
    tmp.write_text(buf.getvalue())
    os.replace(tmp, out / "batch.csv")
    return [r for r, _ in ordered]


def describe(rows: Sequence[BatchRow]) -> str:
    """The printed summary of a batch."""
    n = len(rows)
    all_eng = sum(r.all_engaged for r in rows)
    totals = [r.total_time_s for r in rows if r.total_time_s is not None]
    spreads = [r.worst_spread_s for r in rows if r.worst_spread_s is not None]
    misses = [r.worst_miss_m for r in rows if r.worst_miss_m is not None]
    decisions = [r.max_decision_compute_s for r in rows]

    def med(xs: list[float]) -> str:
        return f"{statistics.median(xs):.3f}" if xs else "-"

    def mx(xs: list[float]) -> str:
        return f"{max(xs):.3f}" if xs else "-"

    lines = [
        f"runs: {n}   all targets engaged: {all_eng}/{n}   "
        f"failed attempts: {sum(r.failed_attempts for r in rows)}   "
        f"faults: {sum(r.faults for r in rows)}",
        f"total time s: median {med(totals)}  max {mx(totals)}",
        f"worst spread s: median {med(spreads)}  max {mx(spreads)}   "
        f"worst miss m: median {med(misses)}  max {mx(misses)}",
        f"max decision compute s: median {med(decisions)}  max {mx(decisions)}",
    ]
    return "\n".join(lines)
