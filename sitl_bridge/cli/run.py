"""``sitl-bridge run``: fly one scenario and write its outputs."""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from sitl_bridge.cli.common import (
    DEFAULT_GCS,
    Progress,
    UsageError,
    add_allow_sysid,
    add_backend,
    add_link_options,
    add_signing_key,
    check_airframes,
    check_out_dir,
    check_tlog,
    check_urls,
    check_workers,
    signing_key,
)

if TYPE_CHECKING:
    from sitl_bridge.runspec import RunSpec
    from sitl_bridge.scenario import Scenario


def cmd_run(args: argparse.Namespace) -> int:
    from sitl_bridge.outputs import OutputError
    from sitl_bridge.report import RUN_FILES, engagement_table, write_outputs
    from sitl_bridge.runner import run, worker_pool
    from sitl_bridge.signals import (
        sigints,
        signals_through_solvers,
        stopped_by,
        stopped_status,
        watch_signals,
    )

    spec = _run_spec(args)
    scenario = spec.scenario
    check_workers(args.workers)
    out_dir = f"runs/{scenario.name}" if args.out is None else args.out
    warnings = check_airframes(scenario, args.backend)
    # before flying: a run must not end in an unwritable directory
    check_out_dir(out_dir, RUN_FILES if not args.no_plot else RUN_FILES[:2], replaced=RUN_FILES)
    for line in warnings:
        print(f"warning: {line}", file=sys.stderr)
    progress = Progress(f"{scenario.name} ({args.backend})", scenario.planner.max_time_s)
    watch_signals()
    interrupts = sigints()

    def step(t: float) -> None:
        if sigints() > interrupts:  # an interrupt a solver call swallowed
            raise KeyboardInterrupt
        progress.update(t)

    try:
        with (
            signals_through_solvers(),
            worker_pool(_workers(args.workers, scenario)) as (map_fn, n),
        ):
            result = run(spec, map_fn=map_fn, parallel_tasks=n, progress=step)
    except OutputError as exc:  # the --tlog, when it is completed (a full disk)
        progress.close()
        raise UsageError(f"--tlog: {exc}") from None
    except OSError as exc:  # a socket that cannot be bound
        progress.close()
        raise UsageError(f"{exc.filename or 'link'}: {exc.strerror or exc}") from None
    except KeyboardInterrupt:
        progress.close()
        print(f"{stopped_by()} at {progress.shown} s simulated; nothing written", file=sys.stderr)
        return stopped_status()
    progress.close()
    try:
        write_outputs(result, out_dir, plot=not args.no_plot)
    except OutputError as exc:
        raise UsageError(f"--out: {exc}") from None
    except KeyboardInterrupt:
        print(f"{stopped_by()} while writing the outputs; none written", file=sys.stderr)
        return stopped_status()
    print(engagement_table(result))
    print(
        f"outputs: {out_dir}/summary.json, trajectory.csv"
        + ("" if args.no_plot else ", trajectory.png")
        + (f", {args.tlog}" if args.tlog else "")
    )
    return 0


def _workers(workers: int | None, scenario: Scenario) -> int:
    """``--workers``, or (not given) a pool only where it pays for the scenario's size."""
    if workers is not None:
        return workers
    from sitl_bridge.parallel import choose_map

    c = choose_map(len(scenario.vehicles), len(scenario.targets), os.cpu_count() or 1,
                   scenario.planner.formulation)  # fmt: skip
    return c.workers if c.use_pool else 1


def _run_spec(args: argparse.Namespace) -> RunSpec:
    """The :class:`~sitl_bridge.runspec.RunSpec` of ``run``'s options (every number checked
    there, once); a bad scenario or setting is a :class:`UsageError`."""
    from sitl_bridge.runspec import RunSpec, RunSpecError, default_link
    from sitl_bridge.scenario import ScenarioError
    from sitl_bridge.world.backends import check_scenario

    mavlink_only = [
        name for name, given in (
            ("--realtime", args.realtime is not None), ("--gcs", args.gcs), ("--tlog", args.tlog),
            ("--allow-sysid", args.allow_sysid), ("--signing-key", args.signing_key),
        ) if given
    ]  # fmt: skip
    link = args.link or default_link(args.backend)
    note = None  # said once the options are known to be good
    if args.link is None and link == "direct" and mavlink_only:
        # what a user of these options expects: the aircraft on MAVLink (seen by a GCS)
        link = "mavlink"
        note = (f"note: {' and '.join(mavlink_only)} on {args.backend}: --link mavlink (the "
                "aircraft as MAVLink systems, so that a ground station sees them)")  # fmt: skip
    elif link == "direct" and args.realtime is not None and not args.gcs:
        note = ("note: --link direct: nothing is sent to a ground station (--link mavlink "
                "mirrors the run to udpout:127.0.0.1:14550)")  # fmt: skip
    gcs = list(args.gcs or [])
    if not gcs and args.realtime is not None and link == "mavlink":
        gcs = [DEFAULT_GCS]  # where QGroundControl listens
    check_urls("--gcs", gcs)
    if args.tlog:
        check_tlog(args.tlog)
    try:
        spec = RunSpec.from_file(
            args.scenario, seed=args.seed, backend=args.backend,
            link=link if args.link is None else args.link,
            latency_s=args.latency_s, impair=args.impair, realtime=args.realtime,
            charge_compute=args.charge_compute, gcs=tuple(gcs), tlog=args.tlog,
            allow_sysids=tuple(args.allow_sysid or ()),
            signing_key=signing_key(args) if link == "mavlink" else args.signing_key,
        )  # fmt: skip
        check_scenario(spec.scenario, args.backend)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    except RunSpecError as exc:
        raise UsageError(exc.as_option()) from None
    if note:
        print(note, file=sys.stderr)
    return spec


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``run``'s options."""
    run = sub.add_parser(
        "run",
        help="fly one scenario and write summary.json, trajectory.csv, trajectory.png",
        description=(
            "Fly one scenario file (YAML, see scenarios/) to its end with the paper's control "
            "strategy: dynamic allocation, time-optimal cooperative moves, loiter and straight "
            "flight. Prints a table of engagements; exits 0 when it ran (whether or not every "
            "target was engaged) and 2 with one 'error: FILE: key.path: reason' line for bad "
            "input."
        ),
    )
    run.add_argument("scenario", help="scenario file (YAML)")
    add_backend(run)
    run.add_argument("--out", help="output directory (default runs/<scenario name>)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument(
        "--workers", type=int,
        help="worker processes for the per-vehicle solves (default: a pool of one per core only "
        "where it pays for the scenario's size, else none; 1: none)",
    )  # fmt: skip
    run.add_argument("--no-plot", action="store_true", help="skip trajectory.png")
    add_link_options(run)
    run.add_argument(
        "--gcs", action="append", metavar="URL",
        help="mirror every vehicle to a ground station (repeatable): udpout:HOST:PORT sends "
        "there (QGroundControl listens on udpout:127.0.0.1:14550, the default with --realtime), "
        "udpin:HOST:PORT listens; its commands are routed by target sysid (needs --link mavlink)",
    )  # fmt: skip
    run.add_argument(
        "--realtime", nargs="?", type=float, const=1.0, metavar="FACTOR",
        help="follow the wall clock (times FACTOR, default 1) instead of lockstep, for people "
        "watching in a ground station",
    )  # fmt: skip
    run.add_argument(
        "--tlog", metavar="FILE",
        help="write every MAVLink message of the run to FILE (.tlog, stamped with simulated time "
        "from 2026-01-01T00:00:00Z; MAVExplorer, QGroundControl and pymavlink read it)",
    )  # fmt: skip
    add_allow_sysid(run)
    add_signing_key(run, "both sides of the mavlink link sign and check every frame")
    run.set_defaults(func=cmd_run)
