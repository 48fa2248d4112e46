"""Identified airframe configurations: ``aircraft/<name>.yaml``, written by ``sitl-bridge
identify``. A configuration is one JSBSim airframe (the file's ``airframe``: the JSBSim model
flown), its fuel load and our autopilot's reference model, with the model (1) parameters
identified for it. ``f16`` is the default (a close model (1) fit); ``f16-agile`` turns at 92 % of
the airframe's best sustained turn at every speed and altitude (a looser fit); README.md compares
them.

No JSBSim import here: the scenario loader and the planners' side read these files too."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from planners.model import VehicleType

AIRCRAFT_DIR = Path(__file__).resolve().parents[1] / "aircraft"


def aircraft_yaml(config: str) -> Path:
    """Path of the identification result of ``config`` (``aircraft/<config>.yaml``)."""
    return AIRCRAFT_DIR / f"{config}.yaml"


def configurations() -> tuple[str, ...]:
    """The identified configurations there are (names of ``aircraft/*.yaml``)."""
    return tuple(sorted(p.stem for p in AIRCRAFT_DIR.glob("*.yaml")))


def load_identified(config: str) -> dict[str, Any]:
    """The identification result of ``config``; :class:`FileNotFoundError` naming the known
    configurations when there is none."""
    p = aircraft_yaml(config)
    if not p.is_file():
        known = ", ".join(configurations()) or "none"
        raise FileNotFoundError(
            f"no identified airframe configuration {config!r} (aircraft/{config}.yaml; known: "
            f"{known}); make one with: sitl-bridge identify f16 --out aircraft/{config}.yaml"
        )
    data = yaml.safe_load(p.read_text())
    if not isinstance(data, dict) or "alpha_theta" not in data:
        raise ValueError(f"{p}: not an identification result")
    return data


def identified_vehicle_type(config: str = "f16", name: str | None = None) -> VehicleType:
    """Model (1) as identified for ``config`` under our autopilot (fitted alpha_theta and alpha_v,
    the sustained turn-rate limit and the speed range), for planners flying that configuration.
    The type's ``airframe`` is ``config``."""
    d = load_identified(config)
    return VehicleType(
        name or f"{config}-identified",
        float(d["alpha_theta"]),
        float(d["alpha_v"]),
        float(d["v_min_mps"]),
        float(d["v_max_mps"]),
        float(d["turn_rate_max_dps"]),
        airframe=config,
    )
