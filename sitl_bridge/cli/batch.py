"""``sitl-bridge batch``: many scenarios x seeds, headless."""

from __future__ import annotations

import argparse
import os
import sys

from sitl_bridge.cli.common import (
    Progress,
    UsageError,
    add_backend,
    add_link_options,
    check_out_dir,
    check_scenario,
    check_workers,
)


def cmd_batch(args: argparse.Namespace) -> int:
    from sitl_bridge.batch import (
        MAX_RUNS,
        BatchDirError,
        RayError,
        ResumeError,
        describe,
        parse_seeds,
        ray_address,
        run_batch,
    )
    from sitl_bridge.outputs import DirectoryLockedError
    from sitl_bridge.runspec import BatchJob, RunSpec, RunSpecError, read_scenario
    from sitl_bridge.scenario import ScenarioError
    from sitl_bridge.signals import stopped_by, stopped_status, watch_signals

    try:
        seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    check_workers(args.workers)
    if args.ray:
        try:
            ray_address(args.ray)
        except ValueError as exc:
            raise UsageError(f"--ray: {exc}") from None
    if len(args.scenarios) * (len(seeds) if seeds is not None else 1) > MAX_RUNS:
        raise UsageError(f"--seeds: at most {MAX_RUNS} runs in a batch (scenarios x seeds), got "
                         f"{len(args.scenarios)} x {len(seeds or ())}")  # fmt: skip
    settings = {
        "backend": args.backend, "link": args.link, "latency_s": args.latency_s,
        "impair": args.impair, "jitter": args.jitter, "charge_compute": args.charge_compute,
    }  # fmt: skip
    jobs: list[BatchJob] = []
    goals: dict[str, tuple[float, float]] = {}  # for batch.png: tolerance s, capture radius m
    names: dict[str, str] = {}
    files: dict[str, str] = {}
    for path in args.scenarios:
        real = os.path.realpath(path)
        if real in files:
            raise UsageError(f"{path}: given twice (also as {files[real]}); each file runs "
                             "once per seed")  # fmt: skip
        files[real] = path
        try:
            sc, sha = read_scenario(path)
        except ScenarioError as exc:
            raise UsageError(str(exc)) from None
        check_scenario(sc, args.backend)
        if names.setdefault(sc.name, path) != path:
            raise UsageError(f"{path}: name: {sc.name!r} is also the name of "
                             f"{names[sc.name]} (runs are filed by name and seed)")  # fmt: skip
        goals[sc.name] = (sc.planner.simultaneity_tolerance_s, sc.planner.capture_radius_m)
        for seed in seeds if seeds is not None else (sc.seed,):
            try:
                spec = RunSpec.of(sc, seed=seed, scenario_sha256=sha, **settings)
            except RunSpecError as exc:
                raise UsageError(exc.as_option()) from None
            jobs.append(BatchJob(spec))
    outputs = {"batch.csv", "batch.png", *(j.run_file for j in jobs)}
    # before flying: the batch must not end in an unwritable directory
    check_out_dir(args.out, sorted(outputs, key=len, reverse=True))
    if args.resume and args.force:
        raise UsageError("--resume and --force: one or the other (keep the runs, or remove them)")
    progress = Progress(f"batch ({args.backend})", len(jobs), unit="run")
    watch_signals()
    try:
        rows = run_batch(
            jobs, args.out, args.workers, args.ray, use_ray=args.ray is not None,
            on_done=lambda _row: progress.update(progress.shown + 1), resume=args.resume,
            force=args.force, notes=lambda line: print(line, file=sys.stderr),
        )  # fmt: skip
    except RayError as exc:
        raise UsageError(f"--ray: {exc}") from None
    except ResumeError as exc:
        raise UsageError(f"--resume: {exc}") from None
    except (BatchDirError, DirectoryLockedError) as exc:
        raise UsageError(f"--out: {exc}") from None
    except OSError as exc:
        raise UsageError(
            f"--out: cannot write {exc.filename or args.out}: {exc.strerror or exc}"
        ) from None
    except KeyboardInterrupt:
        progress.close()
        print(f"{stopped_by()}: {progress.shown} of {len(jobs)} runs done; their rows are in "
              f"{args.out}/batch.csv (--resume runs the rest)", file=sys.stderr)  # fmt: skip
        return stopped_status()
    finally:
        progress.close()
    print(describe(rows))
    plotted = ""
    if not args.no_plot and any(not r.error for r in rows):
        from sitl_bridge.batch import plot_batch

        plot_batch(rows, os.path.join(args.out, "batch.png"), goals=goals)
        plotted = f", {args.out}/batch.png"
    print(f"outputs: {args.out}/batch.csv, {args.out}/runs/{plotted}")
    failed = [r for r in rows if r.error]
    if failed:
        print(f"error: {len(failed)} of {len(rows)} runs failed (the error column of "
              f"{args.out}/batch.csv says why)", file=sys.stderr)  # fmt: skip
        return 1
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``batch``'s options."""
    batch = sub.add_parser(
        "batch",
        help="run many scenarios x seeds headless; batch.csv and a printed summary",
        description=(
            "Run every scenario for every seed (headless, as fast as the CPU allows), in "
            "worker processes or on a Ray cluster. Writes DIR/batch.csv (one row a run) and "
            "DIR/runs/<scenario>_seed<N>_<backend>.json (each run's summary.json); the printed "
            "summary and DIR/batch.png are read back from them. One batch at a time in a DIR "
            "(it is locked while the batch runs); a DIR that already holds a batch needs "
            "--resume or --force."
        ),
    )
    batch.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files")
    batch.add_argument(
        "--seeds", metavar="A:B",
        help="the seeds A, A+1, ..., B-1 (B excluded, as Python's range: 1:101 is the 100 seeds "
        "1..100), or N for the one seed N (default: each file's own seed)",
    )  # fmt: skip
    add_backend(batch)
    batch.add_argument(
        "--workers", type=int, help="worker processes (default: one per core; 1: none)"
    )
    batch.add_argument(
        "--ray", nargs="?", const="", metavar="ADDRESS",
        help="run on Ray: alone, a local cluster of --workers CPUs for this batch; ADDRESS "
        "(HOST:PORT, auto or ray://HOST:PORT): that cluster, to which the batch carries the "
        "package (a runtime environment), so nodes need no checkout; needs the 'ray' extra",
    )  # fmt: skip
    batch.add_argument("--out", default="runs/batch", help="output directory")
    add_link_options(batch)
    batch.add_argument(
        "--jitter", action="store_true",
        help="move every vehicle's start by the seed (up to 500 m, 20 deg, 5 m/s), so that one "
        "file gives many different runs",
    )  # fmt: skip
    batch.add_argument("--no-plot", action="store_true", help="skip batch.png")
    batch.add_argument(
        "--resume", action="store_true",
        help="keep the runs DIR/batch.csv already has (without error, with the same scenario "
        "file and settings, valid numbers and their run file) and run only the others; a DIR "
        "that holds a batch needs --resume or --force",
    )  # fmt: skip
    batch.add_argument(
        "--force", action="store_true",
        help="remove the batch DIR already holds (batch.csv, batch.png, runs/*.json) and start "
        "again",
    )  # fmt: skip
    batch.set_defaults(func=cmd_batch)
