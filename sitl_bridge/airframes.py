"""Identified airframe configurations: ``aircraft/<name>.yaml``, written by ``sitl-bridge
identify``, and ``<user dir>/<name>.yaml`` (:func:`user_aircraft_dir`), where ``identify``
writes by default; a user file of the same name is the one used. A configuration is one JSBSim
airframe (the file's ``airframe``: the JSBSim model flown), its fuel load and our autopilot's
reference model, with the model (1) parameters identified for it. ``f16`` is the default (a
close model (1) fit); ``f16-agile`` turns at 92 % of the airframe's best sustained turn at
every speed and altitude (a looser fit); README.md compares them.

Also vehicle types identified over MAVLink (``sitl-bridge identify --connect``), which a
scenario names by path (``vehicle_types: {plane: {identified: plane.yaml}}``, relative to the
scenario file, else in :func:`user_types_dir`, where ``identify --connect`` writes by default):
:func:`load_identified_type`.

A leaf: it loads and checks these files and makes the identified :class:`VehicleType`; what a
backend makes of them (which type the planners fly, which altitudes a scenario may use) is the
backend's (:mod:`sitl_bridge.world.jsbsim_backend`). No JSBSim import here: the scenario loader
and the planners' side read these files too."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from planners.model import VehicleType

_HERE = Path(__file__).resolve().parent
# a wheel carries them as sitl_bridge/aircraft/; a checkout (and an editable install) has them
# at its top level
AIRCRAFT_DIR = _HERE / "aircraft" if (_HERE / "aircraft").is_dir() else _HERE.parent / "aircraft"


USER_DIR_ENV = "SITL_BRIDGE_AIRCRAFT_DIR"


def user_aircraft_dir() -> Path:
    """Where ``sitl-bridge identify`` writes by default and the backend looks first:
    ``$SITL_BRIDGE_AIRCRAFT_DIR`` if set, else ``$XDG_CONFIG_HOME/sitl-bridge/aircraft``
    (``~/.config/sitl-bridge/aircraft``). Never inside the installed package."""
    env = os.environ.get(USER_DIR_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "sitl-bridge" / "aircraft"


def user_types_dir() -> Path:
    """Where ``sitl-bridge identify --connect`` writes vehicle types by default, and where a
    scenario's ``identified:`` file is looked for when it is not beside the scenario: the
    ``types`` folder next to :func:`user_aircraft_dir`."""
    return user_aircraft_dir().parent / "types"


def find_identified_type(name: str, scenario_dir: Path) -> tuple[Path | None, list[Path]]:
    """The file a scenario's ``identified: NAME`` means: ``NAME`` itself if absolute, else
    relative to ``scenario_dir``, else in :func:`user_types_dir`. Returns (the file or
    ``None``, the places looked)."""
    p = Path(name).expanduser()
    places = [p] if p.is_absolute() else [scenario_dir / p, user_types_dir() / p]
    return next((q for q in places if q.is_file()), None), places


IDENTIFIED_KEYS = ("alpha_theta", "alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps")


def load_identified_type(path: Path) -> dict[str, Any]:
    """The model (1) parameters of a vehicle-type file written by ``identify --connect`` (the
    keys :data:`IDENTIFIED_KEYS`, unchecked values: the scenario validator checks them as it
    checks a type written out); :class:`AirframeError` (``FILE: reason``) for a file that cannot
    be read or is not such a file."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise AirframeError(f"{path}: cannot be read: {first}") from None
    if not isinstance(data, dict):
        raise AirframeError(f"{path}: not a vehicle-type file (expected a mapping)")
    if "reference_model" in data and "identified_over" not in data:
        raise AirframeError(
            f"{path}: an airframe configuration of our autopilot, not a vehicle type: name it "
            "with 'airframe:' instead"
        )
    return {k: data[k] for k in IDENTIFIED_KEYS if k in data}


def aircraft_yaml(config: str) -> Path:
    """Path of the identification result of ``config``: the user's
    (``<user dir>/<config>.yaml``) if there is one, else the shipped ``aircraft/<config>.yaml``."""
    user = user_aircraft_dir() / f"{config}.yaml"
    return user if user.is_file() else AIRCRAFT_DIR / f"{config}.yaml"


def describe_path(config: str) -> str:
    """How messages name the file of ``config``: ``aircraft/<config>.yaml`` for a shipped one,
    the full path for the user's."""
    p = aircraft_yaml(config)
    return f"aircraft/{config}.yaml" if p.parent == AIRCRAFT_DIR else str(p)


def configurations() -> tuple[str, ...]:
    """The identified configurations there are (names of ``*.yaml`` shipped or the user's)."""
    names = {p.stem for p in AIRCRAFT_DIR.glob("*.yaml")}
    user = user_aircraft_dir()
    if user.is_dir():
        names |= {p.stem for p in user.glob("*.yaml")}
    return tuple(sorted(names))


class AirframeError(ValueError):
    """An airframe configuration that is missing or cannot be used (one line: what and why)."""


_NUMBERS = ("alpha_theta", "alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps")
_REFERENCE = ("alpha_theta", "alpha_v", "turn_rate_max_dps", "v_min_mps", "v_max_mps")


def load_identified(config: str) -> dict[str, Any]:
    """The identification result of ``config``, checked: :class:`AirframeError` naming the file
    and the key when there is none or it is not a usable identification result."""
    p = aircraft_yaml(config)
    where = describe_path(config)
    if not p.is_file():
        known = ", ".join(configurations()) or "none"
        out = user_aircraft_dir() / f"{config}.yaml"
        raise AirframeError(
            f"no identified airframe configuration {config!r} ({where} or {out}; known: "
            f"{known}); make one with: sitl-bridge identify f16 [options] --out {out}"
        )
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise AirframeError(f"{where}: cannot be read: {first}") from None
    if not isinstance(data, dict):
        raise AirframeError(f"{where}: not an identification result (expected a mapping)")
    if data.get("airframe") != "f16":
        raise AirframeError(
            f"{where}: airframe: our autopilot flies the f16, not {data.get('airframe')!r}"
        )

    def positive(m: Any, keys: tuple[str, ...], prefix: str) -> None:
        if not isinstance(m, dict):
            raise AirframeError(f"{where}: {prefix.rstrip('.')}: missing or not a mapping")
        for k in keys:
            x = m.get(k)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not x > 0:
                raise AirframeError(f"{where}: {prefix}{k}: expected a positive number, got {x!r}")
        if not m["v_max_mps"] > m["v_min_mps"]:
            raise AirframeError(f"{where}: {prefix}v_max_mps: must be above v_min_mps")

    positive(data, _NUMBERS, "")
    positive(data.get("reference_model"), _REFERENCE, "reference_model.")
    return data


def sustained_turn_dps(data: dict[str, Any], band_m: tuple[float, float] | None = None) -> float:
    """The lowest sustained turn rate (deg/s) of an identification result over its speed range
    and the altitude band ``band_m`` (lowest, highest altitude; ``None``: all the altitudes it
    was identified at). Linear in altitude between the identified altitudes, held beyond them,
    as the autopilot's schedule is."""
    table = data.get("sustained_turn_rate_dps")
    if band_m is None or not isinstance(table, dict) or not table:
        return float(data["turn_rate_max_dps"])
    rows: dict[float, list[float]] = {}
    for key, rate in table.items():
        alt = key.split("_h")[1]
        rows.setdefault(float(alt), []).append(float(rate))
    alts = sorted(rows)
    worst = [min(rows[a]) for a in alts]
    lo, hi = band_m
    ends = np.interp([lo, hi], alts, worst)  # linear between, held beyond the ends
    inside = [w for a, w in zip(alts, worst, strict=True) if lo < a < hi]
    return round(min([*ends.tolist(), *inside]), 2)


def identified_vehicle_type(
    config: str = "f16", name: str | None = None, band_m: tuple[float, float] | None = None
) -> VehicleType:
    """Model (1) as identified for ``config`` under our autopilot (fitted alpha_theta and alpha_v,
    the speed range and the lowest sustained turn rate, over the altitude band ``band_m`` of the
    vehicles that fly it, or over all identified altitudes), for planners flying that
    configuration. The type's ``airframe`` is ``config``."""
    d = load_identified(config)
    return VehicleType(
        name or f"{config}-identified",
        float(d["alpha_theta"]),
        float(d["alpha_v"]),
        float(d["v_min_mps"]),
        float(d["v_max_mps"]),
        sustained_turn_dps(d, band_m),
        airframe=config,
    )
