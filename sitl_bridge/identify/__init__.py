"""Identification of model (1): fly step responses, fit alpha_theta, alpha_v, the turn-rate
limit and the speed range, and write a vehicle-type file.

- :mod:`~sitl_bridge.identify.fitting`: the fitting, shared by both (no simulator, no sockets);
- :mod:`~sitl_bridge.identify.flights`: JSBSim's F-16 under our autopilot, in process
  (``sitl-bridge identify f16``);
- :mod:`~sitl_bridge.identify.live`: any fixed-wing in GUIDED over MAVLink
  (``sitl-bridge identify --connect URL --sysid N``).

The command's options and checks, both ways, are :mod:`sitl_bridge.cli.identify`'s. The
flights' names (``identify``, ``best_level_turn``, ...) are reachable from here as before;
they load JSBSim only when first used, so importing the fitting does not."""

from __future__ import annotations

import importlib
from typing import Any

from sitl_bridge.identify.fitting import *  # noqa: F403


def __getattr__(name: str) -> Any:
    if name.startswith("__") or name in ("flights", "live", "fitting", "output"):
        raise AttributeError(name)
    flights = importlib.import_module("sitl_bridge.identify.flights")
    try:
        return getattr(flights, name)
    except AttributeError:
        raise AttributeError(f"module 'sitl_bridge.identify' has no attribute {name!r}") from None
