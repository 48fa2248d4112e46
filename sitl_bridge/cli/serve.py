"""``sitl-bridge serve``: only the vehicle side, as MAVLink systems on UDP."""

from __future__ import annotations

import argparse

from sitl_bridge.cli.common import (
    DEFAULT_GCS,
    UsageError,
    add_allow_sysid,
    add_backend,
    add_signing_key,
    check,
    check_airframes,
    check_tlog,
    check_urls,
    closing_summary,
    load,
    signing_key,
    stopped,
)


def cmd_serve(args: argparse.Namespace) -> int:
    from sitl_bridge import serve

    scenario = load(args.scenario)
    check("realtime", args.realtime)
    if args.tlog is not None:
        check_tlog(args.tlog)
    if not 0 <= args.base_port <= 65535 - 10 * len(scenario.vehicles):
        raise UsageError(f"--base-port: {args.base_port} leaves no room for every vehicle")
    if args.max_time_s is not None:
        check("max_time_s", args.max_time_s)
    gcs = list(args.gcs) if args.gcs is not None else [DEFAULT_GCS]
    check_urls("--gcs", gcs)
    check_airframes(scenario, args.backend)
    from sitl_bridge.signals import only_first_signal_raises, watch_signals

    key = signing_key(args)
    watch_signals()  # SIGINT and SIGTERM end it as Ctrl-C does (exit status 130 or 143)
    only_first_signal_raises()  # a second one while it closes and sums up: no traceback
    try:
        result = serve.serve(
            scenario, args.backend, args.realtime, gcs, args.base_port, args.bind, args.tlog,
            announce=lambda line: print(line, flush=True), max_time_s=args.max_time_s,
            allow_sysids=tuple(args.allow_sysid or ()), signing_key=key,
        )  # fmt: skip
    except OSError as exc:
        raise UsageError(f"serve: {exc.strerror or exc}") from None
    except KeyboardInterrupt:  # during set-up
        return stopped()
    return closing_summary(lambda: serve.describe(result), result.interrupted)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``serve``'s options."""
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
    add_backend(
        srv, "jsbsim", "what flies the aircraft: JSBSim F-16s with our autopilot, or model (1) "
        "itself (note: run and batch default to kinematic)",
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
    add_allow_sysid(srv)
    add_signing_key(
        srv,
        "every frame is signed and only correctly signed, fresh frames are "
        "acted on, from any sysid (unsigned ones are ignored and counted)",
    )
    srv.set_defaults(func=cmd_serve)
