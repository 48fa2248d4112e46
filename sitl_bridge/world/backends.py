"""The one registry of backends by name: a new backend is one module (a class satisfying
:class:`~sitl_bridge.world.base.Backend`) and one line in :data:`REGISTRY`.

Everything that knows a backend only by its name (the command line, a run spec, the planner
side of ``plan``) asks here; nothing else compares backend names. A backend's module is imported
only when that backend is asked for (JSBSim's own library is imported later still, when its
first aircraft is made)."""

from __future__ import annotations

import importlib

from planners.model import VehicleType
from sitl_bridge.scenario import Scenario
from sitl_bridge.world.base import Backend

__all__ = [
    "BACKENDS",
    "REGISTRY",
    "altitude_warnings",
    "backend_class",
    "check_scenario",
    "default_link",
    "make_backend",
    "planning_types",
]

# name -> "module:class"
REGISTRY: dict[str, str] = {
    "kinematic": "sitl_bridge.world.kinematic:KinematicBackend",
    "jsbsim": "sitl_bridge.world.jsbsim_backend:JSBSimBackend",
}
BACKENDS: tuple[str, ...] = tuple(REGISTRY)


def backend_class(name: str) -> type[Backend]:
    """The class of the backend called ``name`` (:class:`ValueError` for an unknown name)."""
    where = REGISTRY.get(name) if isinstance(name, str) else None
    if where is None:
        raise ValueError(f"unknown backend {name!r}; choose from {BACKENDS}")
    module, _, cls = where.partition(":")
    return getattr(importlib.import_module(module), cls)


def _cls(backend: str | Backend) -> type[Backend]:
    return backend_class(backend) if isinstance(backend, str) else type(backend)


def make_backend(name: str, scenario: Scenario) -> Backend:
    """The backend called ``name``, made for ``scenario``."""
    return backend_class(name).for_scenario(scenario)


def default_link(backend: str | Backend) -> str:
    """The link a run on ``backend`` takes when none is given."""
    return _cls(backend).default_link


def check_scenario(scenario: Scenario, backend: str | Backend) -> None:
    """What a valid ``scenario`` must also satisfy on ``backend``
    (:class:`~sitl_bridge.scenario.ScenarioError` otherwise)."""
    _cls(backend).check(scenario)


def planning_types(scenario: Scenario, backend: str | Backend) -> dict[int, VehicleType]:
    """The vehicle type each vehicle's planner uses on ``backend``, by vehicle id."""
    return _cls(backend).planning_types(scenario)


def altitude_warnings(scenario: Scenario, backend: str | Backend) -> list[str]:
    """The backend's warnings about ``scenario`` (on JSBSim: vehicles outside the altitude band
    their airframe was identified over)."""
    return _cls(backend).warnings(scenario)
