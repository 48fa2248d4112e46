"""Scenario files: strict loading and validation (sitl_bridge.scenario)."""

from __future__ import annotations

import pickle
import textwrap
from pathlib import Path

import pytest
import yaml

from planners.model import BUILTIN_TYPES, VehicleType
from sitl_bridge.scenario import (
    FaultSpec,
    Origin,
    PlannerConfig,
    Scenario,
    ScenarioError,
    TargetSpec,
    VehicleSpec,
    load_scenario,
    parse_scenario,
)

SOURCE = "scenarios/test.yaml"
ROOT = Path(__file__).resolve().parents[2]

FULL = """\
name: example1
seed: 1
origin: {lat_deg: -33.95, lon_deg: 151.18, alt_m: 0}
vehicle_types:
  type1: {alpha_theta: 1.0, alpha_v: 0.21, v_min_mps: 121, v_max_mps: 148,
          turn_rate_max_dps: 15, airframe: f16}
  slow: {alpha_theta: 0.5, alpha_v: 0.1, v_min_mps: 20, v_max_mps: 40, turn_rate_max_dps: 30}
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135,
     altitude_m: 1000, fault_probability: 0.05}
  - {id: 2, type: type2, x_m: 100, y_m: -200.5, heading_deg: -90, speed_mps: 121}
  - {id: 7, type: slow, x_m: 0, y_m: 0, heading_deg: 720, speed_mps: 30}
  - {id: 4, type: type2, x_m: 0, y_m: 0, heading_deg: 359.5, speed_mps: 148}
targets:
  - {id: 1, x_m: 12000, y_m: 4000, required: 2}
  - {id: 2, x_m: -5000, y_m: 8000}
planner:
  {formulation: default, n_p: 5, p: 10, loiter_radius_m: 1500, capture_radius_m: 50,
   simultaneity_tolerance_s: 1.0, replan_period_s: 1.0, max_time_s: 3600}
faults:
  - {vehicle: 4, time_s: 120.0}
"""

MINIMAL = """\
name: tiny
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 130}
targets:
  - {id: 1, x_m: 1000, y_m: 0}
"""


def test_full_scenario_parses_to_records() -> None:
    sc = parse_scenario(FULL, SOURCE)
    assert isinstance(sc, Scenario)
    assert sc.name == "example1"
    assert sc.seed == 1
    assert sc.source == SOURCE
    assert sc.origin == Origin(-33.95, 151.18, 0.0)
    assert sc.vehicles == (
        VehicleSpec(1, "type1", 0.0, 0.0, 90.0, 135.0, 1000.0, 0.05),
        VehicleSpec(2, "type2", 100.0, -200.5, 270.0, 121.0, 1150.0, 0.0),
        VehicleSpec(7, "slow", 0.0, 0.0, 0.0, 30.0, 1300.0, 0.0),
        VehicleSpec(4, "type2", 0.0, 0.0, 359.5, 148.0, 1450.0, 0.0),
    )
    assert all(isinstance(v.x_m, float) for v in sc.vehicles)
    assert sc.targets == (TargetSpec(1, 12000.0, 4000.0, 2), TargetSpec(2, -5000.0, 8000.0, 1))
    assert sc.planner == PlannerConfig()
    assert sc.faults == (FaultSpec(4, 120.0),)
    # The file's type1 overrides the built-in; type2 stays built in; 'slow' is added.
    assert set(sc.vehicle_types) == {"type1", "type2", "slow"}
    assert sc.vehicle_types["type1"] == VehicleType("type1", 1.0, 0.21, 121.0, 148.0, 15.0, "f16")
    assert sc.vehicle_types["type2"] == BUILTIN_TYPES["type2"]
    assert sc.vehicle_type(sc.vehicles[2]).airframe == "f16"
    assert sc.vehicle_type(sc.vehicles[2]).v_max_mps == 40.0


def test_minimal_scenario_defaults() -> None:
    sc = parse_scenario(MINIMAL, SOURCE)
    assert sc.seed == 0
    assert sc.origin == Origin()
    assert sc.vehicle_types == BUILTIN_TYPES
    assert sc.planner == PlannerConfig()
    assert sc.planner.control_period_s == 0.05
    assert sc.faults == ()
    assert sc.vehicles[0].altitude_m == 1000.0
    assert sc.vehicles[0].fault_probability == 0.0
    assert sc.targets[0].required == 1


def test_records_are_immutable_and_picklable() -> None:
    sc = parse_scenario(FULL, SOURCE)
    with pytest.raises(AttributeError):
        sc.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        sc.vehicle_types["type3"] = BUILTIN_TYPES["type1"]  # type: ignore[index]
    assert pickle.loads(pickle.dumps(sc)) == sc
    hash(sc)


def test_with_seed() -> None:
    sc = parse_scenario(FULL, SOURCE)
    other = sc.with_seed(42)
    assert other.seed == 42
    assert sc.seed == 1
    assert other.vehicles == sc.vehicles
    with pytest.raises(ScenarioError) as info:
        sc.with_seed(-1)
    assert info.value.key_path == "seed"


def test_load_scenario_reads_file(tmp_path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(FULL, encoding="utf-8")
    sc = load_scenario(path)
    assert sc.source == str(path)
    assert sc == parse_scenario(FULL, str(path))


def test_missing_file_is_scenario_error(tmp_path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.key_path == "<root>"
    assert str(info.value).startswith(f"{path}: <root>: cannot read file")


def test_error_text_and_pickling() -> None:
    err = ScenarioError("a.yaml", "vehicles[2].speed_mps", "too fast")
    assert str(err) == "a.yaml: vehicles[2].speed_mps: too fast"
    assert isinstance(err, ValueError)
    back = pickle.loads(pickle.dumps(err))
    assert (back.source, back.key_path, back.reason) == (
        "a.yaml",
        "vehicles[2].speed_mps",
        "too fast",
    )


def _vehicle(**kw: object) -> str:
    """MINIMAL with the first vehicle's fields replaced (raw YAML values)."""
    fields = {"id": "1", "type": "type1", "x_m": "0", "y_m": "0", "heading_deg": "0"}
    fields["speed_mps"] = "130"
    fields.update({k: str(v) for k, v in kw.items()})
    body = ", ".join(f"{k}: {v}" for k, v in fields.items())
    return f"name: t\nvehicles:\n  - {{{body}}}\ntargets:\n  - {{id: 1, x_m: 1, y_m: 1}}\n"


TWO_VEHICLES = """\
name: t
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 130}
  - {id: 2, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 130}
targets:
  - {id: 1, x_m: 1, y_m: 1}
"""


def _replace(old: str, new: str, base: str = MINIMAL) -> str:
    assert old in base
    return base.replace(old, new, 1)


INVALID = [
    ("yaml syntax error", "name: [unclosed\nvehicles: {", "<root>", "line"),
    ("yaml bad indentation", "name: t\n  vehicles: 1\n", "<root>", "line 2"),
    ("not a mapping", "- 1\n- 2\n", "<root>", "expected a mapping"),
    ("scalar document", "hello\n", "<root>", "expected a mapping"),
    ("empty document", "", "<root>", "empty"),
    ("unknown root key", MINIMAL + "colour: red\n", "colour", "unknown key"),
    ("unknown vehicle key", _vehicle(spede=130), "vehicles[0].spede", "did you mean 'speed_mps'"),
    ("unknown planner key", MINIMAL + "planner: {n_px: 5}\n", "planner.n_px", "unknown key"),
    ("unknown origin key", MINIMAL + "origin: {lat_deg: 1, lon_deg: 2, x: 3}\n", "origin.x", ""),
    ("missing name", MINIMAL.replace("name: tiny\n", ""), "name", "missing"),
    ("empty name", _replace("name: tiny", "name: ''"), "name", "non-empty"),
    ("missing speed", _vehicle().replace(", speed_mps: 130", ""), "vehicles[0].speed_mps", ""),
    ("string speed", _vehicle(speed_mps="'135'"), "vehicles[0].speed_mps", "expected a number"),
    ("bool id", _vehicle(id="true"), "vehicles[0].id", "expected an integer"),
    ("float id", _vehicle(id="1.0"), "vehicles[0].id", "expected an integer"),
    ("id 0", _vehicle(id=0), "vehicles[0].id", ">= 1"),
    ("id 251", _vehicle(id=251), "vehicles[0].id", "<= 250"),
    ("bool number", _vehicle(x_m="yes"), "vehicles[0].x_m", "boolean"),
    ("nan", _vehicle(x_m=".nan"), "vehicles[0].x_m", "finite"),
    ("inf", _vehicle(heading_deg=".inf"), "vehicles[0].heading_deg", "finite"),
    ("-inf", _vehicle(y_m="-.inf"), "vehicles[0].y_m", "finite"),
    ("negative speed", _vehicle(speed_mps=-130), "vehicles[0].speed_mps", "> 0"),
    ("speed above range", _vehicle(speed_mps=150), "vehicles[0].speed_mps", "[121, 148]"),
    ("speed below range", _vehicle(speed_mps=120.9), "vehicles[0].speed_mps", "outside"),
    ("altitude 0", _vehicle(altitude_m=0), "vehicles[0].altitude_m", "> 0"),
    ("fault prob > 1", _vehicle(fault_probability=1.5), "vehicles[0].fault_probability", "<= 1"),
    ("unknown vehicle type", _vehicle(type="type9"), "vehicles[0].type", "unknown vehicle type"),
    (
        "duplicate vehicle id",
        TWO_VEHICLES.replace("id: 2", "id: 1"),
        "vehicles[1].id",
        "duplicate vehicle id 1",
    ),
    (
        "duplicate target id",
        MINIMAL + "  - {id: 1, x_m: 5, y_m: 5}\n",
        "targets[1].id",
        "duplicate target id 1",
    ),
    ("required 0", _replace("y_m: 0}", "y_m: 0, required: 0}"), "targets[0].required", ">= 1"),
    ("no vehicles", _replace(MINIMAL.splitlines()[2], "  []"), "vehicles", "at least one"),
    ("vehicles null", "name: t\nvehicles:\ntargets: [{id: 1, x_m: 0, y_m: 0}]\n", "vehicles", ""),
    ("no targets", _replace("  - {id: 1, x_m: 1000, y_m: 0}", "  []"), "targets", "at least one"),
    ("vehicles not list", _replace(MINIMAL.splitlines()[2], "  x: 1"), "vehicles", "a list"),
    ("tag python object", "!!python/object:os.system {}\n", "<root>", "!!python/object"),
    ("tag str", _vehicle(speed_mps="!!str 5"), "vehicles[0].speed_mps", "'!!str' at line 3"),
    ("tag custom", MINIMAL + "planner: !custom {n_p: 5}\n", "planner", "'!custom' at line 6"),
    ("tag non-specific", _replace("name: tiny", "name: ! tiny"), "name", "tag '!'"),
    ("tag on key", _replace("name: tiny", "!!str name: tiny"), "<root>", "tag"),
    ("duplicate yaml key", MINIMAL + "name: again\n", "name", "duplicate key 'name' at line 6"),
    ("duplicate nested key", _vehicle(x_m="1, x_m: 2"), "vehicles[0].x_m", "duplicate key"),
    (
        "fault on unknown vehicle",
        MINIMAL + "faults:\n  - {vehicle: 9, time_s: 10}\n",
        "faults[0].vehicle",
        "no vehicle with id 9",
    ),
    (
        "negative fault time",
        MINIMAL + "faults:\n  - {vehicle: 1, time_s: -1}\n",
        "faults[0].time_s",
        ">= 0",
    ),
    ("bad formulation", MINIMAL + "planner: {formulation: fancy}\n", "planner.formulation", ""),
    ("n_p 0", MINIMAL + "planner: {n_p: 0}\n", "planner.n_p", ">= 1"),
    ("p float", MINIMAL + "planner: {p: 2.5}\n", "planner.p", "expected an integer"),
    (
        "capture radius 0",
        MINIMAL + "planner: {capture_radius_m: 0}\n",
        "planner.capture_radius_m",
        "",
    ),
    (
        "control period above replan",
        MINIMAL + "planner: {replan_period_s: 0.5, control_period_s: 1}\n",
        "planner.control_period_s",
        "replan_period_s",
    ),
    ("origin lat", MINIMAL + "origin: {lat_deg: 91, lon_deg: 0}\n", "origin.lat_deg", "<= 90"),
    ("origin lon", MINIMAL + "origin: {lat_deg: 0, lon_deg: -181}\n", "origin.lon_deg", ">= -180"),
    ("seed float", MINIMAL + "seed: 1.5\n", "seed", "expected an integer"),
    (
        "type v_max <= v_min",
        MINIMAL
        + textwrap.dedent("""\
            vehicle_types:
              t3: {alpha_theta: 1, alpha_v: 1, v_min_mps: 50, v_max_mps: 50, turn_rate_max_dps: 9}
            """),
        "vehicle_types.t3.v_max_mps",
        "> v_min_mps",
    ),
    (
        "type missing key",
        MINIMAL + "vehicle_types:\n  t3: {alpha_theta: 1}\n",
        "vehicle_types.t3.alpha_v",
        "missing",
    ),
    (
        "type alpha 0",
        MINIMAL
        + "vehicle_types:\n  type1: {alpha_theta: 0, alpha_v: 1, v_min_mps: 1, v_max_mps: 2,"
        " turn_rate_max_dps: 9}\n",
        "vehicle_types.type1.alpha_theta",
        "> 0",
    ),
    (
        "type unknown key",
        MINIMAL
        + "vehicle_types:\n  type1: {alpha_theta: 1, alpha_v: 1, v_min_mps: 1, v_max_mps: 2,"
        " turn_rate_max_dps: 9, mass_kg: 3}\n",
        "vehicle_types.type1.mass_kg",
        "unknown key",
    ),
]


@pytest.mark.parametrize(
    ("text", "key_path", "reason_part"),
    [case[1:] for case in INVALID],
    ids=[case[0] for case in INVALID],
)
def test_invalid_scenarios(text: str, key_path: str, reason_part: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, SOURCE)
    err = info.value
    assert err.source == SOURCE
    assert err.key_path == key_path, str(err)
    assert reason_part in err.reason, str(err)
    assert str(err) == f"{SOURCE}: {key_path}: {err.reason}"
    assert str(err).startswith(SOURCE)


def test_tag_error_names_the_line_and_does_not_construct() -> None:
    text = MINIMAL + "planner: !!python/object/apply:os.system ['echo hacked']\n"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, SOURCE)
    assert info.value.key_path == "planner"
    assert "line 6" in info.value.reason


TYPE_ENTRY = (
    "vehicle_types:\n  t: {{alpha_theta: {a}, alpha_v: {av}, v_min_mps: 121, "
    "v_max_mps: 148, turn_rate_max_dps: {w}}}\n"
)


@pytest.mark.parametrize(
    ("entry", "key", "reason"),
    [
        # the heading command leads by rate/alpha_theta: 60/0.3 = 200 deg would wrap round
        (TYPE_ENTRY.format(a=0.3, av=0.2, w=60), "vehicle_types.t.turn_rate_max_dps", "lead"),
        # lags faster than the kinematic backend's step are not modelled
        (TYPE_ENTRY.format(a=1.0, av=300, w=20), "vehicle_types.t.alpha_v", "<= 20"),
    ],
)
def test_vehicle_types_the_planners_cannot_fly_are_rejected(entry, key, reason) -> None:
    text = entry + MINIMAL
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, SOURCE)
    assert err.value.key_path == key and reason in err.value.reason


@pytest.mark.parametrize("name", ["a/b", "..", "x y", ""])
def test_scenario_names_must_be_safe_file_names(name) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_replace("name: tiny", f"name: '{name}'"), SOURCE)
    assert err.value.key_path == "name"


@pytest.mark.parametrize(("key", "value"), [("n_p", 21), ("p", 51)])
def test_paper_discretisation_is_bounded(key, value) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(MINIMAL + f"planner: {{{key}: {value}}}\n", SOURCE)
    assert err.value.key_path == f"planner.{key}"


def test_a_type_given_by_airframe_alone_is_the_identified_model() -> None:
    text = "vehicle_types:\n  agile: {airframe: f16-agile}\n" + MINIMAL.replace(
        "type: type1", "type: agile", 1
    )
    sc = parse_scenario(text, SOURCE)
    vt = sc.vehicle_type(sc.vehicles[0])
    ident = yaml.safe_load((ROOT / "aircraft" / "f16-agile.yaml").read_text())
    assert vt.name == "agile" and vt.airframe == "f16-agile"
    assert vt.turn_rate_max_dps == ident["turn_rate_max_dps"]
    assert vt.alpha_theta == ident["alpha_theta"] and vt.v_max_mps == ident["v_max_mps"]


@pytest.mark.parametrize(
    "entry",
    [
        "{airframe: b747}",
        "{alpha_theta: 1, alpha_v: 0.2, v_min_mps: 121, v_max_mps: 148, turn_rate_max_dps: 15, "
        "airframe: f16-nope}",
    ],
)
def test_unknown_airframes_are_rejected(entry: str) -> None:
    text = f"vehicle_types:\n  t: {entry}\n" + MINIMAL
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, SOURCE)
    assert err.value.key_path == "vehicle_types.t.airframe"
    assert "known: f16" in err.value.reason


@pytest.fixture
def aircraft_dir(tmp_path, monkeypatch):
    """A private aircraft/ with the real f16.yaml, a file that is not YAML and one that lacks a
    parameter."""
    import sitl_bridge.airframes as airframes

    real = (ROOT / "aircraft" / "f16.yaml").read_text()
    (tmp_path / "f16.yaml").write_text(real)
    (tmp_path / "broken.yaml").write_text("alpha_theta: [1, 2\n")
    (tmp_path / "partial.yaml").write_text(real.replace("\nalpha_v: ", "\nalpha_vee: ", 1))
    (tmp_path / "b52.yaml").write_text(real.replace("airframe: f16", "airframe: b52", 1))
    monkeypatch.setattr(airframes, "AIRCRAFT_DIR", tmp_path)
    return tmp_path


@pytest.mark.parametrize(
    ("airframe", "reason"),
    [
        ("broken", "aircraft/broken.yaml: cannot be read"),
        ("partial", "aircraft/partial.yaml: alpha_v: expected a positive number"),
        ("b52", "aircraft/b52.yaml: airframe: our autopilot flies the f16"),
    ],
)
def test_unusable_airframe_files_are_scenario_errors(aircraft_dir, airframe, reason) -> None:
    for entry in (
        f"{{airframe: {airframe}}}",
        "{alpha_theta: 1, alpha_v: 0.2, v_min_mps: 121, v_max_mps: 148, turn_rate_max_dps: 15, "
        f"airframe: {airframe}}}",
    ):
        with pytest.raises(ScenarioError) as err:
            parse_scenario(f"vehicle_types:\n  t: {entry}\n" + MINIMAL, SOURCE)
        assert err.value.key_path == "vehicle_types.t.airframe"
        assert reason in err.value.reason


def test_jsbsim_run_without_the_default_airframe_file_is_one_error_line(
    aircraft_dir, tmp_path, capsys
) -> None:
    from sitl_bridge.cli import main

    (aircraft_dir / "f16.yaml").unlink()
    scenario = tmp_path / "s.yaml"
    scenario.write_text(MINIMAL)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--backend", "jsbsim", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: no identified airframe configuration 'f16'")
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
