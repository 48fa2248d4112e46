"""Typed, frozen records that cross the boundary between planners and the bridge.

Units are in the names; headings here are compass degrees (0 = north, clockwise), as on MAVLink
and in scenario files. Planners convert with :mod:`planners.model`'s two functions only."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Setpoint:
    """What a planner asks one vehicle to fly."""

    vehicle: int
    heading_deg: float
    speed_mps: float
    altitude_m: float


@dataclass(frozen=True)
class Telemetry:
    """What the bridge reports of one vehicle."""

    vehicle: int
    time_s: float
    x_m: float
    y_m: float
    altitude_m: float
    heading_deg: float
    speed_mps: float
    active: bool = True
