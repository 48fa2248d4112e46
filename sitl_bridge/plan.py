"""``sitl-bridge plan``: only the planner side, in wall-clock time, against vehicles someone else
serves (``sitl-bridge serve``, or ArduPlane SITL instances whose sysids are the scenario's
vehicle ids).

The planner's clock is the wall clock times ``realtime`` (which must match the speed of the
vehicles' world), from 0 when ``plan`` starts; it plans once every vehicle of the scenario has
been heard; the strategy knows
only what the link tells it, so the engagements it reports are its own view (a referee with the
ground truth sits with the vehicles).

Two clocks: this side's (from 0 when ``plan`` starts) and the vehicles' (``time_boot_ms``, from
0 when ``serve`` started). Once the vehicles are heard, the offset between them is taken from
their freshest telemetry and the table is printed in the vehicles' time, as ``serve``'s is, so
the two tables line up. Telemetry that falls behind this clock (a router that cannot keep up,
such as MAVProxy at a high ``--realtime``) is detected from the same stamps and reported."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from planners.strategy import AttemptRecord
from sitl_bridge.clock import Clock
from sitl_bridge.envelope import planning_envelope
from sitl_bridge.frames import FlatEarth
from sitl_bridge.mavlink.codec import wait_readable
from sitl_bridge.mavlink.ground import GroundStation
from sitl_bridge.mavlink.signing import Signing, describe_refusals
from sitl_bridge.ports import GroundEnd, PlannerPort, build_strategy
from sitl_bridge.scenario import AREA_MARGIN_M, Scenario, area_radius_m
from sitl_bridge.signals import sigints


class DiscoveryError(RuntimeError):
    """Not every vehicle of the scenario was heard in time."""


LAG_WARNING_S = 1.0  # simulated seconds telemetry may fall behind before plan says so
LAG_REPEAT_S = 30.0  # simulated seconds between two lag warnings


class VehicleClock:
    """The vehicles' clock (``time_boot_ms``) seen from this side: ``offset_s`` (vehicles' time
    minus this clock, from the freshest telemetry heard) and how far each vehicle's latest
    telemetry lags it (grows when something between cannot keep up)."""

    def __init__(self) -> None:
        self.offset_s: float | None = None
        self.max_lag_s = 0.0
        self.warnings = 0
        self._next_warning_s = -float("inf")

    def update(self, views: dict, now_s: float) -> tuple[int, float] | None:
        """Take in the views' latest stamps; returns (vehicle, lag) to warn about, if any."""
        stamped = [(vid, v.boot_s - v.boot_heard_s) for vid, v in views.items()
                   if v.boot_s is not None]  # fmt: skip
        if not stamped:
            return None
        freshest = max(d for _, d in stamped)
        if self.offset_s is None or freshest > self.offset_s:
            self.offset_s = freshest
        vid, d = min(stamped, key=lambda x: x[1])
        lag = self.offset_s - d
        self.max_lag_s = max(self.max_lag_s, lag)
        if lag > LAG_WARNING_S and now_s >= self._next_warning_s:
            self._next_warning_s = now_s + LAG_REPEAT_S
            self.warnings += 1
            return vid, lag
        return None

    def vehicles_time(self, t_s: float) -> float:
        return t_s + (self.offset_s or 0.0)


@dataclass(frozen=True)
class PlanResult:
    attempts: tuple[AttemptRecord, ...]
    engaged: tuple[int, ...]
    unengaged: tuple[tuple[int, str], ...]
    end_time_s: float
    max_decision_compute_s: float
    stats: dict[str, int]
    clock_offset_s: float = 0.0  # the vehicles' time (time_boot_ms) minus this side's clock
    max_telemetry_lag_s: float = 0.0
    lag_warnings: int = 0
    interrupted: bool = False  # Ctrl-C (or SIGTERM): the table is what was done by then


def plan(
    scenario: Scenario,
    connect: Sequence[str],
    backend: str = "jsbsim",
    realtime: float = 1.0,
    heartbeat_timeout_s: float = 3.0,
    discover_timeout_s: float = 30.0,
    announce: Callable[[str], None] = print,
    signing_key: bytes | None = None,
) -> PlanResult:
    """Plan until every target is settled or ``max_time_s``; ``signing_key``: sign the
    commands and believe only correctly signed telemetry."""
    from sitl_bridge.runner import warm_up
    from sitl_bridge.runspec import check_number  # the bounds every way in has

    realtime = check_number("realtime", realtime)
    discover_timeout_s = check_number("discover_timeout_s", discover_timeout_s)
    check_number("heartbeat_timeout_s", heartbeat_timeout_s)
    warm_up(scenario.planner)  # build the CasADi problems before the clock runs
    types = planning_envelope(scenario, backend)  # the one envelope (the ground clamps to it)
    ground = GroundStation(
        FlatEarth(scenario.origin.lat_deg, scenario.origin.lon_deg), scenario.origin.alt_m,
        types, list(connect), heartbeat_timeout_s=heartbeat_timeout_s,
        signing=None if signing_key is None else Signing(signing_key),
        max_distance_m=area_radius_m(scenario.vehicles, scenario.targets) + AREA_MARGIN_M,
    )  # fmt: skip

    def tell() -> None:  # what the ground station noticed (once a vehicle and kind)
        while ground.notices:
            announce(ground.notices.pop(0))

    cfg = scenario.planner
    try:
        sched = Clock(realtime)  # the one scheduler: here the wall clock at a factor
        clock = sched.now_s

        def hear(timeout_s: float) -> None:  # while waiting: what the vehicles send
            wait_readable(ground.endpoints, timeout_s)
            ground.poll(clock())

        want = set(types)
        while not want <= {tm.vehicle for tm in ground.telemetry(clock())}:
            if time.monotonic() - sched.wall0 > discover_timeout_s:
                raise DiscoveryError(
                    discovery_problem(ground, want, discover_timeout_s, connect, signing_key)
                )
            ground.heartbeat(clock())
            wait_readable(ground.endpoints, 0.05)
            ground.poll(clock())
            tell()
        clocks = VehicleClock()
        clocks.update(ground.views, clock())
        announce(f"planning for vehicles {sorted(want)} over {', '.join(connect)}")
        announce(f"clocks: the vehicles' time (time_boot_ms) is this side's + "
                 f"{clocks.offset_s or 0.0:.1f} s; times below are the vehicles'")  # fmt: skip
        strategy = build_strategy(scenario, types)  # as run builds it
        planner = PlannerPort(strategy, GroundEnd(ground))  # the planner port alone
        t0 = t = clock()  # one clock for the planner and its ground station
        interrupted = False
        signals = sigints()
        try:
            while True:
                if sigints() > signals:  # an interrupt a solver call swallowed
                    raise KeyboardInterrupt
                step = planner.decide(t)
                if step.done or t - t0 >= cfg.max_time_s:
                    break
                planner.send(step.setpoints, t)
                lagging = clocks.update(ground.views, t)
                if lagging is not None:
                    announce(
                        f"warning: telemetry lags the clock by {lagging[1]:.1f} s (vehicle "
                        f"{lagging[0]}): something between the vehicles and plan (a router such "
                        f"as MAVProxy) cannot keep up at --realtime {realtime:g}; plans are made "
                        "from old positions (docs/mavlink.md, 'How fast a router keeps up')"
                    )  # fmt: skip
                sched.wait_until(t + cfg.control_period_s, hear)
                tell()
                t = clock()
        except KeyboardInterrupt:  # Ctrl-C: the table of what was done so far
            interrupted = True
        except RuntimeError:  # a solver's report of the interrupt is the interrupt
            if sigints() == signals:
                raise
            interrupted = True
        planner.finish(t)
    finally:
        ground.close()
    return PlanResult(
        tuple(sorted(strategy.records, key=lambda a: (a.assigned_at_s, a.target))),
        tuple(sorted(strategy.engaged_targets)), tuple(sorted(strategy.unengageable.items())),
        t, max((d.compute_s for d in strategy.decisions), default=0.0), ground.counts(),
        clocks.offset_s or 0.0, clocks.max_lag_s, clocks.warnings, interrupted,
    )  # fmt: skip


def discovery_problem(ground: GroundStation, want: set[int], timeout_s: float,
                      connect: Sequence[str], signing_key: bytes | None) -> str:  # fmt: skip
    """Why discovery failed, in the user's terms, and what to do."""
    where = f"within {timeout_s:g} s at {', '.join(connect)}"
    beats = sorted(v for v in ground.views if v in want)
    placed = sorted(v for v, view in ground.views.items() if view.gpi is not None)
    st = ground.counts()
    if beats:
        silent = sorted(want - set(placed))
        text = (f"--connect: vehicles {silent} were not located {where}: heartbeats came from "
                f"{beats} of {sorted(want)}, positions (GLOBAL_POSITION_INT) from "
                f"{placed or 'none'}")  # fmt: skip
        if st["implausible"]:
            text += (f"; {st['implausible']} impossible positions or speeds were dropped (is "
                     "it the scenario these vehicles fly?)")  # fmt: skip
        elif set(silent) & set(beats):
            text += "; ask the vehicles to stream positions (SET_MESSAGE_INTERVAL 33)"
        return text
    text = f"--connect: heard no vehicle of {sorted(want)} {where}"
    if signing_key is not None:
        bad, unsigned = st["signing_bad_signature"], st["signing_unsigned"]
        if bad:
            return (f"{text}: refused {bad} frames signed with another key (and {unsigned} "
                    "unsigned): give both sides the same --signing-key")  # fmt: skip
        if unsigned:
            return (f"{text}: refused {unsigned} unsigned frames: the vehicles do not sign; "
                    "give them the same --signing-key, or plan without one")  # fmt: skip
        return (f"{text}: nothing arrived; are they served there (sitl-bridge serve prints "
                "each endpoint), with the same --signing-key?")  # fmt: skip
    if ground.frames_heard:
        return (f"{text}: {ground.frames_heard} datagrams arrived, none from a vehicle of the "
                "scenario (compid 1, its vehicle ids)")  # fmt: skip
    return (f"{text}: nothing arrived; are they served there (sitl-bridge serve prints each "
            "endpoint)? A serve with --signing-key answers only a signed plan: give plan the "
            "same --signing-key")  # fmt: skip


def describe(result: PlanResult) -> str:
    """The table, in the vehicles' time (``time_boot_ms``: the clock of ``serve``'s table)."""
    off = result.clock_offset_s
    lines = []
    if result.interrupted:
        lines.append("interrupted: the attempts so far (one still open: 'the run ended ...')")
    lines.append(f"{'target':>6} {'vehicles':>10} {'assigned s':>10} {'arrived s':>10} "
                 f"{'spread s':>9}  result (the planner's view)")  # fmt: skip
    for a in result.attempts:
        arrived = max((t for _, t in a.arrivals_s), default=None)
        arrived_text = "-" if arrived is None else f"{arrived + off:.2f}"
        spread = "-" if a.spread_s is None else f"{a.spread_s:.3f}"
        lines.append(
            f"{a.target:>6} {','.join(map(str, a.vehicles)):>10} {a.assigned_at_s + off:>10.2f} "
            f"{arrived_text:>10} {spread:>9}  "
            + ("engaged" if a.engaged else f"failed: {a.reason}")
        )
    lines.append(
        f"engaged: {', '.join(map(str, result.engaged)) or 'none'}   ended at "
        f"{result.end_time_s + off:.1f} s   max decision compute: "
        f"{result.max_decision_compute_s:.4f} s"
    )
    lines.append(
        f"times in the vehicles' clock (time_boot_ms; this side's clock + {off:.1f} s); "
        f"telemetry lag: max {result.max_telemetry_lag_s:.2f} s"
        + (
            f" ({result.lag_warnings} warning{'s' * (result.lag_warnings != 1)})"
            if result.lag_warnings
            else ""
        )
    )
    for j, reason in result.unengaged:
        lines.append(f"target {j} not engaged: {reason}")
    st = result.stats
    line = (f"link: {st['commands_sent']} commands sent, {st['acks_accepted']} accepted, "
            f"{st['retries']} retries")  # fmt: skip
    if st.get("implausible") or st.get("other_endpoint"):
        line += (f"; dropped {st['implausible']} impossible telemetry messages and "
                 f"{st['other_endpoint']} from a second endpoint of one sysid")  # fmt: skip
    if "signing_accepted" in st:
        line += "; " + describe_refusals(st)
    lines.append(line)
    return "\n".join(lines)
