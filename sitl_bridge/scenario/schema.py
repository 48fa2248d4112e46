"""Every key of every section of a scenario file, written once.

The table :data:`SECTIONS` is what the validation allows and requires (and how it reads each
plain number, integer and string: its default and bounds), what the reference table of
docs/scenario.md says, and what docs/scenario.schema.json (a JSON Schema for editors) is made of.
``python -m sitl_bridge.scenario --write`` rewrites both documents from it; a test keeps
them equal. Checks that involve more than one key (a type's ``v_max_mps`` above its
``v_min_mps``, unique ids, the area's latitude, ...) are the validation's own; where the JSON
Schema can say one of them, ``extra`` carries it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planners.records import ALLOCATION_POLICIES
from planners.records import StrategyConfig as PlannerConfig
from sitl_bridge.scenario.limits import (
    ALTITUDE_STEP_M,
    DEFAULT_ALTITUDE_M,
    FORMULATIONS,
    FRAME_S,
    MAX_ALPHA,
    MAX_ALTITUDE_M,
    MAX_DISTANCE_M,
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
    MIN_SPEED_MPS,
)

__all__ = [
    "SECTIONS",
    "Key",
    "allowed",
    "documents",
    "json_schema",
    "key",
    "reference_table",
    "required",
]

NO_DEFAULT = object()  # required, or a default the validation works out (altitude_m)

FIXED_WING = " (what a fixed-wing aircraft flies)"
ENCODABLE = (" (what a fixed-wing aircraft flies, and MAVLink's GLOBAL_POSITION_INT velocity, "
             "int16 cm/s, can carry with room for overshoot)")  # fmt: skip
WITHIN = f" (within {MAX_DISTANCE_M / 1000:g} km of the origin)"
TARGET_IDS = f" (target ids share the 1..{MAX_SYSTEM_ID} range of MAVLink ids, as vehicle ids do)"
ONE_DAY = " (one day)"


@dataclass(frozen=True)
class Key:
    """One key of a section: its kind (``number``, ``integer``, ``string``, ``mapping``,
    ``list``), whether it is required, its default, its bounds (``gt``, ``ge``, ``le``, with
    ``why`` appended to a bound's message), the values a string may take, its unit and what it
    means (docs). ``extra``: JSON Schema words for checks the validation makes in code."""

    name: str
    kind: str
    meaning: str
    required: bool = False
    default: Any = NO_DEFAULT
    default_doc: str = ""  # the docs' default where it is not a plain value
    unit: str = "-"
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    why: str = ""
    choices: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def bounds(self) -> dict[str, Any]:
        """The keyword bounds of the validation's number and integer readers."""
        out: dict[str, Any] = {k: getattr(self, k) for k in ("ge", "le") if getattr(self, k)
                               is not None}  # fmt: skip
        if self.gt is not None:
            out["gt"] = self.gt
        if self.why:
            out["why"] = self.why
        return out


_P = PlannerConfig()


def _num(name: str, meaning: str, unit: str, **kw: Any) -> Key:
    return Key(name, "number", meaning, unit=unit, **kw)


SECTIONS: dict[str, tuple[Key, ...]] = {
    "root": (
        Key(
            "name",
            "string",
            "the scenario's name; names the output files: letters, digits, "
            f"`_` `.` `-`, at most {MAX_NAME_CHARS} characters",
            required=True,
            extra={"pattern": "^[A-Za-z0-9_][A-Za-z0-9_.-]*$", "maxLength": MAX_NAME_CHARS},
        ),
        Key(
            "seed",
            "integer",
            "seed of the run's one `numpy.random.Generator` (per-arrival "
            "faults); `--seed`/`--seeds` override it",
            default=0,
            ge=0,
            le=MAX_SEED,
        ),
        Key("origin", "mapping", "where the local frame's (0, 0) is (below)"),
        Key(
            "vehicle_types",
            "mapping",
            "vehicle types by name (below); type1 and type2 (Table III) are built in",
            default_doc="type1, type2",
        ),
        Key("vehicles", "list", "the vehicles (below); at least one", required=True),
        Key("targets", "list", "the targets (below); at least one", required=True),
        Key("planner", "mapping", "the planners' settings (below), all optional"),
        Key("faults", "list", "deterministic faults (below)", default_doc="none"),
    ),
    "origin": (
        _num(
            "lat_deg",
            "latitude of the local frame's (0, 0): MAVLink positions are real "
            "coordinates around it; the scenario's area (its farthest vehicle or target and "
            "200 km more) must stay within latitude 85 N/S ([limits](cli.md#limits))",
            "degrees",
            required=True,
            ge=-90.0,
            le=90.0,
            default_doc="-33.95",
        ),
        _num(
            "lon_deg",
            "longitude of the local frame's (0, 0)",
            "degrees",
            required=True,
            ge=-180.0,
            le=180.0,
            default_doc="151.18",
        ),
        _num(
            "alt_m",
            "altitude of the origin above mean sea level (MAVLink `alt` = origin + `altitude_m`)",
            "m",
            default=0.0,
            ge=-500.0,
            le=MAX_ORIGIN_ALT_M,
        ),
    ),
    "vehicle_type": (
        _num("alpha_theta", "heading lag of model (1)", "1/s", required=True, gt=0.0, le=MAX_ALPHA),
        _num("alpha_v", "speed lag of model (1)", "1/s", required=True, gt=0.0, le=MAX_ALPHA),
        _num(
            "v_min_mps",
            "lowest speed",
            "m/s",
            required=True,
            gt=0.0,
            le=MAX_SPEED_MPS,
            why=ENCODABLE,
            extra={"minimum": MIN_SPEED_MPS},
        ),
        _num(
            "v_max_mps",
            "highest speed, above `v_min_mps`",
            "m/s",
            required=True,
            gt=0.0,
            le=MAX_SPEED_MPS,
            why=ENCODABLE,
        ),
        _num(
            "turn_rate_max_dps",
            "turn-rate limit (3); `turn_rate_max_dps / alpha_theta` below 90 deg",
            "deg/s",
            required=True,
            gt=0.0,
            le=MAX_TURN_RATE_DPS,
            why=FIXED_WING,
        ),
        Key(
            "airframe",
            "string",
            "the JSBSim configuration `aircraft/<airframe>.yaml`; "
            "`{airframe: NAME}` alone is that configuration's identified model (1), on either "
            "backend",
            default="f16",
        ),
        Key(
            "identified",
            "string",
            "`{identified: FILE}` alone: a type identified over MAVLink (below)",
            default_doc="-",
        ),
    ),
    "vehicle": (
        Key(
            "id",
            "integer",
            "unique: the vehicle's MAVLink system id",
            required=True,
            ge=1,
            le=MAX_SYSTEM_ID,
        ),
        Key("type", "string", "a name from `vehicle_types`", required=True),
        _num(
            "x_m",
            "start position, east of the origin",
            "m",
            required=True,
            ge=-MAX_DISTANCE_M,
            le=MAX_DISTANCE_M,
            why=WITHIN,
        ),
        _num(
            "y_m",
            "start position, north of the origin",
            "m",
            required=True,
            ge=-MAX_DISTANCE_M,
            le=MAX_DISTANCE_M,
            why=WITHIN,
        ),
        _num("heading_deg", "start heading (0 north, clockwise)", "compass degrees", required=True),
        _num(
            "speed_mps",
            "start true airspeed, within the type's speed range",
            "m/s",
            required=True,
            gt=0.0,
        ),
        _num(
            "altitude_m",
            "the altitude the vehicle flies (vehicles over one target at one "
            f"instant do not collide); {MIN_ALTITUDE_M:g}..{MAX_ALTITUDE_M:g} m",
            "m",
            gt=0.0,
            default_doc=f"{DEFAULT_ALTITUDE_M:g} + {ALTITUDE_STEP_M:g} per vehicle listed before",
            extra={"minimum": MIN_ALTITUDE_M, "maximum": MAX_ALTITUDE_M},
        ),
        _num(
            "fault_probability",
            "probability that the vehicle is lost at each of its arrivals",
            "-",
            default=0.0,
            ge=0.0,
            le=1.0,
        ),
    ),
    "target": (
        Key("id", "integer", "unique", required=True, ge=1, le=MAX_SYSTEM_ID, why=TARGET_IDS),
        _num(
            "x_m",
            "position, east of the origin",
            "m",
            required=True,
            ge=-MAX_DISTANCE_M,
            le=MAX_DISTANCE_M,
            why=WITHIN,
        ),
        _num(
            "y_m",
            "position, north of the origin",
            "m",
            required=True,
            ge=-MAX_DISTANCE_M,
            le=MAX_DISTANCE_M,
            why=WITHIN,
        ),
        Key(
            "required",
            "integer",
            "how many vehicles must arrive together (the paper's m_j)",
            default=1,
            ge=1,
        ),
    ),
    "planner": (
        Key(
            "formulation",
            "string",
            "`default` (free switching times, the true optimum of "
            "model (1)) or `paper` (Section V-B, Table IV)",
            default=_P.formulation,
            choices=FORMULATIONS,
        ),
        Key(
            "allocation",
            "string",
            "who gets which target at each decision: `paper` (Section "
            "III-C steps 1-6, the greedy, as the paper's examples were made) or "
            "`schedule-search` (plans the whole remaining schedule in the engagement model of "
            "[planners](planners.md#allocation-beyond-the-paper) by branch and bound over "
            "target orders and local search, within a CPU-time budget per decision of 10 ms at "
            "10 x 15 and 80 ms at 30 x 40, never worse than the greedy there; flies the same "
            "Problems 1-3, groups still arrive together; not the default yet: "
            "[why](planners.md#allocation-beyond-the-paper))",
            default=_P.allocation,
            choices=ALLOCATION_POLICIES,
        ),
        Key("n_p", "integer", "the paper formulation's pieces", default=_P.n_p, ge=1, le=MAX_N_P),
        Key(
            "p", "integer", "the paper formulation's steps per piece", default=_P.p, ge=1, le=MAX_P
        ),
        _num(
            "loiter_radius_m",
            "radius of the loiter circles (also a MAVLink vehicle's LOITER and RTL circles)",
            "m",
            default=_P.loiter_radius_m,
            gt=0.0,
            le=MAX_RADIUS_M,
        ),
        _num(
            "capture_radius_m",
            "a pass within this distance is an arrival",
            "m",
            default=_P.capture_radius_m,
            gt=0.0,
            le=MAX_RADIUS_M,
        ),
        _num(
            "simultaneity_tolerance_s",
            "largest spread of an engagement",
            "s",
            default=_P.simultaneity_tolerance_s,
            gt=0.0,
            le=MAX_TIME_S,
            why=ONE_DAY,
        ),
        _num(
            "replan_period_s",
            "cooperating vehicles re-solve Problem 2 from telemetry this "
            "often when off their plan; at least one 1/120 s frame",
            "s",
            default=_P.replan_period_s,
            gt=0.0,
            extra={"minimum": FRAME_S},
        ),
        _num(
            "max_time_s",
            "the run's guard in simulated time",
            "s",
            default=_P.max_time_s,
            gt=0.0,
            le=MAX_TIME_S,
            why=ONE_DAY,
        ),
        _num(
            "control_period_s",
            "how long each setpoint is held, at least one 1/120 s frame "
            "and at most `replan_period_s`; on `jsbsim` a whole number of 120 Hz frames",
            "s",
            default=_P.control_period_s,
            gt=0.0,
            extra={"minimum": FRAME_S},
        ),
    ),
    "fault": (
        Key("vehicle", "integer", "the vehicle lost (one fault per vehicle)", required=True),
        _num("time_s", "when it is lost", "s", required=True, ge=0.0, le=MAX_TIME_S),
    ),
}

# how the docs and the JSON Schema name a section's keys
PATHS = {"root": "", "origin": "origin.", "vehicle_type": "vehicle_types.<name>.",
         "vehicle": "vehicles[].", "target": "targets[].", "planner": "planner.",
         "fault": "faults[]."}  # fmt: skip


def key(section: str, name: str) -> Key:
    """The :class:`Key` ``name`` of ``section``."""
    return next(k for k in SECTIONS[section] if k.name == name)


def allowed(section: str) -> tuple[str, ...]:
    """The keys ``section`` allows, in the table's order."""
    return tuple(k.name for k in SECTIONS[section])


def required(section: str) -> tuple[str, ...]:
    """The keys ``section`` requires."""
    return tuple(k.name for k in SECTIONS[section] if k.required)


def _default_doc(k: Key) -> str:
    if k.default_doc:
        return k.default_doc
    if k.required:
        return "required"
    if k.default is NO_DEFAULT:
        return "-"
    if isinstance(k.default, str):
        return f"`{k.default}`"
    return f"{k.default:g}"


def reference_table() -> str:
    """The reference table of docs/scenario.md (markdown)."""
    rows = ["| key | unit | default | meaning |", "|---|---|---|---|"]
    for section, keys in SECTIONS.items():
        for k in keys:
            if section == "root" and k.kind in ("mapping", "list") and k.name != "vehicle_types":
                continue  # their keys have rows of their own
            rows.append(f"| `{PATHS[section]}{k.name}` | {k.unit} | {_default_doc(k)} | "
                        f"{k.meaning} |")  # fmt: skip
    return "\n".join(rows) + "\n"


def _property(k: Key) -> dict[str, Any]:
    out: dict[str, Any] = {"description": k.meaning}
    if k.kind in ("number", "integer"):
        out["type"] = k.kind
        if k.gt is not None:
            out["exclusiveMinimum"] = k.gt
        if k.ge is not None:
            out["minimum"] = k.ge
        if k.le is not None:
            out["maximum"] = k.le
    elif k.kind == "string":
        out.update(type="string", minLength=1)
        if k.choices:
            out["enum"] = list(k.choices)
    if k.default is not NO_DEFAULT:
        out["default"] = k.default
    out.update(k.extra)
    return out


def _object(section: str, **over: Any) -> dict[str, Any]:
    keys = [k for k in SECTIONS[section] if k.kind not in ("mapping", "list")]
    out: dict[str, Any] = {
        "type": "object",
        "properties": {k.name: _property(k) for k in keys},
        "additionalProperties": False,
    }
    if required(section):
        out["required"] = list(required(section))
    out.update(over)
    return out


def json_schema() -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of scenario files, for editors. The validation checks
    more (cross-key rules); its messages are the ones to trust."""
    defs = {s: _object(s) for s in ("origin", "vehicle", "target", "planner", "fault")}
    explicit = _object("vehicle_type")
    del explicit["properties"]["identified"]
    defs["vehicle_type"] = {
        "oneOf": [
            explicit,
            {"type": "object", "properties": {"airframe": _property(key("vehicle_type",
             "airframe"))}, "required": ["airframe"], "additionalProperties": False},
            {"type": "object", "properties": {"identified": _property(key("vehicle_type",
             "identified"))}, "required": ["identified"], "additionalProperties": False},
        ]
    }  # fmt: skip
    root = _object("root")
    props = root["properties"]
    props["origin"] = {"$ref": "#/$defs/origin"}
    props["vehicle_types"] = {"type": "object", "additionalProperties":
                              {"$ref": "#/$defs/vehicle_type"}}  # fmt: skip
    props["vehicles"] = {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/vehicle"}}
    props["targets"] = {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/target"}}
    props["planner"] = {"$ref": "#/$defs/planner"}
    props["faults"] = {"type": "array", "items": {"$ref": "#/$defs/fault"}}
    for name in root["properties"]:
        props[name].setdefault("description", key("root", name).meaning)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "sitl-bridge scenario file",
        **root,
        "$defs": defs,
    }


DOCS = Path(__file__).resolve().parents[2] / "docs"
BEGIN = "<!-- reference table: made by `python -m sitl_bridge.scenario --write` -->"
END = "<!-- end of the reference table -->"


def documents() -> dict[Path, str]:
    """What docs/scenario.md and docs/scenario.schema.json should hold."""
    md = (DOCS / "scenario.md").read_text()
    head, _, rest = md.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return {
        DOCS / "scenario.md": f"{head}{BEGIN}\n{reference_table()}{END}{tail}",
        DOCS / "scenario.schema.json": json.dumps(json_schema(), indent=2) + "\n",
    }
