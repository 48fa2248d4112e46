"""``sitl-bridge identify``: fit model (1) to a JSBSim airframe in process, or to a live
fixed-wing over MAVLink (``--connect``)."""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from sitl_bridge.cli.common import Parser, UsageError

# the first line of sitl_bridge.identify.flights' docstring
FLIGHTS_DESCRIPTION = "Identify model (1) for a JSBSim airframe flown by our autopilot."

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

    rest = list(args.options)
    if args.out is not None:
        rest = ["--out", args.out, *rest]
    if not any(a == "--out" or a.startswith("--out=") for a in rest):
        rest = ["--out", str(user_aircraft_dir() / f"{args.airframe}.yaml"), *rest]
    try:
        opts = build_flights_parser(Parser).parse_args(rest)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        from sitl_bridge.runspec import check_altitudes

        check_altitudes(opts.altitudes)
        check_flights_args(opts)
    except ValueError as exc:
        raise UsageError(f"identify: {exc}") from None
    try:
        run_flights(opts, shlex.join(["sitl-bridge", "identify", args.airframe, *rest]))
    except (RuntimeError, OSError) as exc:
        raise UsageError(f"identify: {exc}") from None
    except KeyboardInterrupt:
        from sitl_bridge.signals import stopped_status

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


class _IdentifyHelp(argparse.Action):
    """``identify --help``: this command's usage, then the identification's own options (the
    same help as ``identify AIRFRAME --help``)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        parser.print_help()
        print()
        build_flights_parser(Parser).print_help()
        parser.exit(0)


def build_flights_parser(
    parser_class: type[argparse.ArgumentParser] = argparse.ArgumentParser,
) -> argparse.ArgumentParser:
    """The options of ``sitl-bridge identify f16``."""
    from sitl_bridge.identify.flights import TURN_FRACTION

    ap = parser_class(prog="sitl-bridge identify f16", description=FLIGHTS_DESCRIPTION)
    ap.add_argument(
        "--out",
        default=None,
        help="YAML file to write (default: f16.yaml in the user's aircraft folder, "
        "$SITL_BRIDGE_AIRCRAFT_DIR or ~/.config/sitl-bridge/aircraft, which the jsbsim backend "
        "reads before the shipped aircraft/; it never writes into the installed package)",
    )
    ap.add_argument(
        "--fuel-lbs", type=float, default=None, help="fuel per internal tank (file: 1500)"
    )
    ap.add_argument(
        "--altitudes",
        type=float,
        nargs="+",
        default=[1000.0, 1600.0],
        help="altitudes (m) of the steps and turns (default: 1000 1600)",
    )
    ap.add_argument(
        "--turn-fraction",
        type=float,
        default=TURN_FRACTION,
        help=(
            "reference turn-rate limit as a fraction of the best sustained turn at each speed "
            "(the lowest over the band, or each one with --scheduled), in (0, 1] "
            f"(default {TURN_FRACTION}: a close model (1) fit; 0.92 --scheduled: turns near the "
            "airframe's best everywhere, a looser fit)"
        ),
    )
    ap.add_argument(
        "--type",
        default="type1",
        help="vehicle type whose speed range to identify over (type1, type2: both 121-148 m/s)",
    )
    ap.add_argument(
        "--scheduled",
        action="store_true",
        help="schedule the turn-rate limit on airspeed and altitude (the best turn at each point)",
    )
    return ap


def check_flights_args(args: argparse.Namespace) -> None:
    """:class:`ValueError` for option values the identification cannot fly."""
    from planners.model import BUILTIN_TYPES
    from sitl_bridge.airframes import user_aircraft_dir

    if not 0.0 < args.turn_fraction <= 1.0:
        raise ValueError(f"--turn-fraction must be in (0, 1], not {args.turn_fraction:g}")
    if args.fuel_lbs is not None and not 0.0 < args.fuel_lbs <= 1500.0:
        raise ValueError(
            f"--fuel-lbs must be in (0, 1500] per internal tank, not {args.fuel_lbs:g}"
        )
    if args.type not in BUILTIN_TYPES:
        raise ValueError(f"--type must be one of {', '.join(BUILTIN_TYPES)}, not {args.type!r}")
    for h in args.altitudes:
        if not 300.0 <= h <= 6000.0:
            raise ValueError(f"--altitudes must be within 300..6000 m, not {h:g}")
    rounded = [round(h) for h in args.altitudes]
    if len(set(rounded)) != len(rounded):
        raise ValueError(f"--altitudes must differ by at least a metre, not {args.altitudes}")
    if args.out is None:
        args.out = str(user_aircraft_dir() / "f16.yaml")
    out = Path(args.out)
    if out.is_dir():
        raise ValueError(f"--out: {out} is a directory")
    parent = next((q for q in out.absolute().parents if q.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK):
        raise ValueError(f"--out: cannot write {out}")


def run_flights(args: argparse.Namespace, command: str) -> None:
    """Identify with checked ``args``, write the YAML (``command`` in its header), print it."""
    from planners.model import BUILTIN_TYPES
    from sitl_bridge.identify.flights import identify, write_identified

    vt = BUILTIN_TYPES[args.type]
    res = identify(
        altitudes_m=args.altitudes,
        v_min_mps=vt.v_min_mps,
        v_max_mps=vt.v_max_mps,
        fuel_lbs=args.fuel_lbs,
        turn_fraction=args.turn_fraction,
        scheduled=args.scheduled,
    )
    write_identified(res, args.out, command)
    for k, val in res.items():
        if k != "tracks":
            print(f"{k}: {val}")
    print(f"wrote {args.out}")


def flights_main(argv: Sequence[str] | None = None) -> None:
    """``python -m sitl_bridge.identify [options]``: ``sitl-bridge identify f16 [options]``."""
    ap = build_flights_parser()
    opts = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(opts)
    try:
        check_flights_args(args)
    except ValueError as exc:
        ap.error(str(exc))
    run_flights(args, shlex.join(["sitl-bridge", "identify", "f16", *opts]))


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``identify``'s options."""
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
