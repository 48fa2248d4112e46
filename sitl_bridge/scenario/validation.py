"""Validation of scenario files."""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NoReturn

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
from sitl_bridge.inputs import MAX_SCENARIO_BYTES, read_text_bounded
from sitl_bridge.scenario.errors import (
    ROOT,
    KeyPath,
    ScenarioError,
    describe,
    format_path,
    short_repr,
)
from sitl_bridge.scenario.limits import (
    AREA_MARGIN_M,
    DEFAULT_ALTITUDE_NOTE,
    FORMULATIONS,
    FRAME_S,
    MAX_ALPHA,
    MAX_ALTITUDE_M,
    MAX_AREA_LAT_DEG,
    MAX_DISTANCE_M,
    MAX_LEAD_DEG,
    MAX_NAME_CHARS,
    MIN_ALTITUDE_M,
    MIN_MERIDIAN_RADIUS_M,
    MIN_SPEED_MPS,
    default_altitude_m,
)
from sitl_bridge.scenario.records import (
    FaultSpec,
    FrozenMapping,
    Origin,
    Scenario,
    TargetSpec,
    VehicleSpec,
    area_radius_m,
)
from sitl_bridge.scenario.schema import FIXED_WING, NO_DEFAULT, allowed, required
from sitl_bridge.scenario.schema import key as schema_key
from sitl_bridge.scenario.strict_yaml import load_yaml

_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


_MISSING = object()


class Validator:
    """Turns the plain YAML data into records; raises the first problem found."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.identified: set[str] = set()

    def fail(self, path: KeyPath, reason: str) -> NoReturn:
        raise ScenarioError(self.source, format_path(path), reason)

    # ---------------------------------------------------------------- generic checks

    def mapping(
        self,
        value: Any,
        path: KeyPath,
        allowed: tuple[str, ...],
        required: tuple[str, ...] = (),
        what: str = "a mapping",
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(path, f"expected {what}, got {describe(value)}")
        for key in value:
            if not isinstance(key, str):
                self.fail((*path, str(key)), f"keys must be strings, got {describe(key)}")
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

    def sequence(self, value: Any, path: KeyPath, what: str) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(path, f"expected a list of {what}, got {describe(value)}")
        return value

    def number(
        self,
        m: Mapping[str, Any],
        key: str,
        path: KeyPath,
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
            self.fail(p, f"expected a number, got {describe(value)}{hint}")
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
        path: KeyPath,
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
            self.fail(p, f"expected an integer, got {describe(value)}")
        if ge is not None and value < ge:
            self.fail(p, f"must be >= {ge}{why}, got {short_repr(value)}")
        if le is not None and value > le:
            self.fail(p, f"must be <= {le}{why}, got {short_repr(value)}")
        return value

    def string(self, m: Mapping[str, Any], key: str, path: KeyPath, default: Any = _MISSING) -> str:
        p = (*path, key)
        value = m.get(key, default)
        if value is _MISSING:
            self.fail(p, "required key is missing")
        if not isinstance(value, str):
            self.fail(p, f"expected a string, got {describe(value)}")
        if not value.strip():
            self.fail(p, "must be a non-empty string")
        return value

    def keys(
        self, value: Any, path: KeyPath, section: str, what: str = "a mapping"
    ) -> Mapping[str, Any]:
        """``value`` as a mapping of the keys :mod:`~sitl_bridge.scenario.schema` allows and
        requires in ``section``."""
        return self.mapping(value, path, allowed(section), required(section), what)

    def read(self, m: Mapping[str, Any], section: str, name: str, path: KeyPath,
             default: Any = _MISSING) -> Any:  # fmt: skip
        """The value of key ``name`` of ``section`` (a number, integer or string), read with
        the schema's default (unless ``default`` is given) and bounds."""
        k = schema_key(section, name)
        if default is _MISSING and not k.required and k.default is not NO_DEFAULT:
            default = k.default
        if k.kind == "number":
            return self.number(m, name, path, default, **k.bounds)
        if k.kind == "integer":
            return self.integer(m, name, path, default, **k.bounds)
        return self.string(m, name, path, default)

    # ---------------------------------------------------------------- sections

    def scenario(self, doc: Any) -> Scenario:
        if doc is None:
            self.fail((), "the document is empty; expected a mapping with a scenario")
        root = self.keys(doc, (), "root", what="a mapping at the top of the document")
        name = self.read(root, "root", "name", ())
        if not _SAFE_NAME.fullmatch(name):
            self.fail(("name",), f"use letters, digits, '.', '_' or '-' (it names output files), "
                      f"got {short_repr(name)}")  # fmt: skip
        if len(name) > MAX_NAME_CHARS:
            self.fail(("name",), f"at most {MAX_NAME_CHARS} characters (it names output files), "
                      f"got {len(name)}")  # fmt: skip
        seed = self.read(root, "root", "seed", ())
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
        reach_deg = math.degrees(radius_m / MIN_MERIDIAN_RADIUS_M)  # at most this far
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
        path: KeyPath = ("origin",)
        if value is None:
            return Origin()
        m = self.keys(value, path, "origin")
        return Origin(**{k: self.read(m, "origin", k, path) for k in allowed("origin")})

    def vehicle_types(self, value: Any) -> FrozenMapping:
        path: KeyPath = ("vehicle_types",)
        types: dict[str, VehicleType] = dict(BUILTIN_TYPES)
        if value is None:
            return FrozenMapping(types)
        if not isinstance(value, Mapping):
            self.fail(path, f"expected a mapping of type names to types, got {describe(value)}")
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
                m = self.mapping(entry, p, ("identified",), ("identified",))  # alone
                types[name] = self.identified_type(name, m["identified"], (*p, "identified"))
                continue
            m = self.keys(entry, p, "vehicle_type")
            types[name] = self.explicit_type(name, m, p)
        return FrozenMapping(types)

    def identified_type(self, name: str, value: Any, p: KeyPath) -> VehicleType:
        """The type in the vehicle-type file ``value`` (relative to the scenario file, else in
        the user's types folder), checked as a type written out in the scenario is."""
        if not isinstance(value, str) or not value.strip():
            self.fail(p, f"expected the path of a vehicle-type file, got {describe(value)}")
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
            return Validator(str(found)).explicit_type(name, data, ())
        except ScenarioError as exc:
            self.fail(p, f"{found}: {exc.key_path}: {exc.reason}")

    def explicit_type(self, name: str, m: Mapping[str, Any], p: KeyPath) -> VehicleType:
        """A vehicle type whose model (1) parameters are written out in ``m``."""
        # Lags faster than 0.05 s are not modelled: the kinematic backend steps at 25 ms.
        alpha_theta = self.read(m, "vehicle_type", "alpha_theta", p)
        alpha_v = self.read(m, "vehicle_type", "alpha_v", p)
        v_min = self.read(m, "vehicle_type", "v_min_mps", p)
        if v_min < MIN_SPEED_MPS:
            self.fail((*p, "v_min_mps"), f"must be >= {MIN_SPEED_MPS:g}{FIXED_WING}, "
                      f"got {short_repr(v_min)}")  # fmt: skip
        v_max = self.read(m, "vehicle_type", "v_max_mps", p)
        if not v_max > v_min:
            self.fail((*p, "v_max_mps"), f"must be > v_min_mps ({v_min:g}), got {v_max:g}")
        turn_rate = self.read(m, "vehicle_type", "turn_rate_max_dps", p)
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

    def airframe(self, m: Mapping[str, Any], p: KeyPath) -> str:
        """An identified airframe configuration (``aircraft/<name>.yaml``), default ``f16``."""
        airframe = self.read(m, "vehicle_type", "airframe", p)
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

    def position(self, m: Mapping[str, Any], p: KeyPath, section: str) -> tuple[float, float]:
        """``x_m`` and ``y_m``, within :data:`MAX_DISTANCE_M` of the origin."""
        x_m = self.read(m, section, "x_m", p)
        y_m = self.read(m, section, "y_m", p)
        if math.hypot(x_m, y_m) > MAX_DISTANCE_M:
            self.fail((*p, "x_m"), f"({x_m:g}, {y_m:g}) is {math.hypot(x_m, y_m) / 1000:.0f} km "
                      f"from the origin; positions are within {MAX_DISTANCE_M / 1000:g} km of it "
                      "(the local frame's scale)")  # fmt: skip
        return x_m, y_m

    def vehicles(self, value: Any, types: Mapping[str, VehicleType]) -> tuple[VehicleSpec, ...]:
        path: KeyPath = ("vehicles",)
        items = self.sequence(value, path, "vehicles")
        if not items:
            self.fail(path, "at least one vehicle is required")
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.keys(item, p, "vehicle")
            vid = self.read(m, "vehicle", "id", p)
            if vid in first_index:
                self.fail(
                    (*p, "id"),
                    f"duplicate vehicle id {vid} (also vehicles[{first_index[vid]}]); "
                    "ids are MAVLink system ids and must be unique",
                )
            first_index[vid] = i
            type_name = self.read(m, "vehicle", "type", p)
            if type_name not in types:
                self.fail(
                    (*p, "type"),
                    f"unknown vehicle type {type_name!r} (known: {', '.join(types)})",
                )
            vtype = types[type_name]
            x_m, y_m = self.position(m, p, "vehicle")
            heading = self.read(m, "vehicle", "heading_deg", p) % 360.0
            if heading >= 360.0:  # a tiny negative heading rounds up to 360
                heading = 0.0
            speed = self.read(m, "vehicle", "speed_mps", p)
            if not vtype.v_min_mps <= speed <= vtype.v_max_mps:
                self.fail(
                    (*p, "speed_mps"),
                    f"{speed:g} m/s is outside the speed range of type {type_name!r} "
                    f"([{vtype.v_min_mps:g}, {vtype.v_max_mps:g}] m/s)",
                )
            altitude = self.read(m, "vehicle", "altitude_m", p, default_altitude_m(i))
            if not MIN_ALTITUDE_M <= altitude <= MAX_ALTITUDE_M:
                self.fail((*p, "altitude_m"), f"must be {MIN_ALTITUDE_M:g}..{MAX_ALTITUDE_M:g} m"
                          f"{FIXED_WING}, got {short_repr(altitude)}"
                          + ("" if "altitude_m" in m else DEFAULT_ALTITUDE_NOTE))  # fmt: skip
            fault_p = self.read(m, "vehicle", "fault_probability", p)
            specs.append(VehicleSpec(vid, type_name, x_m, y_m, heading, speed, altitude, fault_p))
        return tuple(specs)

    def targets(self, value: Any, n_vehicles: int) -> tuple[TargetSpec, ...]:
        path: KeyPath = ("targets",)
        items = self.sequence(value, path, "targets")
        if not items:
            self.fail(path, "at least one target is required")
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.keys(item, p, "target")
            tid = self.read(m, "target", "id", p)
            if tid in first_index:
                self.fail(
                    (*p, "id"), f"duplicate target id {tid} (also targets[{first_index[tid]}])"
                )
            first_index[tid] = i
            x_m, y_m = self.position(m, p, "target")
            # A target needing more vehicles than the scenario has is valid input: the run
            # lists it among the unengaged targets, with the reason.
            needed = self.read(m, "target", "required", p)
            specs.append(TargetSpec(tid, x_m, y_m, needed))
        return tuple(specs)

    def planner(self, value: Any) -> PlannerConfig:
        path: KeyPath = ("planner",)
        if value is None:
            return PlannerConfig()
        m = self.keys(value, path, "planner")
        formulation = self.read(m, "planner", "formulation", path)
        if formulation not in FORMULATIONS:
            self.fail(
                (*path, "formulation"),
                f"must be one of {', '.join(FORMULATIONS)}, got {formulation!r}",
            )
        allocation = self.read(m, "planner", "allocation", path)
        if allocation not in ALLOCATION_POLICIES:
            hint = difflib.get_close_matches(allocation, ALLOCATION_POLICIES, n=1, cutoff=0.5)
            self.fail(
                (*path, "allocation"),
                f"unknown allocation policy {allocation!r}"
                + (f"; did you mean {hint[0]!r}?" if hint else "")
                + f" (allowed: {', '.join(ALLOCATION_POLICIES)})",
            )
        n_p = self.read(m, "planner", "n_p", path)
        p = self.read(m, "planner", "p", path)
        positive = [k for k in allowed("planner") if schema_key("planner", k).kind == "number"]
        # every one positive first, then at least a frame, then the upper bounds
        floats = {
            k: self.number(m, k, path, schema_key("planner", k).default, gt=0.0) for k in positive
        }
        for name in ("control_period_s", "replan_period_s"):
            if floats[name] < FRAME_S * (1 - 1e-6):
                self.fail((*path, name), f"must be at least one simulation frame (1/120 s = "
                          f"{FRAME_S:.6g} s), got {short_repr(floats[name])}")  # fmt: skip
        for name in ("max_time_s", "loiter_radius_m", "capture_radius_m",
                     "simultaneity_tolerance_s"):  # fmt: skip
            limit = schema_key("planner", name).le
            if limit is not None and floats[name] > limit:
                self.fail((*path, name), f"must be <= {limit:g}{schema_key('planner', name).why}, "
                          f"got {short_repr(floats[name])}")  # fmt: skip
        if floats["control_period_s"] > floats["replan_period_s"]:
            self.fail(
                (*path, "control_period_s"),
                f"must be <= replan_period_s ({floats['replan_period_s']:g}), "
                f"got {floats['control_period_s']:g}",
            )
        return PlannerConfig(formulation=formulation, allocation=allocation, n_p=n_p, p=p, **floats)

    def faults(self, value: Any, vehicles: tuple[VehicleSpec, ...]) -> tuple[FaultSpec, ...]:
        path: KeyPath = ("faults",)
        items = self.sequence(value, path, "faults")
        ids = [v.id for v in vehicles]
        first_index: dict[int, int] = {}
        specs = []
        for i, item in enumerate(items):
            p = (*path, i)
            m = self.keys(item, p, "fault")
            vid = self.read(m, "fault", "vehicle", p)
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
            time_s = self.read(m, "fault", "time_s", p)
            specs.append(FaultSpec(vid, time_s))
        return tuple(specs)


def parse_scenario(text: str, source: str) -> Scenario:
    """Parse and validate scenario YAML ``text``; ``source`` names it in errors."""
    return Validator(source).scenario(load_yaml(text, source))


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
