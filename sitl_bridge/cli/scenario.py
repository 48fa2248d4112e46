"""``sitl-bridge scenario random``: write a random, valid scenario."""

from __future__ import annotations

import argparse
import sys

from sitl_bridge.cli.common import Parser, UsageError


def cmd_scenario(args: argparse.Namespace) -> int:
    from sitl_bridge.scenario import MAX_SEED, MAX_SYSTEM_ID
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
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise UsageError(f"--seed: must be 0..{MAX_SEED}")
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


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``scenario``'s options (and ``scenario random``'s)."""
    scn = sub.add_parser(
        "scenario",
        help="make scenario files: 'scenario random' prints a random valid scenario",
        description="Make scenario files.",
    )
    scn_sub = scn.add_subparsers(dest="action", required=True, parser_class=Parser)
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
