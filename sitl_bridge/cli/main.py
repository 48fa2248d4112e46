"""The top-level parser of ``sitl-bridge`` and :func:`main`."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sitl_bridge.cli import batch, identify, plan, run, scenario, serve, solve
from sitl_bridge.cli.common import Parser, UsageError


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="sitl-bridge",
        description=(
            "Cooperative UAV guidance, software in the loop: time-optimal planners (the paper's "
            "model (1), CPTD with CasADi) flying kinematic or JSBSim aircraft."
        ),
    )
    from sitl_bridge import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in (solve, run, batch, serve, scenario, plan, identify):
        command.add_parser(sub)
    return parser


_COORD_OPTIONS = ("--pose", "--target", "--seeds")


def join_negative_coordinates(argv: Sequence[str]) -> list[str]:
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
        args = parser.parse_args(join_negative_coordinates(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
