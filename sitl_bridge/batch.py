"""Many scenario runs: local worker processes, or a Ray cluster (imported only when asked for).

Each run is independent (its own backend, strategy and seeded generator), so runs are the unit
of parallel work; inside a run the per-vehicle solves use plain ``map``."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sitl_bridge.outputs import (
    append_regular,
    check_destination,
    json_safe,
    lock_directory,
    read_regular,
    write_atomic,
)
from sitl_bridge.parallel import ignore_sigint, terminate_pool
from sitl_bridge.report import summary
from sitl_bridge.runner import run
from sitl_bridge.runspec import BatchJob
from sitl_bridge.signals import sigints

BATCH_COLUMNS = (
    "scenario", "seed", "backend", "link", "key", "all_engaged", "total_time_s",
    "max_decision_compute_s", "attempts", "engaged", "failed_attempts", "worst_spread_s",
    "p95_spread_s", "max_miss_m", "p95_miss_m", "disagreements", "faults", "unengaged_targets",
    "end_time_s", "wall_s", "error",
)  # fmt: skip
MAX_RUNS = 100_000  # runs in one batch (scenarios x seeds)
MAX_SEED = 2**32 - 1
# batch.csv's numbers: times to the microsecond (a simulation frame is 1/120 s; arrival times
# are interpolated between frames, so a frame would lose the spreads), distances to the mm
_DECIMALS = {"m": 3, "s": 6}


@dataclass(frozen=True)
class BatchRow:
    """One run of a batch; a run that failed has its ``error`` (one line) and no results.
    ``key``: the run's :attr:`~sitl_bridge.runspec.RunSpec.key`."""

    scenario: str
    seed: int
    backend: str
    link: str
    key: str
    all_engaged: bool
    total_time_s: float | None
    max_decision_compute_s: float | None
    attempts: int | None
    engaged: int | None
    failed_attempts: int | None
    worst_spread_s: float | None
    p95_spread_s: float | None
    max_miss_m: float | None
    p95_miss_m: float | None
    disagreements: int | None
    faults: int | None
    unengaged_targets: str
    end_time_s: float | None
    wall_s: float | None
    error: str = ""
    # not columns: every engaged attempt's spread and every arrival's miss (from the run file)
    spreads_s: tuple[float, ...] = ()
    misses_m: tuple[float, ...] = ()

    @property
    def identity(self) -> tuple[str, int, str]:
        """(scenario, seed, backend): what its run file is named by."""
        return (self.scenario, self.seed, self.backend)


class ResumeError(ValueError):
    """``--resume`` with a ``batch.csv`` that is not one of ours."""


class BatchDirError(ValueError):
    """An output directory that already holds a batch, without ``--resume`` or ``--force``."""


class RayError(RuntimeError):
    """Ray is not installed or its cluster cannot be reached (the ``--ray`` option's fault)."""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if len(text) > 300:
        text = text[:300] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def failed_row(job: BatchJob, exc: BaseException, wall_s: float | None = None) -> BatchRow:
    """The row of a run that raised ``exc``."""
    spec = job.spec
    return BatchRow(
        spec.scenario.name, spec.seed, spec.backend, spec.link, spec.key, False, None, None,
        None, None, None, None, None, None, None, None, None, "", None, wall_s, _one_line(exc),
    )  # fmt: skip


def run_file(scenario: str, seed: int, backend: str) -> str:
    """A run's summary JSON under the batch directory."""
    return f"runs/{scenario}_seed{seed}_{backend}.json"


def run_one(job: BatchJob) -> tuple[BatchRow, dict | None]:
    """One run (top-level so that worker processes and Ray can call it). A run that raises (a
    solver's ``RuntimeError``, anything) is a row with its ``error``, not the batch's end."""
    spec = job.spec
    wall0 = time.perf_counter()
    interrupts = sigints()
    try:
        result = run(spec)
        summ = json_safe(summary(result))
        return _row(spec.key, summ, result.disagreements), summ
    except Exception as exc:
        if sigints() > interrupts:  # Ctrl-C, which a solver call reported as its own error
            raise KeyboardInterrupt from None
        return failed_row(job, exc, time.perf_counter() - wall0), None


def _row(key: str, summ: dict, disagreements: Sequence | None = None) -> BatchRow:
    """A run's row from its summary (the dict of ``summary.json``, as its run file holds it)."""
    engaged = [a for a in summ["engagements"] if a["engaged"]]
    spreads = tuple(float(a["spread_s"]) for a in engaged)
    misses = tuple(float(d) for a in engaged for d in a["miss_m"].values())
    n = len(summ["engagements"])
    return BatchRow(
        summ["scenario"], int(summ["seed"]), summ["backend"], summ["link"], key,
        bool(summ["all_engaged"]), summ["total_time_s"], summ["max_decision_compute_s"], n,
        len(engaged), n - len(engaged), _pct(spreads, 100), _pct(spreads, 95),
        _pct(misses, 100), _pct(misses, 95),
        len(summ["disagreements"] if disagreements is None else disagreements),
        len(summ["faults"]), " ".join(str(j) for j in summ["unengaged_targets"]),
        summ["end_time_s"], summ["wall_s"], "", spreads, misses,
    )  # fmt: skip


def parse_seeds(text: str) -> range:
    """``A:B`` means seeds A, A+1, ..., B-1; ``N`` means the one seed N."""
    try:
        if ":" in text:
            a, b = (int(p) for p in text.split(":", 1))
        else:
            a = int(text)
            b = a + 1
    except ValueError:
        shown = text if len(text) <= 40 else text[:30] + "..."
        raise ValueError(f"--seeds: expected A:B or N with integers, got {shown!r}") from None
    if a < 0 or b <= a:
        raise ValueError(f"--seeds: need 0 <= A < B, got {text!r}")
    if b - 1 > MAX_SEED:
        raise ValueError(f"--seeds: seeds are 0..{MAX_SEED}, got {text!r}")
    if b - a > MAX_RUNS:
        raise ValueError(f"--seeds: at most {MAX_RUNS} seeds in a batch, got {b - a}")
    return range(a, b)


def _local(jobs: Sequence[BatchJob], workers: int) -> Iterator[tuple[BatchRow, dict | None]]:
    if workers <= 1:
        yield from map(run_one, jobs)
        return
    # Workers ignore SIGINT: Ctrl-C is the parent's, which ends them (no traceback from each,
    # and no waiting for a solver call that does not hear the interrupt).
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), initializer=ignore_sigint)
    todo = iter(jobs)
    pending: dict[Future, BatchJob] = {}
    try:
        while True:
            while len(pending) < 4 * workers:  # a window, not every job's pickle at once
                job = next(todo, None)
                if job is None:
                    break
                pending[pool.submit(run_one, job)] = job
            if not pending:
                break
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                job = pending.pop(f)
                try:
                    out = f.result()
                except Exception as exc:  # the worker died, or its result could not travel back
                    out = failed_row(job, exc), None
                yield out
    except BaseException:  # KeyboardInterrupt, or the consumer stopped
        terminate_pool(pool)
        raise
    pool.shutdown(wait=True)


RAY_CONNECT_TIMEOUT_S = 5.0  # to reach a cluster's address before handing it to Ray


def ray_address(text: str) -> tuple[str, int] | None:
    """``HOST:PORT`` (or ``ray://HOST:PORT``) of ``--ray ADDRESS`` as (host, port); None for
    ``auto`` (the cluster ``ray start`` made on this machine); ValueError otherwise."""
    if text == "auto":
        return None
    rest = text.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        shown = text if len(text) <= 60 else text[:50] + "..."
        raise ValueError(f"expected HOST:PORT, ray://HOST:PORT or auto, got {shown!r}")
    return host, int(port)


def _reachable(host: str, port: int, timeout_s: float) -> None:
    """Something listens at host:port (:class:`RayError` saying what when not): Ray itself
    retries an address where nothing listens for minutes."""
    import socket

    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except TimeoutError:
        raise RayError(f"nothing answered at {host}:{port} within {timeout_s:g} s") from None
    except OSError as exc:
        why = exc.strerror or str(exc) or type(exc).__name__
        raise RayError(f"no Ray cluster at {host}:{port}: {why}") from None


def stage_packages(into: str | Path) -> list[str]:
    """Copies of the ``sitl_bridge`` and ``planners`` packages under ``into``, laid out as a
    wheel installs them (the identified configurations as ``sitl_bridge/aircraft/``), for a
    Ray runtime environment's ``py_modules``: nodes import the package from there and need
    no checkout. Returns the two directories."""
    import shutil

    import planners
    import sitl_bridge
    from sitl_bridge.airframes import AIRCRAFT_DIR

    into = Path(into)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")
    out = []
    for module in (sitl_bridge, planners):
        src = Path(module.__file__).resolve().parent
        dst = into / src.name
        shutil.copytree(src, dst, ignore=ignore)
        out.append(str(dst))
    aircraft = into / "sitl_bridge" / "aircraft"
    if not aircraft.is_dir():  # a checkout or an editable install: aircraft/ at its top level
        shutil.copytree(AIRCRAFT_DIR, aircraft, ignore=ignore)
    return out


class _RaySession:
    """``ray.init`` and, whatever happens after it (an error, Ctrl-C), ``ray.shutdown``.

    Without an address: a local cluster of ``num_cpus`` CPUs (never another cluster found on
    the machine), no dashboard. With one: that cluster, joined with a runtime environment whose
    ``py_modules`` carry this package (:func:`stage_packages`)."""

    def __init__(self, address: str | None, num_cpus: int) -> None:
        self.address = address
        self.num_cpus = num_cpus
        self.ray = None

    def preflight(self):
        """Ray importable and, with an address, something listening there (:class:`RayError`
        saying what when not): checked before the batch's directory is made."""
        try:
            import ray
        except ImportError:
            raise RayError(
                "Ray is not installed: pip install 'sitl-bridge[ray]' (or pip install ray)"
            ) from None
        where = ray_address(self.address) if self.address else None
        if where is not None:
            _reachable(*where, RAY_CONNECT_TIMEOUT_S)
        return ray

    def __enter__(self):
        import logging
        import tempfile

        ray = self.preflight()
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
        # ray.init replaces the SIGTERM handler (with sys.exit): a handler the command set stays
        main = threading.current_thread() is threading.main_thread()
        term = signal.getsignal(signal.SIGTERM) if main else None
        try:
            if not self.address:
                ray.init(address="local", num_cpus=self.num_cpus, include_dashboard=False, **quiet)
            else:
                with tempfile.TemporaryDirectory(prefix="sitl-bridge-ray-") as tmp:
                    env = {"py_modules": stage_packages(tmp)}
                    ray.init(address=self.address, runtime_env=env, **quiet)  # uploads them
        except Exception as exc:
            if ray.is_initialized():
                ray.shutdown()
            raise RayError(f"cannot start or reach the Ray cluster: {_one_line(exc)}") from None
        except BaseException:  # Ctrl-C while it starts
            ray.shutdown()
            raise
        finally:
            if callable(term):
                signal.signal(signal.SIGTERM, term)
        self.ray = ray
        return ray

    def __exit__(self, *exc_info) -> None:
        if self.ray is not None:
            self.ray.shutdown()


def _ray(ray, jobs: Sequence[BatchJob]) -> Iterator[tuple[BatchRow, dict | None]]:
    remote = ray.remote(num_cpus=1, max_retries=0)(run_one)
    window = 4 * max(1, int(ray.cluster_resources().get("CPU", 1)))
    todo = iter(jobs)
    pending: dict = {}
    while True:
        while len(pending) < window:  # as the pool: not every job in the object store at once
            job = next(todo, None)
            if job is None:
                break
            pending[remote.remote(job)] = job
        if not pending:
            break
        done, _ = ray.wait(list(pending), num_returns=1)
        job = pending.pop(done[0])
        try:
            yield ray.get(done[0])
        except Exception as exc:  # the task's worker died, or its result could not travel back
            yield failed_row(job, exc), None


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of an existing ``batch.csv`` (empty when there is none); :class:`ResumeError`
    when it is not one of ours (or not a regular file: a FIFO is refused, not waited on)."""
    p = Path(path)
    try:
        data = read_regular(p)
    except OSError as exc:
        raise ResumeError(str(exc)) from None
    if data is None:
        return []
    try:
        reader = csv.DictReader(io.StringIO(data.decode("utf-8"), newline=""))
        if tuple(reader.fieldnames or ()) != BATCH_COLUMNS:
            raise ResumeError(f"{p}: not a batch.csv of this version (other columns)")
        return [r for r in reader if None not in r and all(v is not None for v in r.values())]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ResumeError(f"{p}: cannot be read: {_one_line(exc)}") from None


def _pct(xs: Sequence[float], q: float) -> float | None:
    """The q-th percentile (linear interpolation), None of nothing."""
    return float(np.percentile(xs, q)) if len(xs) else None


def _csv_row(row: BatchRow) -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in asdict(row).items():
        if k not in BATCH_COLUMNS:
            continue
        if isinstance(v, float):
            v = round(v, _DECIMALS.get(k[-1], 6))
        out[k] = "" if v is None else v
    return out


def _csv_text(rows: Sequence[dict[str, object]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=BATCH_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def existing_batch(out_dir: str | Path) -> list[str]:
    """What of a batch ``out_dir`` already holds (``batch.csv``, run files), as short phrases."""
    out = Path(out_dir)
    found = [n for n in ("batch.csv",) if os.path.lexists(out / n)]
    runs = out / "runs"
    n = sum(1 for p in runs.glob("*.json")) if runs.is_dir() else 0
    if n:
        found.append(f"{n} run file{'s' if n != 1 else ''}")
    return found


def _clear(out: Path) -> None:
    """``--force``: remove the batch files of ``out`` (``batch.csv``, ``batch.png``, the run
    files), nothing else."""
    for name in ("batch.csv", "batch.png"):
        if os.path.lexists(out / name) and not (out / name).is_dir():
            (out / name).unlink()
    runs = out / "runs"
    if runs.is_dir() and not runs.is_symlink():
        for p in runs.glob("*.json"):
            if p.is_file() or p.is_symlink():
                p.unlink()


def run_batch(
    jobs: Sequence[BatchJob],
    out_dir: str | Path,
    workers: int | None = None,
    ray_address: str | None = None,
    use_ray: bool = False,
    on_done: Callable[[BatchRow], None] | None = None,
    resume: bool = False,
    force: bool = False,
    notes: Callable[[str], None] | None = None,
) -> list[BatchRow]:
    """Run every job, writing as runs finish: one summary JSON a run under ``runs/`` and its row
    appended to ``batch.csv`` (flushed), so that an interrupted or crashed batch keeps every run
    that ended. A run that fails is a row with its ``error`` and the batch goes on. When all are
    done, ``batch.csv`` is rewritten in job order. The directory is locked for the batch
    (:func:`~sitl_bridge.outputs.lock_directory`: a second batch into it is refused at once).

    A directory that already holds a batch is refused (:class:`BatchDirError`) unless
    ``resume`` (the jobs whose row has their key, no error, valid numbers and a matching run
    file are not run again; every other job is, and ``notes`` hears which rows were refused and
    why; rows of other runs are kept) or ``force`` (its batch files are removed first).

    Returns the rows of every job in job order, read back from ``batch.csv`` and the run files
    (:func:`load_results`), so that what is printed and plotted is what the directory holds."""
    n = (os.cpu_count() or 1) if workers is None else workers
    out = Path(out_dir)
    csv_path = out / "batch.csv"
    say = notes or (lambda _line: None)
    if use_ray:  # a missing Ray or an address where nothing listens writes nothing
        _RaySession(ray_address, n).preflight()
    out.mkdir(parents=True, exist_ok=True)
    with lock_directory(out, "batch"):
        (out / "runs").mkdir(exist_ok=True)
        for name in ("batch.csv", "batch.png", *(j.run_file for j in jobs)):
            check_destination(out / name)  # before flying: not a FIFO, a device, a link
        found = existing_batch(out)
        if found and not resume and not force:
            raise BatchDirError(
                f"{out} already holds a batch ({', '.join(found)}); --resume keeps its runs and "
                "runs the others, --force removes them and starts again"
            )
        if force:
            _clear(out)
        old = read_rows(csv_path) if resume else []
        kept, refused = _resumable(out, old, jobs)
        for line in _summarise(refused):
            say(line)
        todo = [j for j in jobs if j.key not in kept]
        rows: dict[str, BatchRow] = {}
        with contextlib.ExitStack() as stack:  # Ray (when asked for) is shut down however it ends
            ray = stack.enter_context(_RaySession(ray_address, n)) if use_ray and todo else None
            fresh = not resume or not csv_path.exists()
            if fresh:
                write_atomic(csv_path, _csv_text([]))
            f = stack.enter_context(append_regular(csv_path))
            w = csv.DictWriter(f, fieldnames=BATCH_COLUMNS, lineterminator="\n")
            results = _ray(ray, todo) if ray is not None else _local(todo, n) if todo else iter(())
            for row, summ in results:
                if summ is not None:
                    try:
                        write_atomic(out / run_file(*row.identity), json.dumps(summ, indent=2))
                    except OSError as exc:
                        why = f"cannot write {run_file(*row.identity)}: {_one_line(exc)}"
                        row = replace(row, error=why)
                rows[row.key] = row
                w.writerow(_csv_row(row))
                f.flush()
                if on_done is not None:
                    on_done(row)
        keys = {j.key for j in jobs}
        names = {j.identity for j in jobs}
        # other runs' rows first, as they were (not those this batch's run files replaced)
        final = [r for r in old if r.get("key") not in keys and _identity(r) not in names]
        for j in jobs:  # then this batch's in job order, run now or kept from before
            if j.key in rows:
                final.append(_csv_row(rows[j.key]))
            elif j.key in kept:
                final.append(kept[j.key])
        write_atomic(csv_path, _csv_text(final))
    return load_results(out, jobs)


def _identity(r: dict[str, str]) -> tuple[str, int, str]:
    seed = r.get("seed", "")
    return (r.get("scenario", ""), int(seed) if seed.isdigit() else -1, r.get("backend", ""))


def _resumable(
    out: Path, old: Sequence[dict[str, str]], jobs: Sequence[BatchJob]
) -> tuple[dict[str, dict[str, str]], list[tuple[BatchJob, str]]]:
    """The rows of ``old`` that ``--resume`` keeps, by key, and the jobs that are run again
    for a reason worth saying (a row with bad numbers, a missing run file, other settings)."""
    by_key = {r["key"]: r for r in old if r.get("key")}
    by_identity = {_identity(r): r for r in old}
    kept: dict[str, dict[str, str]] = {}
    refused: list[tuple[BatchJob, str]] = []
    for j in jobs:
        r = by_key.get(j.key)
        if r is None:
            if j.identity in by_identity:
                refused.append((j, "its scenario file or settings changed since its row"))
            continue
        if r["error"]:
            continue  # a failed run: run again, as asked
        try:
            _check_row(out, r, j)
        except ValueError as exc:
            refused.append((j, str(exc)))
            continue
        kept[j.key] = r
    return kept, refused


def _summarise(refused: Sequence[tuple[BatchJob, str]], most: int = 5) -> list[str]:
    lines = [
        f"resume: running {j.spec.scenario.name} seed {j.spec.seed} ({j.spec.backend}) again: {why}"
        for j, why in refused[:most]
    ]
    if len(refused) > most:
        lines.append(f"resume: ... and {len(refused) - most} more runs again")
    return lines


_BOOLS = {"True": True, "False": False}
_INTS = ("attempts", "engaged", "failed_attempts", "disagreements", "faults")
_FLOATS = ("total_time_s", "max_decision_compute_s", "worst_spread_s", "p95_spread_s",
           "max_miss_m", "p95_miss_m", "end_time_s", "wall_s")  # fmt: skip


def _from_csv(r: dict[str, str]) -> BatchRow:
    """A row of ``batch.csv`` as read, its numbers checked: ValueError naming the column and
    the value for anything that is not what a run writes (nan, inf, negative, junk)."""

    def num(k: str):
        text = r[k]
        if text == "":
            return None
        try:
            x = int(text) if k in _INTS else float(text)
        except ValueError:
            raise ValueError(f"{k}: {text!r} is not a number") from None
        if not math.isfinite(x) or x < 0:
            raise ValueError(f"{k}: {text!r} is not a finite number >= 0")
        return x

    if r["all_engaged"] not in _BOOLS:
        raise ValueError(f"all_engaged: {r['all_engaged']!r} is not True or False")
    if not r["seed"].isdigit():
        raise ValueError(f"seed: {r['seed']!r} is not a seed")
    nums = {k: num(k) for k in (*_INTS, *_FLOATS)}
    return BatchRow(
        r["scenario"], int(r["seed"]), r["backend"], r["link"], r["key"],
        _BOOLS[r["all_engaged"]], nums["total_time_s"], nums["max_decision_compute_s"],
        nums["attempts"], nums["engaged"], nums["failed_attempts"], nums["worst_spread_s"],
        nums["p95_spread_s"], nums["max_miss_m"], nums["p95_miss_m"], nums["disagreements"],
        nums["faults"], r["unengaged_targets"], nums["end_time_s"], nums["wall_s"], r["error"],
    )  # fmt: skip


def _check_row(out: Path, r: dict[str, str], job: BatchJob) -> BatchRow:
    """The row of ``job`` as ``batch.csv`` and its run file hold it, both checked (ValueError
    saying what is wrong); its spreads and misses from the run file."""
    row = _from_csv(r)
    if row.identity != job.identity:
        raise ValueError(f"its row names {row.identity}, not the run's {job.identity}")
    path = out / job.run_file
    try:
        data = read_regular(path, 64 << 20)
    except OSError as exc:
        raise ValueError(f"{job.run_file}: {exc}") from None
    if data is None:
        raise ValueError(f"{job.run_file} is missing")
    try:
        summ = json.loads(data)
        from_file = _row(job.key, summ)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{job.run_file} is not a run's summary ({_one_line(exc)})") from None
    if from_file.identity != job.identity or from_file.all_engaged != row.all_engaged:
        raise ValueError(f"{job.run_file} does not match its row")
    return replace(row, spreads_s=from_file.spreads_s, misses_m=from_file.misses_m)


def load_results(out_dir: str | Path, jobs: Sequence[BatchJob]) -> list[BatchRow]:
    """The rows of ``jobs`` (in job order) as ``out_dir`` holds them: ``batch.csv``'s row of
    each job's key, with the spreads and misses of its run file; a job whose row or run file
    is missing or bad comes back as a failed row saying so."""
    out = Path(out_dir)
    by_key = {r["key"]: r for r in read_rows(out / "batch.csv")}
    result = []
    for j in jobs:
        r = by_key.get(j.key)
        if r is None:
            result.append(failed_row(j, LookupError("no row in batch.csv")))
        elif r["error"]:
            result.append(_from_csv(r))
        else:
            try:
                result.append(_check_row(out, r, j))
            except ValueError as exc:
                result.append(failed_row(j, exc))
    return result


def describe(rows: Sequence[BatchRow]) -> str:
    """The printed summary of a batch: share of runs with every target engaged, and p50 / p95 /
    max of the spreads of every engaged attempt and the misses of every arrival, from the run
    files (``rows`` as :func:`load_results` reads them: runs kept by ``--resume`` count with
    every engagement, as the runs flown now)."""
    failed = [r for r in rows if r.error]
    n = len(rows)
    rows = [r for r in rows if not r.error]
    all_eng = sum(r.all_engaged for r in rows)
    totals = [r.total_time_s for r in rows if r.total_time_s is not None]
    spreads = [x for r in rows for x in r.spreads_s]
    misses = [x for r in rows for x in r.misses_m]
    decisions = [r.max_decision_compute_s for r in rows if r.max_decision_compute_s is not None]
    walls = [r.wall_s for r in rows if r.wall_s]
    sim = sum(r.end_time_s or 0.0 for r in rows)

    def pcts(xs: Sequence[float], unit: str) -> str:
        if not xs:
            return "-"
        p50, p95 = (float(np.percentile(xs, q)) for q in (50, 95))
        return f"p50 {p50:.4f} {unit}  p95 {p95:.4f} {unit}  max {max(xs):.4f} {unit}"

    lines = [
        f"runs: {n}   all targets engaged: {all_eng}/{n} ({100.0 * all_eng / max(n, 1):.1f} %)   "
        f"failed attempts: {sum(r.failed_attempts or 0 for r in rows)}   "
        f"faults: {sum(r.faults or 0 for r in rows)}   "
        f"disagreements: {sum(r.disagreements or 0 for r in rows)}"
        + (f"   failed runs: {len(failed)}" if failed else ""),
        f"spread ({len(spreads)} engagements): {pcts(spreads, 's')}",
        f"miss ({len(misses)} arrivals): {pcts(misses, 'm')}",
        f"total time: {pcts(totals, 's')}",
        f"max decision compute: {pcts(decisions, 's')}",
    ]
    if walls:
        rate = sim / sum(walls)
        lines.append(f"run wall time: {sum(walls):.1f} s in all, {rate:.1f} simulated s per wall s")
    lines += [f"run {r.scenario} seed {r.seed} ({r.backend}) failed: {r.error}" for r in failed[:5]]
    if len(failed) > 5:
        lines.append(f"... and {len(failed) - 5} more failed runs (the error column of batch.csv)")
    return "\n".join(lines)


def _kept(value: float | None) -> tuple[float, ...]:
    return () if value is None else (value,)


def figure_samples(summaries: Sequence[dict]) -> dict[str, dict[str, list[float]]]:
    """What batch.png shows, from the runs' summaries (the run JSONs), by backend: ``spreads``
    of the engaged attempts of two vehicles or more (one vehicle's spread is 0 by definition),
    ``misses`` of every arrival of an engaged attempt, and ``singles`` (engagements by one
    vehicle, left out of the spreads)."""
    out: dict[str, dict[str, list[float]]] = {}
    for summ in summaries:
        b = out.setdefault(summ.get("backend", "?"), {"spreads": [], "misses": [], "singles": []})
        for e in summ.get("engagements", ()):
            if not e.get("engaged"):
                continue
            b["misses"] += [float(d) for d in e.get("miss_m", {}).values() if d is not None]
            if len(e.get("vehicles", ())) >= 2 and e.get("spread_s") is not None:
                b["spreads"].append(float(e["spread_s"]))
            else:
                b["singles"].append(0.0)
    return out


def batch_figure(
    rows: Sequence[BatchRow],
    summaries: Sequence[dict],
    goals: dict[str, tuple[float, float]] | None = None,
) -> Any:
    """batch.png's figure (the caller closes it): spread and miss histograms by backend, with
    the scenarios' names, their goals (``goals``: scenario -> (simultaneity tolerance s, capture
    radius m)) as lines, a count axis on a log scale so that the tail shows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    samples = figure_samples(summaries)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), dpi=100)
    goals = goals or {}
    tolerances = sorted({g[0] for g in goals.values()})
    radii = sorted({g[1] for g in goals.values()})
    singles = sum(len(v["singles"]) for v in samples.values())
    for ax, key, label, lines, unit in (
        (axes[0], "spreads", "spread (s)", tolerances, "simultaneity tolerance"),
        (axes[1], "misses", "miss (m)", radii, "capture radius"),
    ):
        values = [x for v in samples.values() for x in v[key]]
        top = max([*values, 1e-9])
        bins = np.linspace(0.0, top * 1.02, 41)  # 0 to past the largest value: the whole tail
        for b in sorted(samples):
            xs = samples[b][key]
            if xs:
                ax.hist(xs, bins=bins, alpha=0.6, label=f"{b} ({len(xs)})")
        u = label[-2]  # s or m
        for value in lines:
            if value <= 3.0 * top:
                ax.axvline(value, color="r", ls="--", lw=1.2, label=f"{unit} {value:g} {u}")
            else:  # far beyond every value: named in the key, not drawn (it would crush them)
                ax.plot([], [], color="r", ls="--", lw=1.2,
                        label=f"{unit} {value:g} {u} (beyond the axis)")  # fmt: skip
        ax.set_yscale("log")  # the tail's single counts stay visible beside the peak
        ax.set_ylim(bottom=0.5)  # a bin of one is a bar, not the axis line
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_xlabel(label)
        ax.set_ylabel("count (log)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(
        "engagements by 2+ vehicles" + (f" ({singles} by one left out)" if singles else ""),
        fontsize=9,
    )
    axes[1].set_title("every arrival of an engagement", fontsize=9)
    ok = [r for r in rows if not r.error]
    names = sorted({r.scenario for r in rows})
    shown = ", ".join(names[:3]) + (f" (+{len(names) - 3} more)" if len(names) > 3 else "")
    n_all = sum(r.all_engaged for r in ok)
    fig.suptitle(f"{shown}: {len(rows)} runs, {n_all} with every target engaged")
    return fig


def plot_batch(
    rows: Sequence[BatchRow],
    path: str | Path,
    summaries: Sequence[dict] | None = None,
    goals: dict[str, tuple[float, float]] | None = None,
) -> None:
    """``batch.png`` (matplotlib imported only here), from the runs' JSON files beside it
    (``summaries`` None: read from ``runs/`` next to ``path``, for every row without error)."""
    if summaries is None:
        summaries = []
        for r in rows:
            f = Path(path).parent / run_file(*r.identity)
            if not r.error and f.is_file():
                summaries.append(json.loads(f.read_text(encoding="utf-8")))
    fig = batch_figure(rows, summaries, goals)
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    write_atomic(path, buf.getvalue())
