"""The one small interface every backend satisfies (kinematic model (1), JSBSim).

A backend owns the simulated aircraft and nothing else: no planner, no sockets, no files.
The runner drives it: ``reset`` once, then repeatedly ``apply`` setpoints, ``advance`` simulated
time and read ``telemetry``; ``fail`` makes a vehicle inactive (it stops answering commands)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from planners.model import VehicleType
from planners.records import Setpoint, Telemetry


@dataclass(frozen=True)
class VehicleInit:
    """Initial condition of one vehicle in the local frame (x east, y north, compass heading)."""

    vehicle: int
    vtype: VehicleType
    x_m: float
    y_m: float
    heading_deg: float
    speed_mps: float
    altitude_m: float


class Backend(Protocol):
    name: str

    def reset(self, vehicles: Sequence[VehicleInit]) -> None:
        """Place the vehicles at their initial conditions; simulated time becomes 0."""

    def apply(self, setpoints: Sequence[Setpoint]) -> None:
        """Hold these setpoints from now on (inactive vehicles ignore them)."""

    def advance(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s``."""

    def telemetry(self) -> list[Telemetry]:
        """Current state of every vehicle, in the order of ``reset``."""

    def fail(self, vehicle: int) -> None:
        """Make ``vehicle`` inactive for the rest of the run. (A backend may also make a vehicle
        inactive by itself, e.g. out of fuel on JSBSim: its telemetry says so, and the runner
        records it as a fault.)"""

    @property
    def time_s(self) -> float:
        """Simulated time since ``reset``."""
