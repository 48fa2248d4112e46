"""Many scenario runs: local worker processes, or a Ray cluster (imported only when asked for).

Each run is independent (its own backend, strategy and seeded generator), so runs are the unit
of parallel work; inside a run the per-vehicle solves use plain ``map``."""

from __future__ import annotations

import contextlib
import csv
import io
import json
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

from sitl_bridge.report import summary
from sitl_bridge.runner import default_link, run
from sitl_bridge.safety import ignore_sigint, json_safe, sigints, terminate_pool
from sitl_bridge.scenario import Scenario

BATCH_COLUMNS = (
    "scenario", "seed", "backend", "link", "all_engaged", "total_time_s", "max_decision_compute_s",
    "attempts", "engaged", "failed_attempts", "worst_spread_s", "p95_spread_s", "max_miss_m",
    "p95_miss_m", "disagreements", "faults", "unengaged_targets", "end_time_s", "wall_s", "error",
)  # fmt: skip
MAX_RUNS = 100_000  # runs in one batch (scenarios x seeds)
MAX_SEED = 2**32 - 1


@dataclass(frozen=True)
class BatchRow:
    """One run of a batch; a run that failed has its ``error`` (one line) and no results."""

    scenario: str
    seed: int
    backend: str
    link: str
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
    # not columns: every engaged attempt's spread and every arrival's miss, for the summary
    spreads_s: tuple[float, ...] = ()
    misses_m: tuple[float, ...] = ()

    @property
    def key(self) -> tuple[str, int, str]:
        return (self.scenario, self.seed, self.backend)


class ResumeError(ValueError):
    """``--resume`` with a ``batch.csv`` that is not one of ours."""


class RayError(RuntimeError):
    """Ray is not installed or its cluster cannot be reached (the ``--ray`` option's fault)."""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if len(text) > 300:
        text = text[:300] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def failed_row(
    scenario: Scenario,
    backend: str,
    exc: BaseException,
    wall_s: float | None = None,
    link: str | None = None,
) -> BatchRow:
    """The row of a run that raised ``exc``."""
    return BatchRow(
        scenario.name, scenario.seed, backend, link or default_link(backend), False, None,
        None, None, None, None, None, None, None, None, None, None, "", None, wall_s,
        _one_line(exc),
    )  # fmt: skip


def run_file(scenario: str, seed: int, backend: str) -> str:
    """A run's summary JSON under the batch directory."""
    return f"runs/{scenario}_seed{seed}_{backend}.json"


def run_one(job: tuple) -> tuple[BatchRow, dict | None]:
    """One run (top-level so that worker processes and Ray can call it): ``(scenario,
    backend)``, ``(scenario, backend, link)`` (None: the backend's default link) or
    ``(scenario, backend, link, options)`` (keyword arguments of ``run``). A run that
    raises (a solver's ``RuntimeError``, anything) is a row with its ``error``, not the batch's
    end."""
    scenario, backend = job[:2]
    link = job[2] if len(job) > 2 else None
    options = job[3] if len(job) > 3 else {}
    wall0 = time.perf_counter()
    interrupts = sigints()
    try:
        result = run(scenario, backend, link=link, **options)
        engaged = [a for a in result.attempts if a.engaged]
        spreads = tuple(a.spread_s for a in engaged)
        misses = tuple(d for a in engaged for _, d in a.miss_m)
        row = BatchRow(
            scenario.name, scenario.seed, backend, result.link, result.all_engaged,
            result.total_time_s, result.max_decision_compute_s, len(result.attempts),
            len(engaged), len(result.attempts) - len(engaged), _pct(spreads, 100),
            _pct(spreads, 95), _pct(misses, 100), _pct(misses, 95), len(result.disagreements),
            len(result.faults), " ".join(str(j) for j, _ in result.unengaged),
            result.end_time_s, result.wall_s, "", spreads, misses,
        )  # fmt: skip
        return row, json_safe(summary(result))
    except Exception as exc:
        if sigints() > interrupts:  # Ctrl-C, which a solver call reported as its own error
            raise KeyboardInterrupt from None
        return failed_row(scenario, backend, exc, time.perf_counter() - wall0, link), None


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


def _local(jobs: Sequence[tuple], workers: int) -> Iterator[tuple[BatchRow, dict]]:
    if workers <= 1:
        yield from map(run_one, jobs)
        return
    # Workers ignore SIGINT: Ctrl-C is the parent's, which ends them (no traceback from each,
    # and no waiting for a solver call that does not hear the interrupt).
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), initializer=ignore_sigint)
    todo = iter(jobs)
    pending: dict[Future, tuple[Scenario, str]] = {}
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
                scenario, backend, *link = pending.pop(f)
                try:
                    out = f.result()
                except Exception as exc:  # the worker died, or its result could not travel back
                    out = failed_row(scenario, backend, exc, None, (link or [None])[0]), None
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

    def __enter__(self):
        import logging
        import tempfile

        try:
            import ray
        except ImportError:
            raise RayError(
                "Ray is not installed: pip install 'sitl-bridge[ray]' (or pip install ray)"
            ) from None
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
        where = ray_address(self.address) if self.address else None
        if where is not None:
            _reachable(*where, RAY_CONNECT_TIMEOUT_S)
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


def _ray(ray, jobs: Sequence[tuple]) -> Iterator[tuple[BatchRow, dict | None]]:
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
            yield failed_row(job[0], job[1], exc, None, job[2] if len(job) > 2 else None), None


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of an existing ``batch.csv`` (empty when there is none); :class:`ResumeError`
    when it is not one of ours."""
    p = Path(path)
    if not p.exists():
        return []
    try:
        with p.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != BATCH_COLUMNS:
                raise ResumeError(f"{p}: not a batch.csv of this version (other columns)")
            return [r for r in reader if None not in r and all(v is not None for v in r.values())]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ResumeError(f"{p}: cannot be read: {_one_line(exc)}") from None


def _pct(xs: Sequence[float], q: float) -> float | None:
    """The q-th percentile (linear interpolation), None of nothing."""
    return float(np.percentile(xs, q)) if len(xs) else None


def _csv_row(row: BatchRow) -> dict[str, object]:
    return {k: ("" if v is None else v) for k, v in asdict(row).items() if k in BATCH_COLUMNS}


def run_batch(
    jobs: Sequence[tuple],
    out_dir: str | Path,
    workers: int | None = None,
    ray_address: str | None = None,
    use_ray: bool = False,
    on_done: Callable[[BatchRow], None] | None = None,
    resume: bool = False,
) -> list[BatchRow]:
    """Run every job, writing as runs finish: one summary JSON a run under ``runs/`` and its row
    appended to ``batch.csv`` (flushed), so that an interrupted or crashed batch keeps every run
    that ended. A run that fails is a row with its ``error`` and the batch goes on. When all are
    done, ``batch.csv`` is rewritten in job order. ``resume``: the jobs that already have a row
    without error in ``batch.csv`` are not run again (their rows are kept, and so are the rows
    of other jobs); returns the rows of every job, in job order."""
    n = (os.cpu_count() or 1) if workers is None else workers
    out = Path(out_dir)
    csv_path = out / "batch.csv"
    old = read_rows(csv_path) if resume else []
    kept = {_key(r): r for r in old if not r["error"] and _parses(r)}
    todo = [j for j in jobs if (j[0].name, j[0].seed, j[1]) not in kept]
    rows: dict[tuple[str, int, str], BatchRow] = {}
    with contextlib.ExitStack() as stack:  # Ray (when asked for) is shut down however it ends
        ray = stack.enter_context(_RaySession(ray_address, n)) if use_ray and todo else None
        (out / "runs").mkdir(parents=True, exist_ok=True)
        fresh = not resume or not csv_path.exists()
        with csv_path.open("w" if fresh else "a", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=BATCH_COLUMNS, lineterminator="\n")
            if fresh:
                w.writeheader()
                f.flush()
            results = _ray(ray, todo) if ray is not None else _local(todo, n) if todo else iter(())
            for row, summ in results:
                if summ is not None:
                    try:
                        _write_atomic(out / run_file(*row.key), json.dumps(summ, indent=2))
                    except OSError as exc:
                        why = f"cannot write {run_file(*row.key)}: {_one_line(exc)}"
                        row = replace(row, error=why)
                rows[row.key] = row
                w.writerow(_csv_row(row))
                f.flush()
                if on_done is not None:
                    on_done(row)
    keys = {(j[0].name, j[0].seed, j[1]) for j in jobs}
    final = [r for r in old if _key(r) not in keys]  # other batches' rows first, as they were
    result = []
    for s, b, *_ in jobs:  # then this batch's in job order, run now or kept from before
        key = (s.name, s.seed, b)
        if key in rows:
            result.append(rows[key])
            final.append(_csv_row(rows[key]))
        elif key in kept:
            result.append(_from_csv(kept[key]))
            final.append(kept[key])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=BATCH_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(final)
    _write_atomic(csv_path, buf.getvalue())
    return result


def _key(r: dict[str, str]) -> tuple[str, int, str]:
    seed = r["seed"]
    return (r["scenario"], int(seed) if seed.isdigit() else -1, r["backend"])


def _parses(r: dict[str, str]) -> bool:
    try:
        _from_csv(r)
    except ValueError:
        return False
    return True


def _from_csv(r: dict[str, str]) -> BatchRow:
    def num(k: str, kind: type = float):
        return None if r[k] == "" else kind(r[k])

    return BatchRow(
        r["scenario"], int(r["seed"]), r["backend"], r["link"], r["all_engaged"] == "True",
        num("total_time_s"), num("max_decision_compute_s"), num("attempts", int),
        num("engaged", int), num("failed_attempts", int), num("worst_spread_s"),
        num("p95_spread_s"), num("max_miss_m"), num("p95_miss_m"), num("disagreements", int),
        num("faults", int), r["unengaged_targets"], num("end_time_s"), num("wall_s"), r["error"],
    )  # fmt: skip


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:  # an error, or a signal mid-write: no stray temporary file
        tmp.unlink(missing_ok=True)
        raise


def describe(rows: Sequence[BatchRow]) -> str:
    """The printed summary of a batch: share of runs with every target engaged, and p50 / p95 /
    max of the spreads of every engaged attempt and the misses of every arrival (runs of this
    batch; runs kept by ``--resume`` count by their rows' figures)."""
    failed = [r for r in rows if r.error]
    n = len(rows)
    rows = [r for r in rows if not r.error]
    all_eng = sum(r.all_engaged for r in rows)
    totals = [r.total_time_s for r in rows if r.total_time_s is not None]
    spreads = [x for r in rows for x in (r.spreads_s or _kept(r.worst_spread_s))]
    misses = [x for r in rows for x in (r.misses_m or _kept(r.max_miss_m))]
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
            f = Path(path).parent / run_file(*r.key)
            if not r.error and f.is_file():
                summaries.append(json.loads(f.read_text(encoding="utf-8")))
    fig = batch_figure(rows, summaries, goals)
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, p)
