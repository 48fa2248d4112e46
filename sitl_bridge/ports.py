"""The two ports of a run, composed by ``run`` (both in one process), ``plan`` (the planner
port alone) and ``serve`` (the vehicle port alone), under the one scheduler
(:class:`sitl_bridge.clock.Clock`):

- :class:`PlannerPort`: telemetry in, setpoints out, liveness. The paper's strategy (built
  here, once: :func:`build_strategy`) behind a :class:`PlannerEnd` (a link's planner side, or
  ``plan``'s ground station: :class:`GroundEnd`); it times each decision and hands the
  planner's tasking to the referee (:class:`Tasking`) when there is one beside it.
- :class:`VehiclePort`: the World (backend, referee, faults) behind a :class:`VehicleEnd` (a
  link's vehicle side, :class:`LinkVehicleEnd`, or ``serve``'s
  :class:`~sitl_bridge.mavlink.vehicle.VehicleServer`).

A run's step, whichever composition (the vehicle port's side, then the planner port's)::

    vehicles.begin_step()             # faults due; telemetry out (link.to_planner())
    step = planner.decide(t)          # telemetry in, the strategy's decision, the hand-off
    planner.send(step.setpoints, t)   # clamped to the envelope (the one clamp, either link)
    vehicles.take_in()                # ... the commands reach the vehicles (link.to_world())
    vehicles.advance(dt)              # the vehicle port: backend, referee, faults
    clock.wait_until(t + dt)          # lockstep: at once; else the wall clock at its factor

This module never imports CasADi itself (the strategy's modules do, when a planner port is
built), so ``serve`` can use :class:`VehiclePort` without it."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

from planners.records import Decision, Replan, Setpoint, Telemetry

if TYPE_CHECKING:
    from planners.allocation import MapFn, TargetNow
    from planners.strategy import Strategy
    from sitl_bridge.envelope import Envelope
    from sitl_bridge.link import Link
    from sitl_bridge.mavlink.ground import GroundStation
    from sitl_bridge.scenario import Scenario
    from sitl_bridge.world.world import World


def targets_of(scenario: Scenario) -> tuple[TargetNow, ...]:
    from planners.allocation import TargetNow

    return tuple(TargetNow(t.id, t.x_m, t.y_m, t.required) for t in scenario.targets)


def build_strategy(
    scenario: Scenario,
    envelope: Envelope,
    map_fn: MapFn = map,
    parallel_tasks: int | None = None,
) -> Strategy:
    """The strategy of ``scenario``'s planner section, each vehicle planning with its type in
    ``envelope``; ``parallel_tasks`` None keeps the scenario's."""
    from planners.strategy import Strategy, VehicleSetup

    cfg = scenario.planner
    if parallel_tasks is not None:
        cfg = replace(cfg, parallel_tasks=parallel_tasks)
    return Strategy(
        cfg,
        [VehicleSetup(v.id, envelope[v.id], v.altitude_m) for v in scenario.vehicles],
        targets_of(scenario),
        map_fn,
    )


# ---------------------------------------------------------------------- the planner port
class PlannerEnd(Protocol):
    """What carries the planner side's traffic: a link (its planner side), or a ground
    station (:class:`GroundEnd`)."""

    def telemetry(self, time_s: float) -> list[Telemetry]: ...

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None: ...


class Tasking(Protocol):
    """Who is told the planner's tasking (the referee, which judges the attempts)."""

    def assign(self, target: int, vehicles: tuple[int, ...], time_s: float,
               planned_arrival_s: float) -> None: ...  # fmt: skip

    def given_up(self, target: int, time_s: float, reason: str | None) -> None: ...


@dataclass(frozen=True)
class PlannerStep:
    """One step of the planner port: the setpoints decided from the telemetry at ``time_s``,
    the decision's wall time (``compute_s``), the telemetry it saw, and whether the strategy
    is done."""

    time_s: float
    setpoints: tuple[Setpoint, ...]
    compute_s: float
    done: bool
    telemetry: tuple[Telemetry, ...]


class PlannerPort:
    """Telemetry in, setpoints out, liveness: ``strategy`` behind ``end``; ``tasking`` (the
    referee, in ``run``) is told every assignment and every attempt the planner closed."""

    def __init__(self, strategy: Strategy, end: PlannerEnd, tasking: Tasking | None = None):
        self.strategy = strategy
        self.end = end
        self.tasking = tasking
        self.replans = 0
        self._closed = 0  # the strategy's records already handed to the tasking
        self._view: tuple[Telemetry, ...] = ()  # the telemetry of the last decision

    def decide(self, time_s: float) -> PlannerStep:
        """The telemetry at ``time_s`` in, the strategy's step (timed), the hand-off."""
        telemetry = self.end.telemetry(time_s)
        c0 = time.perf_counter()
        out = self.strategy.step(telemetry, time_s)
        compute_s = time.perf_counter() - c0
        self._hand_off(time_s, "engaged in its view")
        for ev in out.events:
            if isinstance(ev, Decision):
                if self.tasking is not None:
                    for target, vehicles, arrival_s in ev.assignments:
                        self.tasking.assign(target, vehicles, ev.time_s, arrival_s)
            elif isinstance(ev, Replan):
                self.replans += 1
        self._view = tuple(telemetry)
        return PlannerStep(time_s, out.setpoints, compute_s, out.done, self._view)

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        self.end.send(setpoints, time_s)

    def heard(self) -> set[int]:
        """Liveness: the vehicles the planner side heard at its last :meth:`decide` (active in
        its telemetry: the end judges, by silence or at once)."""
        return {tm.vehicle for tm in self._view if tm.active}

    def finish(self, time_s: float) -> None:
        """The run is over: open attempts close as failed, and are handed off."""
        self.strategy.finish(time_s)
        self._hand_off(time_s, None)

    def _hand_off(self, time_s: float, default_reason: str | None) -> None:
        records = self.strategy.records
        if self.tasking is not None:
            for rec in records[self._closed :]:
                reason = rec.reason if default_reason is None else rec.reason or default_reason
                self.tasking.given_up(rec.target, time_s, reason)
        self._closed = len(records)


class GroundEnd:
    """``plan``'s planner end: a ground station over MAVLink (what arrived is read before the
    telemetry is taken; setpoints go out with its heartbeat, as the mavlink link sends them)."""

    def __init__(self, ground: GroundStation) -> None:
        self.ground = ground

    def telemetry(self, time_s: float) -> list[Telemetry]:
        self.ground.poll(time_s)
        return self.ground.telemetry(time_s)

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        self.ground.heartbeat(time_s)
        self.ground.command(setpoints, time_s)


# ---------------------------------------------------------------------- the vehicle port
class VehicleEnd(Protocol):
    """What carries the vehicles' traffic: a link's vehicle side (:class:`LinkVehicleEnd`) or
    ``serve``'s :class:`~sitl_bridge.mavlink.vehicle.VehicleServer`."""

    def publish(self) -> None:
        """The world's telemetry out (what is due now)."""

    def poll(self) -> None:
        """Commands in (acted on at once)."""


class LinkVehicleEnd:
    """A link's vehicle side: its telemetry crossing to the planner side, its commands to the
    world (both sides in one process: ``run``)."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def publish(self) -> None:
        self.link.to_planner()

    def poll(self) -> None:
        self.link.to_world()


class VehiclePort:
    """The World (backend, referee, faults) behind ``end``."""

    def __init__(self, world: World, end: VehicleEnd) -> None:
        self.world = world
        self.end = end

    @property
    def time_s(self) -> float:
        return self.world.time_s

    def begin_step(self) -> None:
        """The faults due now, then the world's telemetry out."""
        self.world.begin_step()
        self.end.publish()

    def take_in(self) -> None:
        """The commands that have arrived, acted on."""
        self.end.poll()

    def advance_to(self, t_s: float) -> None:
        """Simulated time forward to ``t_s`` (nothing if it is there already)."""
        if self.world.time_s < t_s - 1e-9:
            self.world.advance(t_s - self.world.time_s)

    def advance(self, dt_s: float) -> None:
        self.world.advance(dt_s)
