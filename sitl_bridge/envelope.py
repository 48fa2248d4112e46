"""Envelopes, in one place: what each vehicle's planner may ask of it, what each aircraft
accepts, and the one clamp every link applies to the planners' setpoints before they travel.

- :func:`planning_envelope`: the vehicle type each vehicle's planner plans with (the
  scenario's on ``kinematic``, the identified envelope on ``jsbsim``; see
  :func:`sitl_bridge.world.backends.planning_types`). The runner, ``plan`` and both links take it
  from here.
- :func:`clamp`: a setpoint's speed into its vehicle's planning envelope. The direct link and the
  MAVLink ground station both call it, so an out-of-envelope setpoint reaches the vehicle the
  same way on either link (before, only the ground station clamped).
- :func:`flight_limits`: the speed range and turn limit each aircraft itself accepts (what its
  MAVLink vehicle answers and DENIES by): on JSBSim what its autopilot's reference flies, else
  its type's (the backend's ``accepted_limits``)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
from typing import TYPE_CHECKING

from planners.model import VehicleType
from planners.records import Setpoint

if TYPE_CHECKING:
    from sitl_bridge.scenario import Scenario
    from sitl_bridge.world.world import World

Envelope = Mapping[int, VehicleType]  # vehicle id -> the type its planner plans with


def planning_envelope(scenario: Scenario, backend: str) -> dict[int, VehicleType]:
    """The vehicle type each vehicle's planner uses on ``backend`` (a backend's name)."""
    from sitl_bridge.world.backends import planning_types

    return planning_types(scenario, backend)


def clamp_speed(speed_mps: float, vt: VehicleType) -> float:
    return min(max(speed_mps, vt.v_min_mps), vt.v_max_mps)


def clamp(setpoints: Iterable[Setpoint], envelope: Envelope) -> list[Setpoint]:
    """``setpoints`` with each speed within its vehicle's planning envelope (a vehicle the
    envelope does not know, or a non-finite value, passes as it is: the link decides)."""
    out = []
    for sp in setpoints:
        vt = envelope.get(sp.vehicle)
        if vt is not None:
            speed = clamp_speed(sp.speed_mps, vt)
            if speed != sp.speed_mps and speed == speed:  # (NaN stays NaN)
                sp = replace(sp, speed_mps=speed)
        out.append(sp)
    return out


def flight_limits(world: World) -> dict[int, tuple[float, float, float]]:
    """vehicle -> (v_min_mps, v_max_mps, turn_rate_max_dps) the aircraft itself accepts (the
    backend's :meth:`~sitl_bridge.world.base.Backend.accepted_limits`: on JSBSim what its
    autopilot's reference flies, else its type's)."""
    by_type: dict[VehicleType, tuple[float, float, float]] = {}
    out = {}
    for start in world.starts:
        vt = start.vtype
        if vt not in by_type:
            by_type[vt] = world.backend.accepted_limits(vt)
        out[start.vehicle] = by_type[vt]
    return out
