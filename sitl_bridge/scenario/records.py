"""The typed, frozen records a scenario file becomes."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

from planners.model import VehicleType
from planners.records import StrategyConfig as PlannerConfig
from sitl_bridge.scenario.errors import ScenarioError, describe, short_repr
from sitl_bridge.scenario.limits import AREA_MARGIN_M, MAX_SEED


class FrozenMapping(Mapping[str, VehicleType]):
    """A small read-only, hashable and picklable mapping (``MappingProxyType`` is not
    picklable, and scenarios travel to batch workers)."""

    __slots__ = ("_data",)

    def __init__(self, items: Mapping[str, VehicleType] | Iterable[tuple[str, VehicleType]] = ()):
        object.__setattr__(self, "_data", dict(items))

    def __setattr__(self, name: str, value: object) -> NoReturn:
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __getitem__(self, key: str) -> VehicleType:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(tuple(self._data.items()))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (tuple(self._data.items()),))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._data!r})"


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local frame (WGS-84 degrees, metres above mean sea level)."""

    lat_deg: float = -33.95
    lon_deg: float = 151.18
    alt_m: float = 0.0


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle's initial condition; ``id`` is its MAVLink system id (1-250)."""

    id: int
    type: str
    x_m: float
    y_m: float
    heading_deg: float  # compass, in [0, 360)
    speed_mps: float
    altitude_m: float
    fault_probability: float = 0.0


@dataclass(frozen=True)
class TargetSpec:
    """A target and the number of vehicles that must arrive at it together."""

    id: int
    x_m: float
    y_m: float
    required: int = 1


@dataclass(frozen=True)
class FaultSpec:
    """A deterministic fault: ``vehicle`` becomes inactive at sim time ``time_s``."""

    vehicle: int
    time_s: float


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``vehicle_types`` holds the built-in types plus the file's (the
    file's override built-ins of the same name); ``source`` names the file it came from."""

    name: str
    seed: int
    origin: Origin
    vehicle_types: Mapping[str, VehicleType]
    vehicles: tuple[VehicleSpec, ...]
    targets: tuple[TargetSpec, ...]
    planner: PlannerConfig
    faults: tuple[FaultSpec, ...]
    source: str
    identified_types: frozenset[str] = frozenset()  # types given by their airframe alone

    def vehicle_type(self, spec: VehicleSpec) -> VehicleType:
        """The :class:`VehicleType` that ``spec`` flies."""
        return self.vehicle_types[spec.type]

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed (e.g. ``--seed N`` or a batch's seed range)."""
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ScenarioError(self.source, "seed", f"expected an integer, got {describe(seed)}")
        if not 0 <= seed <= MAX_SEED:
            raise ScenarioError(
                self.source, "seed", f"must be 0..{MAX_SEED}, got {short_repr(seed)}"
            )
        return dataclasses.replace(self, seed=seed)


def area_radius_m(vehicles: Iterable[VehicleSpec], targets: Iterable[TargetSpec]) -> float:
    """Radius of the scenario's area around its origin: its farthest vehicle or target, and
    :data:`AREA_MARGIN_M` more."""
    far = max((math.hypot(p.x_m, p.y_m) for p in (*vehicles, *targets)), default=0.0)
    return far + AREA_MARGIN_M
