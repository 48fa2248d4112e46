"""The planner port's one construction: the paper's strategy for a scenario, planning with the
envelope of :func:`sitl_bridge.envelope.planning_envelope`. ``run`` (both ports in one process)
and ``plan`` (the planner port alone) both build it here; ``serve`` (the vehicle port alone)
never imports this module, so it needs no CasADi.

A run's step, whichever composition (the planner port's side, then the vehicle port's)::

    link.to_planner()            # telemetry (and acknowledgements) cross to the planner side
    out = strategy.step(link.telemetry(t), t)
    link.send(out.setpoints, t)  # clamped to the envelope (the one clamp, in either link)
    link.to_world()              # ... cross to the vehicles
    world.advance(dt)            # the vehicle port: backend, referee, faults
    clock.wait_until(t + dt)     # lockstep: at once; else the wall clock at its factor"""

from __future__ import annotations

from dataclasses import replace

from planners.allocation import MapFn, TargetNow
from planners.strategy import Strategy, VehicleSetup
from sitl_bridge.envelope import Envelope
from sitl_bridge.scenario import Scenario


def targets_of(scenario: Scenario) -> tuple[TargetNow, ...]:
    return tuple(TargetNow(t.id, t.x_m, t.y_m, t.required) for t in scenario.targets)


def build_strategy(
    scenario: Scenario,
    envelope: Envelope,
    map_fn: MapFn = map,
    parallel_tasks: int | None = None,
) -> Strategy:
    """The strategy of ``scenario``'s planner section, each vehicle planning with its type in
    ``envelope``; ``parallel_tasks`` None keeps the scenario's."""
    cfg = scenario.planner
    if parallel_tasks is not None:
        cfg = replace(cfg, parallel_tasks=parallel_tasks)
    return Strategy(
        cfg,
        [VehicleSetup(v.id, envelope[v.id], v.altitude_m) for v in scenario.vehicles],
        targets_of(scenario),
        map_fn,
    )
