"""What every command shares: the parser class (one ``error:`` line, exit 2; every default in
``--help``), the progress bar, the option groups that several commands take, and the checks
of their values (numbers by :data:`sitl_bridge.runspec.BOUNDS`, the same bounds as every other
way in)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from sitl_bridge.world.backends import BACKENDS  # the one registry of backends

if TYPE_CHECKING:
    from sitl_bridge.scenario import Scenario


class UsageError(Exception):
    """Bad command-line input; printed as one ``error:`` line, exit code 2."""


class HelpFormatter(argparse.HelpFormatter):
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


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one ``error:`` line (exit 2) like every other bad input;
    ``--help`` shows the usage and every default."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


class Progress:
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


def check_tlog(path: str) -> None:
    """``--tlog FILE`` can be written (checked before flying): absent or a regular file, in a
    directory; not a directory, a FIFO, a device or a link."""
    from sitl_bridge.outputs import check_destination

    try:
        check_destination(path)
    except OSError as exc:
        raise UsageError(f"--tlog: {exc}") from None


DEFAULT_GCS = "udpout:127.0.0.1:14550"


def load(path: str, seed: int | None = None) -> Scenario:
    from sitl_bridge.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(path)
        return scenario if seed is None else scenario.with_seed(seed)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def stopped() -> int:
    from sitl_bridge.signals import stopped_by, stopped_status

    print(f"{stopped_by()}; sockets closed", file=sys.stderr)
    return stopped_status()


def check(key: str, value: float) -> float:
    """A number of an option, by :data:`sitl_bridge.runspec.BOUNDS` (the same bounds as every
    other way in)."""
    from sitl_bridge.runspec import RunSpecError, check_number

    try:
        return check_number(key, value)
    except RunSpecError as exc:
        raise UsageError(exc.as_option()) from None


def check_urls(option: str, urls: Sequence[str]) -> None:
    from sitl_bridge.mavlink.codec import EndpointURL

    for url in urls:
        try:
            parsed = EndpointURL.parse(url)
        except ValueError as exc:
            raise UsageError(f"{option}: {exc}") from None
        if parsed.mode == "udpin" and parsed.port == 0:
            raise UsageError(f"{option}: {url!r}: port 0 listens on a port nobody knows to "
                             "send to; give the port (e.g. udpin:127.0.0.1:14550)")  # fmt: skip


def closing_summary(text: Callable[[], str], interrupted: bool) -> int:
    """Print the closing summary of serve or plan; a second Ctrl-C (or SIGTERM) while it is
    made or printed ends the process quietly, with the status of the first."""
    try:
        print(text(), flush=True)
    except KeyboardInterrupt:
        interrupted = True
    return stopped() if interrupted else 0


def check_airframes(scenario: Scenario, backend: str) -> list[str]:
    """The airframe configurations the run needs are usable (else a one-line error); returns
    the warnings about altitudes outside their identified band."""
    from sitl_bridge.airframes import AirframeError
    from sitl_bridge.runner import altitude_warnings, planning_types

    try:
        planning_types(scenario, backend)
        return altitude_warnings(scenario, backend)
    except AirframeError as exc:
        raise UsageError(str(exc)) from None


def sysid(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a system id 1..255, got {text!r}") from None
    if not 1 <= n <= 255:
        raise argparse.ArgumentTypeError(f"a system id 1..255, got {text!r}")
    return n


def signing_key(args: argparse.Namespace) -> bytes | None:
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


def add_signing_key(p: argparse.ArgumentParser, side: str) -> None:
    p.add_argument(
        "--signing-key", metavar="FILE",
        help="MAVLink 2 message signing with the 32-byte key in FILE (64 hex digits on one line, "
        f"e.g. from 'openssl rand -hex 32'): {side}",
    )  # fmt: skip


def add_allow_sysid(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-sysid", action="append", type=sysid, metavar="N",
        help="a ground station's system id whose commands the vehicles obey, repeatable (the "
        "planner side's 255, which QGroundControl and MAVProxy also use, always is); commands "
        "from any other sysid are ignored, counted and answered by a STATUSTEXT warning",
    )  # fmt: skip


def add_link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--link", choices=("direct", "mavlink"),
        help="how setpoints and telemetry travel: mavlink (MAVLink 2 over loopback UDP, the "
        "default on jsbsim) or direct (in-process, the default on kinematic)",
    )  # fmt: skip
    p.add_argument(
        "--latency-s", type=float, metavar="S",
        help="delay of the link each way, simulated seconds (default 0.05 on mavlink, 0 on "
        "direct)",
    )  # fmt: skip
    p.add_argument(
        "--impair", metavar="SPEC",
        help="what the link does to what it carries, both ways, seeded by the scenario seed "
        "(mavlink: datagrams; direct: telemetry samples and setpoint batches): "
        "loss=P,dup=P,reorder=P,delay=S,jitter=S (any subset; delay adds to --latency-s; "
        "default none)",
    )  # fmt: skip
    p.add_argument(
        "--charge-compute", action="store_true",
        help="setpoints take effect only after the decision's measured wall time (rounded up to "
        "frames): realistic, not bit-for-bit repeatable",
    )  # fmt: skip


BACKEND_HELP = "kinematic: model (1) itself; jsbsim: JSBSim F-16s with our autopilot"


def add_backend(p: argparse.ArgumentParser, default: str = "kinematic",
                help: str = BACKEND_HELP) -> None:  # fmt: skip
    """``--backend``: run and batch fly kinematic by default, serve and plan jsbsim."""
    p.add_argument("--backend", choices=BACKENDS, default=default, help=help)


def check_workers(workers: int | None) -> None:
    """``--workers`` (run, batch): 1..4 per core, or not given."""
    from sitl_bridge.parallel import max_workers

    if workers is not None and not 1 <= workers <= max_workers():
        raise UsageError(f"--workers: must be 1..{max_workers()} (4 per core), got {workers}")


def check_scenario(scenario: Scenario, backend: str) -> list[str]:
    """The scenario can fly on ``backend`` and the airframe configurations it needs are usable
    (else a one-line error); returns the warnings about altitudes outside their band."""
    from sitl_bridge.scenario import ScenarioError
    from sitl_bridge.world.backends import check_scenario

    try:
        check_scenario(scenario, backend)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    return check_airframes(scenario, backend)


def check_out_dir(out_dir: str, files: Sequence[str], replaced: Sequence[str] = ()) -> None:
    """``--out DIR`` (run, batch), before flying: a directory (or none yet) that can be made and
    ``files`` written in, and each of ``replaced`` there a regular file or absent (not a FIFO,
    a device, a link). Leaves nothing behind."""
    from sitl_bridge.outputs import OutputError, check_destination, check_output_dir

    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UsageError(f"--out: {out_dir} exists and is not a directory")
    try:
        check_output_dir(out_dir, files)
        for name in replaced if os.path.isdir(out_dir) else ():
            check_destination(os.path.join(out_dir, name))
    except OutputError as exc:
        raise UsageError(f"--out: {exc}") from None
