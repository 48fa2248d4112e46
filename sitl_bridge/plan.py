"""``sitl-bridge plan``: only the planner side, in wall-clock time, against vehicles someone else
serves (``sitl-bridge serve``, or ArduPlane SITL instances whose sysids are the scenario's
vehicle ids).

The planner's clock is the wall clock times ``realtime`` (which must match the speed of the
vehicles' world), from 0 when ``plan`` starts; it plans once every vehicle of the scenario has
been heard; the strategy knows
only what the link tells it, so the engagements it reports are its own view (a referee with the
ground truth sits with the vehicles)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from planners.allocation import TargetNow
from planners.strategy import AttemptRecord, Strategy, VehicleSetup
from sitl_bridge.airframes import planning_types
from sitl_bridge.frames import FlatEarth
from sitl_bridge.mavlink.codec import wait_readable
from sitl_bridge.mavlink.ground import GroundStation
from sitl_bridge.mavlink.signing import Signing, describe_refusals
from sitl_bridge.scenario import Scenario


class DiscoveryError(RuntimeError):
    """Not every vehicle of the scenario was heard in time."""


@dataclass(frozen=True)
class PlanResult:
    attempts: tuple[AttemptRecord, ...]
    engaged: tuple[int, ...]
    unengaged: tuple[tuple[int, str], ...]
    end_time_s: float
    max_decision_compute_s: float
    stats: dict[str, int]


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

    warm_up(scenario.planner)  # build the CasADi problems before the clock runs
    types = planning_types(scenario, backend)
    ground = GroundStation(
        FlatEarth(scenario.origin.lat_deg, scenario.origin.lon_deg), scenario.origin.alt_m,
        types, list(connect), heartbeat_timeout_s=heartbeat_timeout_s,
        signing=None if signing_key is None else Signing(signing_key),
    )  # fmt: skip
    cfg = scenario.planner
    try:
        wall0 = time.monotonic()

        def clock() -> float:
            return (time.monotonic() - wall0) * realtime

        want = set(types)
        while not want <= {tm.vehicle for tm in ground.telemetry(clock())}:
            if time.monotonic() - wall0 > discover_timeout_s:
                heard = sorted(ground.views)
                raise DiscoveryError(
                    f"--connect: heard vehicles {heard or 'none'} of {sorted(want)} within "
                    f"{discover_timeout_s:g} s at {', '.join(connect)}"
                )
            ground.heartbeat(clock())
            wait_readable(ground.endpoints, 0.05)
            ground.poll(clock())
        announce(f"planning for vehicles {sorted(want)} over {', '.join(connect)}")
        strategy = Strategy(
            cfg,
            [VehicleSetup(v.id, types[v.id], v.altitude_m) for v in scenario.vehicles],
            [TargetNow(t.id, t.x_m, t.y_m, t.required) for t in scenario.targets],
        )
        t0 = t = clock()  # one clock for the planner and its ground station
        while True:
            ground.poll(t)
            out = strategy.step(ground.telemetry(t), t)
            if out.done or t - t0 >= cfg.max_time_s:
                break
            ground.heartbeat(t)
            ground.command(out.setpoints, t)
            due = wall0 + (t + cfg.control_period_s) / realtime
            while (left := due - time.monotonic()) > 0:
                wait_readable(ground.endpoints, min(left, 0.05))
                ground.poll(clock())
            t = clock()
        strategy.finish(t)
    finally:
        ground.close()
    return PlanResult(
        tuple(sorted(strategy.records, key=lambda a: (a.assigned_at_s, a.target))),
        tuple(sorted(strategy.engaged_targets)), tuple(sorted(strategy.unengageable.items())),
        t, max((d.compute_s for d in strategy.decisions), default=0.0), ground.counts(),
    )  # fmt: skip


def describe(result: PlanResult) -> str:
    lines = [f"{'target':>6} {'vehicles':>10} {'assigned s':>10} {'arrived s':>10} "
             f"{'spread s':>9}  result (the planner's view)"]  # fmt: skip
    for a in result.attempts:
        arrived = max((t for _, t in a.arrivals_s), default=float("nan"))
        spread = "-" if a.spread_s is None else f"{a.spread_s:.3f}"
        lines.append(
            f"{a.target:>6} {','.join(map(str, a.vehicles)):>10} {a.assigned_at_s:>10.2f} "
            f"{arrived:>10.2f} {spread:>9}  " + ("engaged" if a.engaged else f"failed: {a.reason}")
        )
    lines.append(
        f"engaged: {', '.join(map(str, result.engaged)) or 'none'}   ended at "
        f"{result.end_time_s:.1f} s   max decision compute: {result.max_decision_compute_s:.4f} s"
    )
    for j, reason in result.unengaged:
        lines.append(f"target {j} not engaged: {reason}")
    st = result.stats
    line = (f"link: {st['commands_sent']} commands sent, {st['acks_accepted']} accepted, "
            f"{st['retries']} retries")  # fmt: skip
    if "signing_accepted" in st:
        line += "; " + describe_refusals(st)
    lines.append(line)
    return "\n".join(lines)
