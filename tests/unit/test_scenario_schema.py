"""The scenario schema is written once (sitl_bridge/scenario/schema.py): the validation reads
its keys, defaults and bounds; docs/scenario.md's reference table and docs/scenario.schema.json
are made from it and kept equal to it here; the records and the planners' defaults agree with
it; and the JSON Schema accepts the shipped scenarios and refuses what the validation refuses
for one key at a time."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from planners.records import StrategyConfig
from sitl_bridge.scenario import (
    FaultSpec,
    Origin,
    ScenarioError,
    TargetSpec,
    VehicleSpec,
    parse_scenario,
)
from sitl_bridge.scenario.schema import SECTIONS, allowed, documents, json_schema, required

ROOT = Path(__file__).resolve().parents[2]
GOOD = (ROOT / "scenarios" / "example1.yaml").read_text()


def test_the_documents_are_made_from_the_table():
    for path, text in documents().items():
        assert path.read_text() == text, f"{path}: run python -m sitl_bridge.scenario --write"


def test_the_records_and_the_planner_defaults_agree_with_the_table():
    for record, section in ((Origin, "origin"), (VehicleSpec, "vehicle"),
                            (TargetSpec, "target"), (FaultSpec, "fault")):  # fmt: skip
        assert {f.name for f in dataclasses.fields(record)} == set(allowed(section)), section
    d = StrategyConfig()
    for k in SECTIONS["planner"]:
        assert getattr(d, k.name) == k.default, k.name
    assert parse_scenario(GOOD.split("planner:")[0], "p").planner == d


@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_the_json_schema_accepts_the_shipped_scenarios(name):
    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    doc = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("name: example1", "name: example1\nspeed: 3", "speed"),  # unknown key
        ("{id: 1, type: type1", "{id: 0, type: type1", "vehicles[0].id"),
        ("heading_deg: 45, speed_mps: 135", "heading_deg: 45, speed_mps: -1",
         "vehicles[0].speed_mps"),
        ("{id: 1, x_m: 4500", "{id: 1, x_m: 600000", "targets[0].x_m"),
        ("capture_radius_m: 50", "capture_radius_m: 0", "planner.capture_radius_m"),
    ],
)  # fmt: skip
def test_the_json_schema_refuses_what_the_validation_refuses(old, new, key):
    text = GOOD.replace(old, new, 1)
    assert text != GOOD
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "f")
    assert err.value.key_path == key
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(yaml.safe_load(text), json_schema())


def test_the_validation_allows_and_requires_the_tables_keys():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(GOOD.replace("name: example1", "name: example1\nvehicle: 1"), "f")
    assert err.value.reason == (
        "unknown key 'vehicle'; did you mean 'vehicles'? (allowed: "
        + ", ".join(allowed("root")) + ")"
    )  # fmt: skip
    assert required("root") == ("name", "vehicles", "targets")
    assert required("vehicle") == ("id", "type", "x_m", "y_m", "heading_deg", "speed_mps")
    assert json.loads((ROOT / "docs" / "scenario.schema.json").read_text())["required"] == [
        "name", "vehicles", "targets"
    ]  # fmt: skip
