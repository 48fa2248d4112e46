"""The ``sitl-bridge`` command line.

Subcommands: ``run`` (one scenario), ``batch`` (many), ``solve`` (one time-optimal control
problem), ``identify`` (fit model (1) to a JSBSim airframe). Exit code 2 and one line
``error: ...`` on stderr for bad input."""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import TYPE_CHECKING

from planners.model import BUILTIN_TYPES, CommandPlan, RatePlan, State, compass_deg_to_theta

if TYPE_CHECKING:
    from sitl_bridge.runspec import RunSpec
    from sitl_bridge.scenario import Scenario


class UsageError(Exception):
    """Bad command-line input; printed as one ``error:`` line, exit code 2."""


class _HelpFormatter(argparse.HelpFormatter):
    """Every option's default in ``--help`` (unless its text already says it)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            not action.option_strings
            or default is None
            or default is argparse.SUPPRESS
            or isinstance(default, bool)
            or "(default" in text
        ):
            return text
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one ``error:`` line (exit 2) like every other bad input;
    ``--help`` shows the usage and every default."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def _floats(text: str, count: int, what: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != count:
        raise UsageError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"{what}: not a number in {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{what}: numbers must be finite, got {text!r}")
    return values


def _plan_json(plan: RatePlan | CommandPlan | None) -> dict | None:
    if plan is None:
        return None
    if isinstance(plan, RatePlan):
        return {
            "kind": "heading_rate_pieces",
            "omega_dps": [math.degrees(o) for o in plan.omega_rps],
            "v_bar_mps": list(plan.v_bar_mps),
            "tau_s": list(plan.tau_s),
        }
    return {
        "kind": "heading_command_pieces",
        "theta_bar_deg": [math.degrees(t) for t in plan.theta_bar_rad],
        "v_bar_mps": list(plan.v_bar_mps),
        "dt_piece_s": plan.dt_piece_s,
    }


def cmd_solve(args: argparse.Namespace) -> int:
    from planners import cptd
    from planners.dubins import min_time_lower_bound_s

    if args.type not in BUILTIN_TYPES:
        raise UsageError(f"--type: unknown vehicle type {args.type!r} ({', '.join(BUILTIN_TYPES)})")
    vt = BUILTIN_TYPES[args.type]
    x, y, heading_deg, speed = _floats(args.pose, 4, "--pose")
    tx, ty = _floats(args.target, 2, "--target")
    from sitl_bridge.scenario import MAX_DISTANCE_M, MAX_RADIUS_M, MAX_TIME_S

    for what, (px, py) in (("--pose", (x, y)), ("--target", (tx, ty))):
        if math.hypot(px, py) > MAX_DISTANCE_M:
            raise UsageError(f"{what}: ({px:g}, {py:g}) is beyond {MAX_DISTANCE_M / 1000:g} km of "
                             "the origin (the local frame's scale)")  # fmt: skip
    if not vt.v_min_mps <= speed <= vt.v_max_mps:
        raise UsageError(
            f"--pose: speed {speed} m/s outside {vt.name}'s {vt.v_min_mps}..{vt.v_max_mps} m/s"
        )
    from sitl_bridge.runspec import RunSpecError, check_number

    try:
        check_number("heading", heading_deg, "heading_deg")
    except RunSpecError as exc:
        raise UsageError(f"--pose: {exc}") from None
    state = State(x, y, compass_deg_to_theta(heading_deg), speed)
    from sitl_bridge.scenario import MAX_N_P, MAX_P

    if not 1 <= args.n_p <= MAX_N_P:
        raise UsageError(f"--n-p: must be 1..{MAX_N_P}, got {args.n_p}")
    if not 1 <= args.p <= MAX_P:
        raise UsageError(f"--p: must be 1..{MAX_P}, got {args.p}")
    common = {"n_p": args.n_p, "p": args.p}
    out: dict = {}
    if args.problem == 1:
        sol = cptd.solve_problem1(state, (tx, ty), vt, args.formulation, **common)
        out["dubins_lower_bound_s"] = min_time_lower_bound_s(
            x, y, state.theta_rad, tx, ty, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
        )
    elif args.problem == 2:
        if args.time_s is None:
            raise UsageError("--time-s: required for --problem 2")
        if not (math.isfinite(args.time_s) and 0 < args.time_s <= MAX_TIME_S):
            raise UsageError(f"--time-s: must be > 0 and at most {MAX_TIME_S:g} s (one day), "
                             f"got {args.time_s:g}")  # fmt: skip
        sol = cptd.solve_problem2(state, (tx, ty), vt, args.time_s, args.formulation, **common)
    else:
        if not (math.isfinite(args.radius_m) and 0 < args.radius_m <= MAX_RADIUS_M):
            raise UsageError(f"--radius-m: must be > 0 and at most {MAX_RADIUS_M:g} m, "
                             f"got {args.radius_m:g}")  # fmt: skip
        circ = {"ccw": 1, "cw": -1, "auto": 0}[args.circulation]
        sol = cptd.solve_problem3(
            state, (tx, ty), args.radius_m, vt, circ, args.formulation, **common
        )
        out["circulation"] = {1: "ccw", -1: "cw", 0: None}[sol.circulation]
    result = {
        "status": sol.status,
        "time_s": sol.time_s,
        "wall_s": sol.wall_s,
        "formulation": sol.formulation,
        "problem": args.problem,
        "method": sol.method,
        "type": asdict(vt),
        "straight_line_time_s": math.hypot(tx - x, ty - y) / vt.v_max_mps,
        **out,
        "energy": sol.energy,
        "message": sol.message,
        "plan": _plan_json(sol.plan),
    }
    from sitl_bridge.safety import json_safe

    print(json.dumps(json_safe(result), allow_nan=False))  # valid JSON: no NaN, no Infinity
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from sitl_bridge.outputs import check_destination
    from sitl_bridge.report import RUN_FILES, engagement_table, write_outputs
    from sitl_bridge.runner import run, worker_pool
    from sitl_bridge.safety import (
        OutputError,
        check_output_dir,
        max_workers,
        sigints,
        signals_through_solvers,
        stopped_by,
        stopped_status,
        watch_signals,
    )

    spec = _run_spec(args)
    scenario = spec.scenario
    if args.workers is not None and not 1 <= args.workers <= max_workers():
        raise UsageError(f"--workers: must be 1..{max_workers()} (4 per core), got {args.workers}")
    out_dir = f"runs/{scenario.name}" if args.out is None else args.out
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UsageError(f"--out: {out_dir} exists and is not a directory")
    warnings = _check_airframes(scenario, args.backend)
    try:  # before flying: a run must not end in an unwritable directory
        check_output_dir(out_dir, RUN_FILES if not args.no_plot else RUN_FILES[:2])
        for name in RUN_FILES if os.path.isdir(out_dir) else ():
            check_destination(os.path.join(out_dir, name))  # not a FIFO, a device, a link
    except OutputError as exc:
        raise UsageError(f"--out: {exc}") from None
    for line in warnings:
        print(f"warning: {line}", file=sys.stderr)
    progress = _Progress(f"{scenario.name} ({args.backend})", scenario.planner.max_time_s)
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
            ("--impair", args.impair), ("--latency-s", args.latency_s),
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
    _check_urls("--gcs", gcs)
    if args.tlog:
        _check_tlog(args.tlog)
    try:
        spec = RunSpec.from_file(
            args.scenario, seed=args.seed, backend=args.backend,
            link=link if args.link is None else args.link,
            latency_s=args.latency_s, impair=args.impair, realtime=args.realtime,
            charge_compute=args.charge_compute, gcs=tuple(gcs), tlog=args.tlog,
            allow_sysids=tuple(args.allow_sysid or ()),
            signing_key=_signing_key(args) if link == "mavlink" else args.signing_key,
        )  # fmt: skip
        check_scenario(spec.scenario, args.backend)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    except RunSpecError as exc:
        raise UsageError(exc.as_option()) from None
    if note:
        print(note, file=sys.stderr)
    return spec


def _check_tlog(path: str) -> None:
    """``--tlog FILE`` can be written (checked before flying): absent or a regular file, in a
    directory; not a directory, a FIFO, a device or a link."""
    from sitl_bridge.outputs import check_destination

    try:
        check_destination(path)
    except OSError as exc:
        raise UsageError(f"--tlog: {exc}") from None


DEFAULT_GCS = "udpout:127.0.0.1:14550"


def _load(path: str, seed: int | None = None) -> Scenario:
    from sitl_bridge.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(path)
        return scenario if seed is None else scenario.with_seed(seed)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def _stopped() -> int:
    from sitl_bridge.safety import stopped_by, stopped_status

    print(f"{stopped_by()}; sockets closed", file=sys.stderr)
    return stopped_status()


def _check(key: str, value: float) -> float:
    """A number of an option, by :data:`sitl_bridge.runspec.BOUNDS` (the same bounds as every
    other way in)."""
    from sitl_bridge.runspec import RunSpecError, check_number

    try:
        return check_number(key, value)
    except RunSpecError as exc:
        raise UsageError(exc.as_option()) from None


def _check_urls(option: str, urls: Sequence[str]) -> None:
    from sitl_bridge.mavlink.codec import EndpointURL

    for url in urls:
        try:
            parsed = EndpointURL.parse(url)
        except ValueError as exc:
            raise UsageError(f"{option}: {exc}") from None
        if parsed.mode == "udpin" and parsed.port == 0:
            raise UsageError(f"{option}: {url!r}: port 0 listens on a port nobody knows to "
                             "send to; give the port (e.g. udpin:127.0.0.1:14550)")  # fmt: skip


def cmd_serve(args: argparse.Namespace) -> int:
    from sitl_bridge import serve

    scenario = _load(args.scenario)
    _check("realtime", args.realtime)
    if args.tlog is not None:
        _check_tlog(args.tlog)
    if not 0 <= args.base_port <= 65535 - 10 * len(scenario.vehicles):
        raise UsageError(f"--base-port: {args.base_port} leaves no room for every vehicle")
    if args.max_time_s is not None:
        _check("max_time_s", args.max_time_s)
    gcs = list(args.gcs) if args.gcs is not None else [DEFAULT_GCS]
    _check_urls("--gcs", gcs)
    _check_airframes(scenario, args.backend)
    from sitl_bridge.safety import watch_signals

    key = _signing_key(args)
    watch_signals()  # SIGINT and SIGTERM end it as Ctrl-C does (exit status 130 or 143)
    _only_first_signal_raises()  # a second one while it closes and sums up: no traceback
    try:
        result = serve.serve(
            scenario, args.backend, args.realtime, gcs, args.base_port, args.bind, args.tlog,
            announce=lambda line: print(line, flush=True), max_time_s=args.max_time_s,
            allow_sysids=tuple(args.allow_sysid or ()), signing_key=key,
        )  # fmt: skip
    except OSError as exc:
        raise UsageError(f"serve: {exc.strerror or exc}") from None
    except KeyboardInterrupt:  # during set-up
        return _stopped()
    return _summary(lambda: serve.describe(result), result.interrupted)


def _only_first_signal_raises() -> None:
    """After :func:`~sitl_bridge.safety.watch_signals`: the first SIGINT or SIGTERM raises
    KeyboardInterrupt (and is counted); the later ones only count, so that a second Ctrl-C
    while ``serve`` closes its sockets and prints its summary cannot end it with a traceback.
    (Not for commands whose solvers may swallow the first interrupt.)"""
    import signal
    import threading

    from sitl_bridge import safety

    if threading.current_thread() is not threading.main_thread():
        return
    raised = []

    def handler(signum: int, frame: object) -> None:
        if raised:
            return  # already ending
        raised.append(signum)
        safety._count_signal(signum, frame)

    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is safety._count_signal:
            signal.signal(sig, handler)


def _summary(text: Callable[[], str], interrupted: bool) -> int:
    """Print the closing summary of serve or plan; a second Ctrl-C (or SIGTERM) while it is
    made or printed ends the process quietly, with the status of the first."""
    try:
        print(text(), flush=True)
    except KeyboardInterrupt:
        interrupted = True
    return _stopped() if interrupted else 0


def cmd_plan(args: argparse.Namespace) -> int:
    from sitl_bridge import plan

    scenario = _load(args.scenario)
    _check("realtime", args.realtime)
    _check("discover_timeout_s", args.discover_timeout_s)
    _check_urls("--connect", args.connect)
    _check_airframes(scenario, args.backend)
    from sitl_bridge.safety import signals_through_solvers, watch_signals

    key = _signing_key(args)
    watch_signals()
    result = None
    try:
        with signals_through_solvers():
            result = plan.plan(
                scenario, args.connect, args.backend, args.realtime,
                discover_timeout_s=args.discover_timeout_s,
                announce=lambda line: print(line, flush=True), signing_key=key,
            )  # fmt: skip
        # interrupted while planning: the table so far (made in plan), then status 130
        return _summary(lambda: plan.describe(result), result.interrupted)
    except plan.DiscoveryError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"--connect: {exc.strerror or exc}") from None
    except KeyboardInterrupt:  # before planning began, or a second one after the table
        return _stopped()


def _check_airframes(scenario: Scenario, backend: str) -> list[str]:
    """The airframe configurations the run needs are usable (else a one-line error); returns
    the warnings about altitudes outside their identified band."""
    from sitl_bridge.airframes import AirframeError
    from sitl_bridge.runner import altitude_warnings, planning_types

    try:
        planning_types(scenario, backend)
        return altitude_warnings(scenario, backend)
    except AirframeError as exc:
        raise UsageError(str(exc)) from None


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
    from sitl_bridge.safety import (
        OutputError,
        check_output_dir,
        max_workers,
        stopped_by,
        stopped_status,
        watch_signals,
    )
    from sitl_bridge.scenario import ScenarioError
    from sitl_bridge.world.backends import check_scenario

    try:
        seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers is not None and not 1 <= args.workers <= max_workers():
        raise UsageError(f"--workers: must be 1..{max_workers()} (4 per core), got {args.workers}")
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
            check_scenario(sc, args.backend)
        except ScenarioError as exc:
            raise UsageError(str(exc)) from None
        _check_airframes(sc, args.backend)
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
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UsageError(f"--out: {args.out} exists and is not a directory")
    outputs = {"batch.csv", "batch.png", *(j.run_file for j in jobs)}
    try:  # before flying: the batch must not end in an unwritable directory
        check_output_dir(args.out, sorted(outputs, key=len, reverse=True))
    except OutputError as exc:
        raise UsageError(f"--out: {exc}") from None
    if args.resume and args.force:
        raise UsageError("--resume and --force: one or the other (keep the runs, or remove them)")
    progress = _Progress(f"batch ({args.backend})", len(jobs), unit="run")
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


def cmd_scenario(args: argparse.Namespace) -> int:
    from sitl_bridge.scenario import MAX_SYSTEM_ID
    from sitl_bridge.scenario_gen import random_scenario

    try:
        a, _, b = (args.required or "1:3").partition(":")
        required = (int(a), int(b or a))
    except ValueError:
        raise UsageError(f"--required: expected A:B with integers, got {args.required!r}") from None
    if not 1 <= required[0] <= required[1] <= MAX_SYSTEM_ID:
        raise UsageError(f"--required: A:B with 1 <= A <= B <= {MAX_SYSTEM_ID} (vehicles a "
                         f"target needs; a scenario has at most {MAX_SYSTEM_ID}), got "
                         f"{args.required[:40]!r}")  # fmt: skip
    types = [t.strip() for t in args.types.split(",") if t.strip()]
    if not types:
        raise UsageError("--types: give at least one vehicle type, e.g. --types type1,type2")
    if args.seed is not None and not 0 <= args.seed <= 2**32 - 1:
        raise UsageError(f"--seed: must be 0..{2**32 - 1}")
    try:
        text = random_scenario(args.vehicles, args.targets, required, types, args.seed or 0,
                               args.name)  # fmt: skip
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.out:
        from sitl_bridge.outputs import write_atomic

        try:
            write_atomic(args.out, text)
        except OSError as exc:  # read-only, full, a directory, a FIFO: nothing left behind
            raise UsageError(f"--out: {exc}") from None
        print(f"wrote {args.out}: {args.vehicles} vehicles, {args.targets} targets "
              f"(seed {args.seed or 0}); fly it with 'sitl-bridge run {args.out}'")  # fmt: skip
    else:
        sys.stdout.write(text)
    return 0


def _sysid(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a system id 1..255, got {text!r}") from None
    if not 1 <= n <= 255:
        raise argparse.ArgumentTypeError(f"a system id 1..255, got {text!r}")
    return n


def _signing_key(args: argparse.Namespace) -> bytes | None:
    """``--signing-key FILE``'s key (None without it); a warning when others can read it."""
    from sitl_bridge.mavlink.signing import SigningKeyError, key_readable_by_others, read_key

    if args.signing_key is None:
        return None
    try:
        key = read_key(args.signing_key)
    except SigningKeyError as exc:
        raise UsageError(f"--signing-key: {exc}") from None
    if key_readable_by_others(args.signing_key):
        print(f"warning: --signing-key: {args.signing_key} is readable by other users "
              "(chmod 600 it)", file=sys.stderr)  # fmt: skip
    if getattr(args, "allow_sysid", None):
        print("warning: --allow-sysid is ignored with --signing-key: with signing, whoever "
              "holds the key may command, whatever its sysid", file=sys.stderr)  # fmt: skip
    return key


def _add_signing_key(p: argparse.ArgumentParser, side: str) -> None:
    p.add_argument(
        "--signing-key", metavar="FILE",
        help="MAVLink 2 message signing with the 32-byte key in FILE (64 hex digits on one line, "
        f"e.g. from 'openssl rand -hex 32'): {side}",
    )  # fmt: skip


def _add_allow_sysid(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-sysid", action="append", type=_sysid, metavar="N",
        help="a ground station's system id whose commands the vehicles obey, repeatable (the "
        "planner side's 255, which QGroundControl and MAVProxy also use, always is); commands "
        "from any other sysid are ignored, counted and answered by a STATUSTEXT warning",
    )  # fmt: skip


def _add_link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--link", choices=("direct", "mavlink"),
        help="how setpoints and telemetry travel: mavlink (MAVLink 2 over loopback UDP, the "
        "default on jsbsim) or direct (in-process, the default on kinematic)",
    )  # fmt: skip
    p.add_argument(
        "--latency-s", type=float, metavar="S",
        help="delay of the MAVLink link each way, simulated seconds (default 0.05 on mavlink)",
    )  # fmt: skip
    p.add_argument(
        "--impair", metavar="SPEC",
        help="what the MAVLink link does to datagrams, both ways, seeded by the scenario seed: "
        "loss=P,dup=P,reorder=P,delay=S,jitter=S (any subset; delay adds to --latency-s)",
    )  # fmt: skip
    p.add_argument(
        "--charge-compute", action="store_true",
        help="setpoints take effect only after the decision's measured wall time (rounded up to "
        "frames): realistic, not bit-for-bit repeatable",
    )  # fmt: skip


AIRFRAMES = ("f16",)


def cmd_identify(args: argparse.Namespace) -> int:
    if args.connect is not None:
        return _identify_live(args)
    if any(a == "--connect" or a.startswith("--connect=") for a in args.options):
        raise UsageError("identify: --connect identifies the live aircraft there; it takes no "
                         f"AIRFRAME ({args.airframe})")  # fmt: skip
    live = [o for o in ("sysid", "v_min_mps", "v_max_mps", "altitude_m", "radius_m", "p3")
            if getattr(args, o) is not None]  # fmt: skip
    if live:
        raise UsageError(f"identify: --{live[0].replace('_', '-')} goes with --connect URL")
    if args.airframe is None:
        raise UsageError(f"identify: which airframe? (one of: {', '.join(AIRFRAMES)}), "
                         "e.g. sitl-bridge identify f16, or a live aircraft: "
                         "sitl-bridge identify --connect URL --sysid N")  # fmt: skip
    if args.airframe not in AIRFRAMES:
        raise UsageError(
            f"identify: unknown airframe {args.airframe!r}; our autopilot flies {AIRFRAMES}"
        )
    from sitl_bridge.airframes import user_aircraft_dir
    from sitl_bridge.identify import flights as identify

    rest = list(args.options)
    if args.out is not None:
        rest = ["--out", args.out, *rest]
    if not any(a == "--out" or a.startswith("--out=") for a in rest):
        rest = ["--out", str(user_aircraft_dir() / f"{args.airframe}.yaml"), *rest]
    try:
        opts = identify.build_parser(_Parser).parse_args(rest)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        from sitl_bridge.runspec import check_altitudes

        check_altitudes(opts.altitudes)
        identify.check_args(opts)
    except ValueError as exc:
        raise UsageError(f"identify: {exc}") from None
    try:
        identify.run_identify(opts, shlex.join(["sitl-bridge", "identify", args.airframe, *rest]))
    except (RuntimeError, OSError) as exc:
        raise UsageError(f"identify: {exc}") from None
    except KeyboardInterrupt:
        from sitl_bridge.safety import stopped_status

        print(f"identify: interrupted; {opts.out} not written", file=sys.stderr)
        return stopped_status()
    return 0


def _identify_live(args: argparse.Namespace) -> int:
    """``identify --connect URL --sysid N``: a live fixed-wing over MAVLink."""
    if args.airframe is not None or args.options:
        extra = " ".join([args.airframe or "", *args.options]).strip()
        raise UsageError("identify: --connect identifies the live aircraft there; it takes no "
                         f"AIRFRAME or in-process options ({extra})")  # fmt: skip
    if args.sysid is None:
        raise UsageError("identify: --connect needs --sysid N (the vehicle's MAVLink system id)")
    if not 1 <= args.sysid <= 250:
        raise UsageError(f"identify: --sysid must be 1..250, got {args.sysid}")
    from sitl_bridge.mavlink.codec import EndpointURL

    try:
        EndpointURL.parse(args.connect)
    except ValueError as exc:
        raise UsageError(f"identify: --connect: {exc}") from None
    for name in ("v_min_mps", "v_max_mps", "altitude_m", "radius_m", "timeout_s"):
        x = getattr(args, name)
        if x is not None and not (math.isfinite(x) and x > 0):
            raise UsageError(f"identify: --{name.replace('_', '-')} must be a positive number, "
                             f"got {x:g}")  # fmt: skip
    if (args.v_min_mps is None) != (args.v_max_mps is None):
        raise UsageError("identify: give both --v-min-mps and --v-max-mps, or neither")
    if args.v_min_mps is not None and not args.v_min_mps < args.v_max_mps:
        raise UsageError("identify: --v-min-mps must be below --v-max-mps")
    p3 = tuple(args.p3) if args.p3 else None
    if p3 is not None and not all(math.isfinite(a) and 0.0 < a <= 200.0 for a in p3):
        raise UsageError(f"identify: --p3 values must be in (0, 200] m/s^2, got {list(p3)}")
    from pathlib import Path

    from sitl_bridge.airframes import user_types_dir
    from sitl_bridge.identify import live
    from sitl_bridge.identify.output import write_text

    out = Path(args.out) if args.out else user_types_dir() / f"sysid{args.sysid}.yaml"
    if out.is_dir():
        raise UsageError(f"identify: --out: {out} is a directory")
    parent = next((q for q in out.absolute().parents if q.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"identify: --out: cannot write {out}")
    opts = live.LiveOptions(
        args.connect, args.sysid, args.v_min_mps, args.v_max_mps, args.altitude_m,
        args.radius_m, p3 or live.P3_MPS2,
        connect_timeout_s=args.timeout_s if args.timeout_s is not None else 10.0,
    )  # fmt: skip
    print(f"writes {out} when done (a scenario names it: vehicle_types: {{NAME: {{identified: "
          f"{out}}}}})", flush=True)  # fmt: skip
    try:
        result = live.identify_live(opts, lambda line: print(line, flush=True))
    except live.StoppedError as exc:
        print(str(exc), file=sys.stderr)
        return 130
    except live.LiveError as exc:
        raise UsageError(f"identify: {exc}") from None
    except KeyboardInterrupt:  # a second Ctrl-C while leaving the vehicle safe
        print("interrupted again: the vehicle may still be turning; nothing written",
              file=sys.stderr)  # fmt: skip
        return 130
    command = shlex.join(["sitl-bridge", *sys.argv[1:]]) if sys.argv[1:2] == ["identify"] else ""
    import yaml

    header = "# Model (1) identified over MAVLink" + (f": {command}\n" if command else ".\n")
    write_text(out, header + yaml.safe_dump(result, sort_keys=False, default_flow_style=None,
                                            width=100))  # fmt: skip
    for k in ("alpha_theta", "alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps",
              "fit_rms_heading_deg", "fit_rms_speed_mps", "max_distance_from_start_m"):  # fmt: skip
        print(f"{k}: {result[k]}")
    print(f"wrote {out}")
    return 0


class _Progress:
    """Simulated-time progress on stderr (only on a terminal, so logs and CI stay clean)."""

    def __init__(self, label: str, total: float, unit: str = "sim s") -> None:
        self._bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=round(total), desc=label, unit=unit, leave=False)
        self.shown = 0

    def update(self, value: float) -> None:
        if self._bar is not None and int(value) > self.shown:
            self._bar.update(int(value) - self.shown)
        self.shown = max(self.shown, int(value))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class _IdentifyHelp(argparse.Action):
    """``identify --help``: this command's usage, then the identification's own options (the
    same help as ``identify AIRFRAME --help``)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from sitl_bridge import identify

        parser.print_help()
        print()
        identify.build_parser(_Parser).print_help()
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sitl-bridge",
        description=(
            "Cooperative UAV guidance, software in the loop: time-optimal planners (the paper's "
            "model (1), CPTD with CasADi) flying kinematic or JSBSim aircraft."
        ),
    )
    from sitl_bridge import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve = sub.add_parser(
        "solve",
        help="solve one time-optimal control problem and print one JSON object",
        description=(
            "Solve one of the paper's time-optimal control problems for one vehicle. Frame: "
            "x east, y north (m); heading in compass degrees (0 = north, clockwise). Prints one "
            "JSON object: status (optimal|infeasible|failed), time_s, wall_s, formulation, plan."
        ),
    )
    solve.add_argument("--type", default="type1", help="vehicle type (type1, type2)")
    solve.add_argument(
        "--pose", required=True, metavar="X_M,Y_M,HEADING_DEG,SPEED_MPS", help="start pose"
    )
    solve.add_argument("--target", required=True, metavar="X_M,Y_M", help="target point")
    solve.add_argument(
        "--problem",
        type=int,
        choices=(1, 2, 3),
        default=1,
        help="1: minimum time to the target; 2: minimum energy arriving at --time-s; "
        "3: minimum time onto the circle of --radius-m around the target, tangentially",
    )
    solve.add_argument("--time-s", type=float, help="terminal time for problem 2")
    solve.add_argument("--radius-m", type=float, default=1500.0, help="loiter radius for problem 3")
    solve.add_argument(
        "--circulation",
        choices=("auto", "ccw", "cw"),
        default="auto",
        help="direction around the circle for problem 3 (auto: the faster)",
    )
    solve.add_argument(
        "--formulation",
        choices=("default", "paper"),
        default="default",
        help="default: free switching times, heading-rate pieces, exact integration "
        "(the true optimum of model (1)); paper: Section V-B with Table IV",
    )
    solve.add_argument("--n-p", type=int, default=5, help="paper formulation: pieces (n_p)")
    solve.add_argument("--p", type=int, default=10, help="paper formulation: steps per piece")
    solve.set_defaults(func=cmd_solve)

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
    run.add_argument(
        "--backend", choices=("kinematic", "jsbsim"), default="kinematic",
        help="kinematic: model (1) itself; jsbsim: JSBSim F-16s with our autopilot",
    )  # fmt: skip
    run.add_argument("--out", help="output directory (default runs/<scenario name>)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument(
        "--workers", type=int,
        help="worker processes for the per-vehicle solves (default: a pool of one per core only "
        "where it pays for the scenario's size, else none; 1: none)",
    )  # fmt: skip
    run.add_argument("--no-plot", action="store_true", help="skip trajectory.png")
    _add_link_options(run)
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
    _add_allow_sysid(run)
    _add_signing_key(run, "both sides of the mavlink link sign and check every frame")
    run.set_defaults(func=cmd_run)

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
    batch.add_argument(
        "--backend", choices=("kinematic", "jsbsim"), default="kinematic",
        help="kinematic: model (1) itself; jsbsim: JSBSim F-16s with our autopilot",
    )  # fmt: skip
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
    _add_link_options(batch)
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

    srv = sub.add_parser(
        "serve",
        help="only the vehicle side: the scenario's aircraft as MAVLink systems on UDP",
        description=(
            "Fly the scenario's aircraft in real time (times --realtime) as MAVLink systems, like "
            "an ArduPilot SITL swarm: vehicle k (in file order) listens on udp BIND:BASE_PORT+10k "
            "with sysid = its id, compid 1, and streams telemetry to whoever sends to it and to "
            "every --gcs endpoint. Obeys ArduPlane's guided commands (43000-43002, 178), modes "
            "GUIDED/LOITER/RTL, parameter and mission requests. Prints each vehicle's endpoint; "
            "Ctrl-C ends it (exit 130) and prints which targets the vehicles engaged, judged "
            "from ground truth."
        ),
    )
    srv.add_argument("scenario", help="scenario file (YAML)")
    srv.add_argument(
        "--backend", choices=("kinematic", "jsbsim"), default="jsbsim",
        help="what flies the aircraft: JSBSim F-16s with our autopilot, or model (1) itself "
        "(note: run and batch default to kinematic)",
    )  # fmt: skip
    srv.add_argument(
        "--realtime", type=float, default=1.0, metavar="FACTOR",
        help="simulated seconds per wall second (default 1)",
    )  # fmt: skip
    srv.add_argument(
        "--gcs", action="append", metavar="URL",
        help="ground-station endpoint, repeatable (default udpout:127.0.0.1:14550)",
    )  # fmt: skip
    srv.add_argument(
        "--base-port",
        type=int,
        default=14560,
        help="first vehicle's UDP port (+10 a vehicle; 0: ports the system picks)",
    )
    srv.add_argument("--bind", default="127.0.0.1", help="address the endpoints bind to")
    srv.add_argument("--tlog", metavar="FILE", help="write every MAVLink message to FILE")
    srv.add_argument("--max-time-s", type=float, help="stop after this much simulated time")
    _add_allow_sysid(srv)
    _add_signing_key(
        srv,
        "every frame is signed and only correctly signed, fresh frames are "
        "acted on, from any sysid (unsigned ones are ignored and counted)",
    )
    srv.set_defaults(func=cmd_serve)

    scn = sub.add_parser(
        "scenario",
        help="make scenario files: 'scenario random' prints a random valid scenario",
        description="Make scenario files.",
    )
    scn_sub = scn.add_subparsers(dest="action", required=True, parser_class=_Parser)
    rnd = scn_sub.add_parser(
        "random",
        help="a random scenario whose every target is engageable",
        description=(
            "Print a random, valid scenario (YAML) whose every target is engageable: vehicles "
            "within 3 + 0.5 M km of the origin, at least 300 m apart, uniform headings and "
            "speeds, altitudes 1000-2500 m; targets 8-25 km out, at least 3 km apart; required "
            "uniform in A..B, at most M. The same arguments give the same file."
        ),
    )
    rnd.add_argument("--vehicles", type=int, required=True, metavar="M", help="1..250")
    rnd.add_argument("--targets", type=int, required=True, metavar="Q", help="1..250")
    rnd.add_argument(
        "--required", metavar="A:B",
        help="vehicles a target needs, drawn from A to B with both included (a count, unlike "
        "batch --seeds, whose B is excluded; default 1:3)",
    )  # fmt: skip
    rnd.add_argument(
        "--types", default="type1,type2",
        help="comma-separated vehicle types to draw from: type1, type2 or an identified "
        "configuration such as f16-agile (default type1,type2)",
    )  # fmt: skip
    rnd.add_argument("--seed", type=int, help="seed of the placement (default 0)")
    rnd.add_argument("--name", help="the scenario's name (default random-vM-tQ-sSEED)")
    rnd.add_argument("--out", metavar="FILE", help="write here instead of to stdout")
    rnd.set_defaults(func=cmd_scenario)

    pln = sub.add_parser(
        "plan",
        help="only the planner side, against vehicles someone else serves",
        description=(
            "Run the paper's strategy in wall-clock time (times --realtime, which must match the "
            "vehicles') against vehicles served elsewhere: 'sitl-bridge serve', or ArduPlane SITL "
            "instances whose sysids are the scenario's vehicle ids. Waits until every vehicle's "
            "heartbeat is heard, then allocates and commands them over MAVLink until every target "
            "is engaged (in its view) or planner.max_time_s. Prints its table of engagements."
        ),
    )
    pln.add_argument("scenario", help="scenario file (YAML)")
    pln.add_argument(
        "--connect", action="append", required=True, metavar="URL",
        help="where the vehicles are, repeatable: udpout:HOST:PORT (a vehicle's endpoint, or a "
        "router's) or udpin:HOST:PORT (listen where vehicles send)",
    )  # fmt: skip
    pln.add_argument(
        "--backend", choices=("kinematic", "jsbsim"), default="jsbsim",
        help="what flies the vehicles: the planners use that backend's envelope of each type "
        "(as serve's --backend; note: run and batch default to kinematic)",
    )  # fmt: skip
    pln.add_argument(
        "--realtime",
        type=float,
        default=1.0,
        metavar="FACTOR",
        help="simulated seconds per wall second of the vehicles (default 1)",
    )
    pln.add_argument(
        "--discover-timeout-s",
        type=float,
        default=30.0,
        help="wall seconds to wait for every vehicle's heartbeat",
    )
    _add_signing_key(pln, "commands are signed and only correctly signed telemetry is believed")
    pln.set_defaults(func=cmd_plan)

    ident = sub.add_parser(
        "identify",
        add_help=False,
        help="fit model (1) to a JSBSim airframe flown by our autopilot, or to a live "
        "fixed-wing over MAVLink (--connect)",
        description=(
            "Two ways. 'identify f16 [options]': fly maximum-performance level turns and step "
            "responses (heading steps of 10-180 deg both ways, speed steps across the type's "
            "speed range, at each altitude) with JSBSim under our autopilot, fit model (1) "
            "(alpha_theta, alpha_v, turn-rate limit, speed range) and write an airframe "
            "configuration (default: AIRFRAME.yaml in the user's aircraft folder, "
            "$SITL_BRIDGE_AIRCRAFT_DIR or ~/.config/sitl-bridge/aircraft, which the jsbsim "
            "backend reads before the shipped aircraft/). It flies about 16,000 s of simulated "
            "time: about 2 min of one core (126 s measured). "
            "Options after AIRFRAME go to it: --out FILE, --type TYPE, --altitudes M [M ...], "
            "--fuel-lbs LBS, --turn-fraction F, --scheduled; 'sitl-bridge identify f16 --help' "
            "explains them. "
            "'identify --connect URL --sysid N': a live fixed-wing that a person has put in "
            "GUIDED (ArduPlane SITL, sitl-bridge serve, a real aircraft) flies continuous turns "
            "at each --p3, heading steps (43002) and speed steps (43000) within its "
            "AIRSPEED_MIN..AIRSPEED_MAX, altitude held (43001); the same fitting gives a "
            "vehicle-type file (default sysidN.yaml in ~/.config/sitl-bridge/types) that a "
            "scenario names as vehicle_types: {NAME: {identified: FILE}}. It flies about "
            "15 min of the vehicle's time, stays within --radius-m of where it starts, stops at "
            "once with nothing written if the vehicle leaves GUIDED, and on Ctrl-C leaves it "
            "flying towards its start point."
        ),
    )
    ident.add_argument(
        "-h", "--help", action=_IdentifyHelp, nargs=0,
        help="show this help, then the in-process identification's options (what 'identify "
        "f16 --help' shows), and exit",
    )  # fmt: skip
    ident.add_argument("airframe", nargs="?", help=f"airframe ({', '.join(AIRFRAMES)})")
    ident.add_argument("options", nargs=argparse.REMAINDER, help="identification options")
    ident.add_argument(
        "--connect",
        metavar="URL",
        help="a live aircraft: udpout:HOST:PORT (it listens there) or "
        "udpin:HOST:PORT (it sends there)",
    )
    ident.add_argument("--sysid", type=int, help="its MAVLink system id (with --connect)")
    ident.add_argument("--out", metavar="FILE", help="YAML file to write (defaults above)")
    ident.add_argument(
        "--v-min-mps",
        type=float,
        metavar="MPS",
        help="lowest airspeed to fly (default: the vehicle's AIRSPEED_MIN)",
    )
    ident.add_argument(
        "--v-max-mps",
        type=float,
        metavar="MPS",
        help="highest airspeed to fly (default: the vehicle's AIRSPEED_MAX)",
    )
    ident.add_argument(
        "--altitude-m",
        type=float,
        metavar="M",
        help="altitude above home to hold (default: where it is)",
    )
    ident.add_argument(
        "--radius-m",
        type=float,
        metavar="M",
        help="stay within this distance of the start (default: twice the "
        "longest step, 80 s at the top speed)",
    )
    ident.add_argument(
        "--p3",
        type=float,
        nargs="+",
        metavar="MPS2",
        help="lateral-acceleration limits (43002's p3, m/s^2) of the turn sweep "
        "(default: 5 10 20 40); the heading steps use the one that turned "
        "hardest",
    )
    ident.add_argument(
        "--timeout-s",
        type=float,
        metavar="S",
        help="wall seconds to wait for the vehicle's heartbeat (default 10)",
    )
    ident.set_defaults(func=cmd_identify)

    return parser


_COORD_OPTIONS = ("--pose", "--target", "--seeds")


def _join_negative_coordinates(argv: Sequence[str]) -> list[str]:
    """Let ``--target -12000,4000`` work: argparse would take the value for an option."""
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _COORD_OPTIONS:
            value = next(it, None)
            out.append(arg if value is None else f"{arg}={value}")
        else:
            out.append(arg)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(_join_negative_coordinates(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
