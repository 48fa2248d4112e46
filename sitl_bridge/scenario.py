"""Scenario files: strict YAML loading and validation into typed, frozen records.

The file format is the scenario-file contract that docs/scenario.md documents. Loading is
strict, because a batch of hundreds of runs must not silently fly a typo:

* YAML is read with a loader derived from :class:`yaml.SafeLoader` that rejects every explicit
  tag (``!!python/object``, ``!!str``, ``!custom``, ...) and duplicate mapping keys;
* every level rejects unknown keys, checks types (a boolean is not a number, ids are integers),
  finiteness and ranges;
* every problem is a :class:`ScenarioError` whose text is ``"FILE: key.path: reason"``, the line
  the command line prints after ``error:``.

Units are in the names; headings are compass degrees (0 = north, clockwise), positions are metres
in the local frame (x east, y north) around :class:`Origin`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import yaml
from yaml.events import MappingStartEvent, ScalarEvent, SequenceStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode

from planners.model import BUILTIN_TYPES, VehicleType
from planners.records import ALLOCATION_POLICIES
from planners.records import StrategyConfig as PlannerConfig
from sitl_bridge.airframes import (
    AirframeError,
    configurations,
    find_identified_type,
    identified_vehicle_type,
    load_identified,
    load_identified_type,
)
from sitl_bridge.safety import MAX_SCENARIO_BYTES, read_text_bounded

__all__ = [
    "FORMULATIONS",
    "MAX_SYSTEM_ID",
    "FaultSpec",
    "FrozenMapping",
    "Origin",
    "PlannerConfig",
    "Scenario",
    "ScenarioError",
    "TargetSpec",
    "VehicleSpec",
    "area_radius_m",
    "load_scenario",
    "parse_scenario",
]

ROOT = "<root>"
MAX_SYSTEM_ID = 250  # vehicle ids are MAVLink system ids
FORMULATIONS = ("default", "paper")
DEFAULT_ALTITUDE_M = 1000.0
ALTITUDE_STEP_M = 150.0


# --------------------------------------------------------------------------- errors


MAX_ALPHA = 20.0  # 1/s
MAX_LEAD_DEG = 90.0
MAX_N_P = 20  # the paper formulation's problem grows as n_p * p
MAX_P = 50
MAX_NAME_CHARS = 100  # names output files (runs/<name>_seed<N>_<backend>.json within 255 bytes)
MAX_SEED = 2**32 - 1
MAX_DISTANCE_M = 500_000.0  # from the origin: the flat-earth frame's scale
MIN_ALTITUDE_M = 10.0
MAX_ALTITUDE_M = 20_000.0  # above what fixed-wing aircraft fly (an F-16's ceiling is 15 km)
MAX_ORIGIN_ALT_M = 9_000.0
MIN_SPEED_MPS = 1.0
# The encoding envelope (decided once, for every link): GLOBAL_POSITION_INT carries velocity
# as int16 cm/s (at most 327.67 m/s), GPS_RAW_INT's ground speed as uint16 cm/s; a type may
# fly at most MAX_SPEED_MPS, which leaves room for overshoot (the encoder saturates beyond).
MAX_SPEED_MPS = 300.0
# The scenario's area: a disc around the origin through its farthest vehicle or target, and
# AREA_MARGIN_M more for what flights do beyond (turns, loiter circles, overshoot). It must keep
# within MAX_AREA_LAT_DEG of the equator: nearer the poles the flat-earth frame's longitudes
# stretch without bound (at 90 degrees they divide by zero) and MAVLink's lat/lon overflow.
AREA_MARGIN_M = 200_000.0
MAX_AREA_LAT_DEG = 85.0
_MIN_MERIDIAN_RADIUS_M = 6_335_439.0  # WGS-84's, at the equator
MAX_TURN_RATE_DPS = 180.0
FRAME_S = 1.0 / 120.0  # one simulation frame (JSBSim steps at 120 Hz)
MAX_TIME_S = 86_400.0  # one day of simulated time
MAX_RADIUS_M = 100_000.0
DEFAULT_ALTITUDE_NOTE = (
    f" (the default: {DEFAULT_ALTITUDE_M:g} m plus {ALTITUDE_STEP_M:g} m per vehicle listed "
    "before it; give altitude_m)"
)


def area_radius_m(vehicles: Iterable[VehicleSpec], targets: Iterable[TargetSpec]) -> float:
    """Radius of the scenario's area around its origin: its farthest vehicle or target, and
    :data:`AREA_MARGIN_M` more."""
    far = max((math.hypot(p.x_m, p.y_m) for p in (*vehicles, *targets)), default=0.0)
    return far + AREA_MARGIN_M


def default_altitude_m(index: int) -> float:
    """The altitude of the vehicle listed at ``index`` when the file gives none."""
    return DEFAULT_ALTITUDE_M + ALTITUDE_STEP_M * index


_FIXED_WING = " (what a fixed-wing aircraft flies)"
_ENCODABLE = (" (what a fixed-wing aircraft flies, and MAVLink's GLOBAL_POSITION_INT velocity, "
              "int16 cm/s, can carry with room for overshoot)")  # fmt: skip
_WITHIN = f" (within {MAX_DISTANCE_M / 1000:g} km of the origin)"
_TARGET_IDS = f" (target ids share the 1..{MAX_SYSTEM_ID} range of MAVLink ids, as vehicle ids do)"
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; ``str()`` is ``"source: key_path: reason"``.

    ``key_path`` looks like ``vehicles[2].speed_mps``, or ``<root>`` for problems with the whole
    document (unreadable file, YAML syntax, not a mapping)."""

    def __init__(self, source: str, key_path: str, reason: str) -> None:
        super().__init__(f"{source}: {key_path}: {reason}")
        self.source = source
        self.key_path = key_path
        self.reason = reason

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across worker processes
        return (type(self), (self.source, self.key_path, self.reason))


# --------------------------------------------------------------------------- records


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
            raise ScenarioError(self.source, "seed", f"expected an integer, got {_describe(seed)}")
        if not 0 <= seed <= MAX_SEED:
            raise ScenarioError(
                self.source, "seed", f"must be 0..{MAX_SEED}, got {short_repr(seed)}"
            )
        return dataclasses.replace(self, seed=seed)


# --------------------------------------------------------------------------- strict YAML

_YAML_PREFIX = "tag:yaml.org,2002:"
_MERGE_TAG = _YAML_PREFIX + "merge"
_Path = tuple[str | int, ...]


def _format_path(path: _Path) -> str:
    if not path:
        return ROOT
    out = []
    for i, part in enumerate(path):
        if isinstance(part, int):
            out.append(f"[{part}]")
        else:
            out.append(part if i == 0 else f".{part}")
    return "".join(out)


def _where(mark: yaml.Mark | None) -> str:
    return "" if mark is None else f"line {mark.line + 1}, column {mark.column + 1}"


def _without_base_60() -> dict[Any, list[tuple[str, re.Pattern[str]]]]:
    """SafeLoader's implicit resolvers without YAML 1.1's base-60 numbers (``1:30`` is 90
    there): such a value stays a string, which the validation rejects as not a number."""
    out: dict[Any, list[tuple[str, re.Pattern[str]]]] = {}
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items():
        kept = []
        for tag, regexp in resolvers:
            if tag in (_YAML_PREFIX + "int", _YAML_PREFIX + "float"):
                lines = regexp.pattern.split("\n")
                pattern = "\n".join(ln for ln in lines if "(?::[0-5]?[0-9])+" not in ln)
                if lines[-1] != pattern.split("\n")[-1]:  # the last alternative closed the group
                    pattern += ")$"
                regexp = re.compile(pattern, regexp.flags)
            kept.append((tag, regexp))
        out[first] = kept
    return out


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects explicit tags and duplicate keys, reads no base-60 numbers, and
    remembers where each mapping node sits in the document so that errors can name its key
    path."""

    yaml_implicit_resolvers = _without_base_60()

    def __init__(self, stream: str, source: str) -> None:
        super().__init__(stream)
        self.source = source
        self._stack: list[_Path] = [()]
        self._node_paths: dict[int, _Path] = {}

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        here = self._stack[-1]
        if parent is None or index is None:  # the document root, or a mapping key
            path = here
        elif isinstance(index, int):  # a sequence item
            path = (*here, index)
        else:  # a mapping value; index is its key node
            key = index.value if isinstance(index, ScalarNode) else "?"
            path = (*here, key)
        event = self.peek_event()
        if (
            isinstance(event, ScalarEvent | SequenceStartEvent | MappingStartEvent)
            and event.tag is not None
        ):
            tag = event.tag
            if tag.startswith(_YAML_PREFIX):
                tag = "!!" + tag[len(_YAML_PREFIX) :]
            raise ScenarioError(
                self.source,
                _format_path(path),
                f"explicit YAML tag {tag!r} at {_where(event.start_mark)} is not allowed "
                "(scenario files use plain YAML values only)",
            )
        self._stack.append(path)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._stack.pop()
        self._node_paths.setdefault(id(node), path)
        return node

    def construct_mapping(self, node: Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, MappingNode):
            seen: dict[Any, yaml.Mark] = {}
            path = self._node_paths.get(id(node), ())
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable key; SafeLoader reports it
                    continue
                if first is not None:
                    raise ScenarioError(
                        self.source,
                        _format_path((*path, str(key))),
                        f"duplicate key {key!r} at {_where(key_node.start_mark)} "
                        f"(first at {_where(first)})",
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f\ufffe\uffff]")


def _load_yaml(text: str, source: str) -> Any:
    bad = _CONTROL.search(text)
    if bad is not None:  # the YAML reader would raise before any error handling
        line = text.count("\n", 0, bad.start()) + 1
        column = bad.start() - (text.rfind("\n", 0, bad.start()) + 1) + 1
        raise ScenarioError(
            source,
            ROOT,
            f"control character U+{ord(bad.group()):04X} at line {line}, column {column} "
            "(scenario files are plain text)",
        )
    loader = None
    try:
        loader = _StrictLoader(text, source)
        return loader.get_single_data()
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        reason = f"invalid YAML at {_where(mark)}: {exc.problem or exc.context}"
        if exc.context and exc.problem:
            reason += f" ({exc.context}"
            if exc.context_mark is not None:
                reason += f" at {_where(exc.context_mark)}"
            reason += ")"
        raise ScenarioError(source, ROOT, reason) from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError(source, ROOT, f"invalid YAML: {first}") from None
    except RecursionError:
        raise ScenarioError(source, ROOT, "invalid YAML: nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # e.g. an impossible date like 2024-02-30
        raise ScenarioError(source, ROOT, f"invalid YAML value: {exc}") from None
    finally:
        if loader is not None:
            loader.dispose()


# --------------------------------------------------------------------------- validation


def short_repr(value: Any, limit: int = 40) -> str:
    """``repr(value)``, shortened in the middle when long (an error line stays one short line;
    a 400-digit number is not echoed whole)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    digits = f", {len(text)} digits" if isinstance(value, int) else f", {len(text)} characters"
    return f"{text[: limit // 2]}...{text[-8:]} ({type(value).__name__}{digits})"


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {short_repr(value)}"
    if isinstance(value, int | float):
        return f"{type(value).__name__} {short_repr(value)}"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list | tuple):
        return "a list"
    return f"{type(value).__name__} {short_repr(value)}"


_MISSING = object()


class _Validator:
    """Turns the plain YAML data into records; raises the first problem found."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.identified: set[str] = set()

    def fail(self, path: _Path, reason: str) -> NoReturn:
        raise ScenarioError(self.source, _format_path(path), reason)

    # ---------------------------------------------------------------- generic checks

    def mapping(
        self,
        value: Any,
        path: _Path,
        allowed: tuple[str, ...],
        required: tuple[str, ...] = (),
        what: str = "a mapping",
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(path, f"expected {what}, got {_describe(value)}")
        for key in value:
            if not isinstance(key, str):
                self.fail((*path, str(key)), f"keys must be strings, got {_describe(key)}")
            if key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
                reason = f"unknown key {key!r}"
                reason += f"; did you mean {hint[0]!r}?" if hint else ""
                reason += f" (allowed: {', '.join(allowed)})"
                self.fail((*path, key), reason)
        for key in required:
            if key not in value:
                self.fail((*path, key), "required key is missing")
        return value

    def sequence(self, value: Any, path: _Path, what: str) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(path, f"expected a list of {what}, got {_describe(value)}")
        return value

    def number(
        self,
        m: Mapping[str, Any],
        key: str,
        path: _Path,
        default: Any = _MISSING,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        why: str = "",
    ) -> float:
        p = (*path, key)
        value = m.get(key, default)
        if value is _MISSING:
            self.fail(p, "required key is missing")
        if isinstance(value, bool) or not isinstance(value, int | float):
            hint = ""
            if isinstance(value, str):
                try:
                    float(value)
                    hint = (
                        " (write numbers unquoted; in YAML an exponent needs a dot: 1.0e3, not 1e3)"
                    )
                except ValueError:
                    pass
            self.fail(p, f"expected a number, got {_describe(value)}{hint}")
        try:
            x = float(value)
        except OverflowError:
            self.fail(p, f"number too large: {short_repr(value)}")
        if not math.isfinite(x):
            self.fail(p, f"must be a finite number, got {short_repr(value)}")
        if gt is not None and not x > gt:
            self.fail(p, f"must be > {gt:g}{why}, got {short_repr(value)}")
        if ge is not None and not x >= ge:
            self.fail(p, f"must be >= {ge:g}{why}, got {short_repr(value)}")
        if le is not None and not x <= le:
            self.fail(p, f"must be <= {le:g}{why}, got {short_repr(value)}")
        return x

    def integer(
        self,
        m: Mapping[str, Any],
        key: str,
        path: _Path,
        default: Any = _MISSING,
        *,
        ge: int | None = None,
        le: int | None = None,
        why: str = "",
    ) -> int:
        p = (*path, key)
        value = m.get(key, default)
        if value is _MISSING:
            self.fail(p, "required key is missing")
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(p, f"expected an integer, got {_describe(value)}")
        if ge is not None and value < ge:
            self.fail(p, f"must be >= {ge}{why}, got {short_repr(value)}")
        if le is not None and value > le:
            self.fail(p, f"must be <= {le}{why}, got {short_repr(value)}")
        return value

    def string(self, m: Mapping[str, Any], key: str, path: _Path, default: Any = _MISSING) -> str:
        p = (*path, key)
        value = m.get(key, default)
        if value is _MISSING:
            self.fail(p, "required key is missing")
        if not isinstance(value, str):
            self.fail(p, f"expected a string, got {_describe(value)}")
        if not value.strip():
            self.fail(p, "must be a non-empty string")
        return value

    # ---------------------------------------------------------------- sections

    def scenario(self, doc: Any) -> Scenario:
        if doc is None:
            self.fail((), "the document is empty; expected a mapping with a scenario")
        root = self.mapping(
            doc,
            (),
            (
                "name",
                "seed",
                "origin",
                "vehicle_types",
                "vehicles",
                "targets",
                "planner",
                "faults",
            ),
            required=("name", "vehicles", "targets"),
            what="a mapping at the top of the document",
        )
        name = self.string(root, "name", ())
        if not _SAFE_NAME.fullmatch(name):
            self.fail(("name",), f"use letters, digits, '.', '_' or '-' (it names output files), "
                      f"got {short_repr(name)}")  # fmt: skip
        if len(name) > MAX_NAME_CHARS:
            self.fail(("name",), f"at most {MAX_NAME_CHARS} characters (it names output files), "
                      f"got {len(name)}")  # fmt: skip
        seed = self.integer(root, "seed", (), 0, ge=0, le=MAX_SEED)
        origin = self.origin(root.get("origin"))
        types = self.vehicle_types(root.get("vehicle_types"))
        vehicles = self.vehicles(root.get("vehicles"), types)
        targets = self.targets(root.get("targets"), len(vehicles))
        planner = self.planner(root.get("planner"))
        faults = self.faults(root.get("faults"), vehicles)
        self.area(origin, vehicles, targets)
        return Scenario(
            name=name,
            seed=seed,
            origin=origin,
            vehicle_types=types,
            vehicles=vehicles,
            targets=targets,
            planner=planner,
            faults=faults,
            source=self.source,
            identified_types=frozenset(self.identified),
        )

    def area(self, origin: Origin, vehicles: Iterable[VehicleSpec],
             targets: Iterable[TargetSpec]) -> None:  # fmt: skip
        """The scenario's area keeps clear of the poles (:data:`MAX_AREA_LAT_DEG`)."""
        radius_m = area_radius_m(vehicles, targets)
        reach_deg = math.degrees(radius_m / _MIN_MERIDIAN_RADIUS_M)  # at most this far
        if abs(origin.lat_deg) + reach_deg > MAX_AREA_LAT_DEG:
            self.fail(
                ("origin", "lat_deg"),
                f"{origin.lat_deg:g} puts the scenario's area ({radius_m / 1000:.0f} km around "
                f"the origin: its farthest vehicle or target and {AREA_MARGIN_M / 1000:g} km "
                f"more) beyond latitude {MAX_AREA_LAT_DEG:g}; nearer the poles longitudes "
                f"cannot be flown or encoded: keep |lat_deg| <= "
                f"{max(MAX_AREA_LAT_DEG - reach_deg, 0.0):.2f} for this scenario",
            )

    def origin(self, value: Any) -> Origin:
        path: _Path = ("origin",)
        if value is None:
            return Origin()
        m = self.mapping(value, path, ("lat_deg", "lon_deg", "alt_m"), ("lat_deg", "lon_deg"))
        return Origin(
            lat_deg=self.number(m, "lat_deg", path, ge=-90.0, le=90.0),
            lon_deg=self.number(m, "lon_deg", path, ge=-180.0, le=180.0),
            alt_m=self.number(m, "alt_m", path, 0.0, ge=-500.0, le=MAX_ORIGIN_ALT_M),
        )

    def vehicle_types(self, value: Any) -> FrozenMapping:
        path: _Path = ("vehicle_types",)
        types: dict[str, VehicleType] = dict(BUILTIN_TYPES)
        if value is None:
            return FrozenMapping(types)
        if not isinstance(value, Mapping):
            self.fail(path, f"expected a mapping of type names to types, got {_describe(value)}")
        keys = ("alpha_theta", "alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps")
        for name, entry in value.items():
            if not isinstance(name, str) or not name.strip():
                self.fail((*path, str(name)), "a type name must be a non-empty string")
            p = (*path, name)
            if isinstance(entry, Mapping) and set(entry) == {"airframe"}:
                # only an airframe: the model (1) identified for it, on every backend
                airframe = self.airframe(entry, p)
                vt = identified_vehicle_type(airframe, name)
                if vt.turn_rate_max_dps / vt.alpha_theta >= MAX_LEAD_DEG or not (
                    vt.alpha_theta <= MAX_ALPHA and vt.alpha_v <= MAX_ALPHA
                ):
                    self.fail(
                        (*p, "airframe"),
                        f"aircraft/{airframe}.yaml: its model (1) is one the planners cannot fly "
                        f"(turn_rate_max_dps / alpha_theta must be below {MAX_LEAD_DEG:g} deg, "
                        f"lags at most {MAX_ALPHA:g} 1/s)",
                    )
                types[name] = vt
                self.identified.add(name)
                continue
            self.identified.discard(name)
            if isinstance(entry, Mapping) and "identified" in entry:
                # a type identified over MAVLink (sitl-bridge identify --connect): its file
                m = self.mapping(entry, p, ("identified",), ("identified",))
                types[name] = self.identified_type(name, m["identified"], (*p, "identified"))
                continue
            m = self.mapping(entry, p, (*keys, "airframe", "identified"), keys)
            types[name] = self.explicit_type(name, m, p)
        return FrozenMapping(types)

    def identified_type(self, name: str, value: Any, p: _Path) -> VehicleType:
        """The type in the vehicle-type file ``value`` (relative to the scenario file, else in
        the user's types folder), checked as a type written out in the scenario is."""
        if not isinstance(value, str) or not value.strip():
            self.fail(p, f"expected the path of a vehicle-type file, got {_describe(value)}")
        source_dir = Path(self.source).parent if self.source else Path(".")
        found, places = find_identified_type(value, source_dir)
        if found is None:
            looked = ", ".join(map(str, places))
            self.fail(p, f"no file {value!r} (looked for {looked}); make one with: "
                      "sitl-bridge identify --connect URL --sysid N --out FILE")  # fmt: skip
        try:
            data = load_identified_type(found)
        except AirframeError as exc:
            self.fail(p, str(exc))
        try:
            return _Validator(str(found)).explicit_type(name, data, ())
        except ScenarioError as exc:
            self.fail(p, f"{found}: {exc.key_path}: {exc.reason}")

    def explicit_type(self, name: str, m: Mapping[str, Any], p: _Path) -> VehicleType:
        """A vehicle type whose model (1) parameters are written out in ``m``."""
        # Lags faster than 0.05 s are not modelled: the kinematic backend steps at 25 ms.
        alpha_theta = self.number(m, "alpha_theta", p, gt=0.0, le=MAX_ALPHA)
        alpha_v = self.number(m, "alpha_v", p, gt=0.0, le=MAX_ALPHA)
        v_min = self.number(m, "v_min_mps", p, gt=0.0, le=MAX_SPEED_MPS, why=_ENCODABLE)
        if v_min < MIN_SPEED_MPS:
            self.fail((*p, "v_min_mps"), f"must be >= {MIN_SPEED_MPS:g}{_FIXED_WING}, "
                      f"got {short_repr(v_min)}")  # fmt: skip
        v_max = self.number(m, "v_max_mps", p, gt=0.0, le=MAX_SPEED_MPS, why=_ENCODABLE)
        if not v_max > v_min:
            self.fail((*p, "v_max_mps"), f"must be > v_min_mps ({v_min:g}), got {v_max:g}")
        turn_rate = self.number(
            m, "turn_rate_max_dps", p, gt=0.0, le=MAX_TURN_RATE_DPS, why=_FIXED_WING
        )
        # theta_bar leads theta by rate / alpha_theta: past 90 deg a heading command would
        # wrap round the compass and turn the vehicle the wrong way.
        if turn_rate / alpha_theta >= MAX_LEAD_DEG:
            self.fail(
                (*p, "turn_rate_max_dps"),
                f"turn_rate_max_dps / alpha_theta must be below {MAX_LEAD_DEG:g} deg "
                f"(the heading command's lead), got {turn_rate / alpha_theta:g}",
            )
        airframe = self.airframe(m, p)
        return VehicleType(name, alpha_theta, alpha_v, v_min, v_max, turn_rate, airframe)

    def airframe(self, m: Mapping[str, Any], p: _Path) -> str:
        """An identified airframe configuration (``aircraft/<name>.yaml``), default ``f16``."""
        airframe = self.string(m, "airframe", p, "f16")
        known = configurations()
        if airframe not in known:
            self.fail(
                (*p, "airframe"),
                f"no identified airframe {airframe!r} (aircraft/{airframe}.yaml); "
                f"known: {', '.join(known) or 'none'}",
            )
        try:
            load_identified(airframe)
        except AirframeError as exc:
            self.fail((*p, "airframe"), str(exc))
        return airframe

    def position(self, m: Mapping[str, Any], p: _Path) -> tuple[float, float]:
        """``x_m`` and ``y_m``, within :data:`MAX_DISTANCE_M` of the origin."""
        x_m = self.number(m, "x_m", p, ge=-MAX_DISTANCE_M, le=MAX_DISTANCE_M, why=_WITHIN)
        y_m = self.number(m, "y_m", p, ge=-MAX_DISTANCE_M, le=MAX_DISTANCE_M, why=_WITHIN)
        if math.hypot(x_m, y_m) > MAX_DISTANCE_M:
            self.fail((*p, "x_m"), f"({x_m:g}, {y_m:g}) is {math.hypot(x_m, y_m) / 1000:.0f} km "
                      f"from the origin; positions are within {MAX_DISTANCE_M / 1000:g} km of it "
                      "(the local frame's scale)")  # fmt: skip
        return x_m, y_m

    def vehicles(self, value: Any, types: Mapping[str, VehicleType]) -> tuple[VehicleSpec, ...]:
        path: _Path = ("vehicles",)
        items = self.sequence(value, path, "vehicles")
        if not items:
            self.fail(path, "at least one vehicle is required")
        allowed = (
            "id",
            "type",
            "x_m",
            "y_m",
            "heading_deg",
            "speed_mps",
            "altitude_m",
            "fault_probability",
        )
        required = ("id", "type", "x_m", "y_m", "heading_deg", "speed_mps")
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.mapping(item, p, allowed, required)
            vid = self.integer(m, "id", p, ge=1, le=MAX_SYSTEM_ID)
            if vid in first_index:
                self.fail(
                    (*p, "id"),
                    f"duplicate vehicle id {vid} (also vehicles[{first_index[vid]}]); "
                    "ids are MAVLink system ids and must be unique",
                )
            first_index[vid] = i
            type_name = self.string(m, "type", p)
            if type_name not in types:
                self.fail(
                    (*p, "type"),
                    f"unknown vehicle type {type_name!r} (known: {', '.join(types)})",
                )
            vtype = types[type_name]
            x_m, y_m = self.position(m, p)
            heading = self.number(m, "heading_deg", p) % 360.0
            if heading >= 360.0:  # a tiny negative heading rounds up to 360
                heading = 0.0
            speed = self.number(m, "speed_mps", p, gt=0.0)
            if not vtype.v_min_mps <= speed <= vtype.v_max_mps:
                self.fail(
                    (*p, "speed_mps"),
                    f"{speed:g} m/s is outside the speed range of type {type_name!r} "
                    f"([{vtype.v_min_mps:g}, {vtype.v_max_mps:g}] m/s)",
                )
            altitude = self.number(m, "altitude_m", p, default_altitude_m(i), gt=0.0)
            if not MIN_ALTITUDE_M <= altitude <= MAX_ALTITUDE_M:
                self.fail((*p, "altitude_m"), f"must be {MIN_ALTITUDE_M:g}..{MAX_ALTITUDE_M:g} m"
                          f"{_FIXED_WING}, got {short_repr(altitude)}"
                          + ("" if "altitude_m" in m else DEFAULT_ALTITUDE_NOTE))  # fmt: skip
            fault_p = self.number(m, "fault_probability", p, 0.0, ge=0.0, le=1.0)
            specs.append(VehicleSpec(vid, type_name, x_m, y_m, heading, speed, altitude, fault_p))
        return tuple(specs)

    def targets(self, value: Any, n_vehicles: int) -> tuple[TargetSpec, ...]:
        path: _Path = ("targets",)
        items = self.sequence(value, path, "targets")
        if not items:
            self.fail(path, "at least one target is required")
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.mapping(item, p, ("id", "x_m", "y_m", "required"), ("id", "x_m", "y_m"))
            tid = self.integer(m, "id", p, ge=1, le=MAX_SYSTEM_ID, why=_TARGET_IDS)
            if tid in first_index:
                self.fail(
                    (*p, "id"), f"duplicate target id {tid} (also targets[{first_index[tid]}])"
                )
            first_index[tid] = i
            x_m, y_m = self.position(m, p)
            # A target needing more vehicles than the scenario has is valid input: the run
            # lists it among the unengaged targets, with the reason.
            required = self.integer(m, "required", p, 1, ge=1)
            specs.append(TargetSpec(tid, x_m, y_m, required))
        return tuple(specs)

    def planner(self, value: Any) -> PlannerConfig:
        path: _Path = ("planner",)
        d = PlannerConfig()
        if value is None:
            return d
        positive = (
            "loiter_radius_m",
            "capture_radius_m",
            "simultaneity_tolerance_s",
            "replan_period_s",
            "max_time_s",
            "control_period_s",
        )
        m = self.mapping(value, path, ("formulation", "allocation", "n_p", "p", *positive))
        formulation = self.string(m, "formulation", path, d.formulation)
        if formulation not in FORMULATIONS:
            self.fail(
                (*path, "formulation"),
                f"must be one of {', '.join(FORMULATIONS)}, got {formulation!r}",
            )
        allocation = self.string(m, "allocation", path, d.allocation)
        if allocation not in ALLOCATION_POLICIES:
            hint = difflib.get_close_matches(allocation, ALLOCATION_POLICIES, n=1, cutoff=0.5)
            self.fail(
                (*path, "allocation"),
                f"unknown allocation policy {allocation!r}"
                + (f"; did you mean {hint[0]!r}?" if hint else "")
                + f" (allowed: {', '.join(ALLOCATION_POLICIES)})",
            )
        n_p = self.integer(m, "n_p", path, d.n_p, ge=1, le=MAX_N_P)
        p = self.integer(m, "p", path, d.p, ge=1, le=MAX_P)
        floats = {k: self.number(m, k, path, getattr(d, k), gt=0.0) for k in positive}
        for key in ("control_period_s", "replan_period_s"):
            if floats[key] < FRAME_S * (1 - 1e-6):
                self.fail((*path, key), f"must be at least one simulation frame (1/120 s = "
                          f"{FRAME_S:.6g} s), got {short_repr(floats[key])}")  # fmt: skip
        limits = {"max_time_s": (MAX_TIME_S, " (one day)"), "loiter_radius_m": (MAX_RADIUS_M, ""),
                  "capture_radius_m": (MAX_RADIUS_M, ""),
                  "simultaneity_tolerance_s": (MAX_TIME_S, " (one day)")}  # fmt: skip
        for key, (limit, note) in limits.items():
            if floats[key] > limit:
                self.fail(
                    (*path, key), f"must be <= {limit:g}{note}, got {short_repr(floats[key])}"
                )
        if floats["control_period_s"] > floats["replan_period_s"]:
            self.fail(
                (*path, "control_period_s"),
                f"must be <= replan_period_s ({floats['replan_period_s']:g}), "
                f"got {floats['control_period_s']:g}",
            )
        return PlannerConfig(formulation=formulation, allocation=allocation, n_p=n_p, p=p, **floats)

    def faults(self, value: Any, vehicles: tuple[VehicleSpec, ...]) -> tuple[FaultSpec, ...]:
        path: _Path = ("faults",)
        items = self.sequence(value, path, "faults")
        ids = [v.id for v in vehicles]
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.mapping(item, p, ("vehicle", "time_s"), ("vehicle", "time_s"))
            vid = self.integer(m, "vehicle", p)
            if vid not in ids:
                self.fail(
                    (*p, "vehicle"),
                    f"no vehicle with id {vid} (vehicle ids: {', '.join(map(str, ids))})",
                )
            if vid in first_index:
                self.fail(
                    (*p, "vehicle"),
                    f"vehicle {vid} already has a fault (faults[{first_index[vid]}])",
                )
            first_index[vid] = i
            time_s = self.number(m, "time_s", p, ge=0.0, le=MAX_TIME_S)
            specs.append(FaultSpec(vid, time_s))
        return tuple(specs)


# --------------------------------------------------------------------------- public API


def parse_scenario(text: str, source: str) -> Scenario:
    """Parse and validate scenario YAML ``text``; ``source`` names it in errors."""
    return _Validator(source).scenario(_load_yaml(text, source))


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read, parse and validate the scenario file at ``path``."""
    source = os.fspath(path)
    try:
        text = read_text_bounded(source, MAX_SCENARIO_BYTES)
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, ROOT, f"cannot read file: not UTF-8 text ({exc})") from None
    except OSError as exc:
        raise ScenarioError(source, ROOT, f"cannot read file: {exc.strerror or exc}") from None
    return parse_scenario(text, source)
