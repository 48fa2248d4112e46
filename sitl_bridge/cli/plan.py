"""``sitl-bridge plan``: only the planner side, against vehicles served elsewhere."""

from __future__ import annotations

import argparse

from sitl_bridge.cli.common import (
    UsageError,
    add_backend,
    add_signing_key,
    check,
    check_airframes,
    check_urls,
    closing_summary,
    load,
    signing_key,
    stopped,
)


def cmd_plan(args: argparse.Namespace) -> int:
    from sitl_bridge import plan

    scenario = load(args.scenario)
    check("realtime", args.realtime)
    check("discover_timeout_s", args.discover_timeout_s)
    check_urls("--connect", args.connect)
    check_airframes(scenario, args.backend)
    from sitl_bridge.signals import signals_through_solvers, watch_signals

    key = signing_key(args)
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
        return closing_summary(lambda: plan.describe(result), result.interrupted)
    except plan.DiscoveryError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"--connect: {exc.strerror or exc}") from None
    except KeyboardInterrupt:  # before planning began, or a second one after the table
        return stopped()


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``plan``'s options."""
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
    add_backend(
        pln, "jsbsim", "what flies the vehicles: the planners use that backend's envelope of "
        "each type (as serve's --backend; note: run and batch default to kinematic)",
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
    add_signing_key(pln, "commands are signed and only correctly signed telemetry is believed")
    pln.set_defaults(func=cmd_plan)
