"""Scenario files: strict YAML loading and validation into typed, frozen records.

The file format is the scenario-file contract that docs/scenario.md documents. Loading is
strict, because a batch of hundreds of runs must not silently fly a typo:

* YAML is read with a loader derived from :class:`yaml.SafeLoader` that rejects every explicit
  tag (``!!python/object``, ``!!str``, ``!custom``, ...) and duplicate mapping keys;
* every level rejects unknown keys, checks types (a boolean is not a number, ids are integers),
  finiteness and ranges;
* every problem is a :class:`ScenarioError` whose text is ``"FILE: key.path: reason"``, the line
  the command line prints after ``error:``.

The package, by role: :mod:`~sitl_bridge.scenario.records` (the frozen records),
:mod:`~sitl_bridge.scenario.strict_yaml` (the loader), :mod:`~sitl_bridge.scenario.schema` (every
key of every section, written once: the validation's allowed and required keys, the reference in
docs/scenario.md and docs/scenario.schema.json come from it),
:mod:`~sitl_bridge.scenario.validation` (values to records), :mod:`~sitl_bridge.scenario.limits`
(the bounds) and :mod:`~sitl_bridge.scenario.errors`. What a scenario must also satisfy on one
backend is that backend's (``check``, :mod:`sitl_bridge.world.base`).

Units are in the names; headings are compass degrees (0 = north, clockwise), positions are metres
in the local frame (x east, y north) around :class:`Origin`.
"""

from __future__ import annotations

from sitl_bridge.scenario.errors import ROOT, ScenarioError, describe, short_repr
from sitl_bridge.scenario.limits import (
    ALTITUDE_STEP_M,
    AREA_MARGIN_M,
    DEFAULT_ALTITUDE_M,
    DEFAULT_ALTITUDE_NOTE,
    FORMULATIONS,
    FRAME_S,
    MAX_ALPHA,
    MAX_ALTITUDE_M,
    MAX_AREA_LAT_DEG,
    MAX_DISTANCE_M,
    MAX_LEAD_DEG,
    MAX_N_P,
    MAX_NAME_CHARS,
    MAX_ORIGIN_ALT_M,
    MAX_P,
    MAX_RADIUS_M,
    MAX_SEED,
    MAX_SPEED_MPS,
    MAX_SYSTEM_ID,
    MAX_TIME_S,
    MAX_TURN_RATE_DPS,
    MIN_ALTITUDE_M,
    MIN_MERIDIAN_RADIUS_M,
    MIN_SPEED_MPS,
    default_altitude_m,
)
from sitl_bridge.scenario.records import (
    FaultSpec,
    FrozenMapping,
    Origin,
    PlannerConfig,
    Scenario,
    TargetSpec,
    VehicleSpec,
    area_radius_m,
)
from sitl_bridge.scenario.validation import load_scenario, parse_scenario

__all__ = [
    "ALTITUDE_STEP_M",
    "AREA_MARGIN_M",
    "DEFAULT_ALTITUDE_M",
    "DEFAULT_ALTITUDE_NOTE",
    "FORMULATIONS",
    "FRAME_S",
    "MAX_ALPHA",
    "MAX_ALTITUDE_M",
    "MAX_AREA_LAT_DEG",
    "MAX_DISTANCE_M",
    "MAX_LEAD_DEG",
    "MAX_NAME_CHARS",
    "MAX_N_P",
    "MAX_ORIGIN_ALT_M",
    "MAX_P",
    "MAX_RADIUS_M",
    "MAX_SEED",
    "MAX_SPEED_MPS",
    "MAX_SYSTEM_ID",
    "MAX_TIME_S",
    "MAX_TURN_RATE_DPS",
    "MIN_ALTITUDE_M",
    "MIN_MERIDIAN_RADIUS_M",
    "MIN_SPEED_MPS",
    "ROOT",
    "FaultSpec",
    "FrozenMapping",
    "Origin",
    "PlannerConfig",
    "Scenario",
    "ScenarioError",
    "TargetSpec",
    "VehicleSpec",
    "area_radius_m",
    "default_altitude_m",
    "describe",
    "load_scenario",
    "parse_scenario",
    "short_repr",
]
