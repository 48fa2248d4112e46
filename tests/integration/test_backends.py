"""Every backend in the registry passes the conformance checks (as Gymnasium's
``env_checker``): its capabilities (check, warnings, planning types, envelope), its
simulation (reset, apply, advance, truth, fail) and the clamp of setpoints to its envelope. And
nothing outside the registry tells backends apart by their names."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_bridge.scenario import ScenarioError, load_scenario, parse_scenario
from sitl_bridge.world.backends import (
    BACKENDS,
    backend_class,
    check_scenario,
    default_link,
    make_backend,
    planning_types,
)
from sitl_bridge.world.base import check_backend, check_capabilities, check_envelope
from sitl_bridge.world.world import starts

ROOT = Path(__file__).resolve().parents[2]

# a type given by its airframe alone, one written out, and the built-in type1
MIXED = """
name: mixed
vehicle_types:
  agile: {airframe: f16-agile}
  slow: {alpha_theta: 1.0, alpha_v: 0.2, v_min_mps: 125, v_max_mps: 140, turn_rate_max_dps: 10}
vehicles:
  - {id: 3, type: agile, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135, altitude_m: 1000}
  - {id: 1, type: slow, x_m: 0, y_m: 900, heading_deg: 90, speed_mps: 130, altitude_m: 1200}
  - {id: 7, type: type1, x_m: 0, y_m: 1800, heading_deg: 90, speed_mps: 135, altitude_m: 1400}
targets:
  - {id: 1, x_m: 9000, y_m: 0}
"""


@pytest.mark.slow  # 0.4 s kinematic, 5.4 s jsbsim (reads the airframe files) on a loaded box
@pytest.mark.parametrize("name", BACKENDS)
def test_every_backend_has_the_capabilities(name):
    cls = backend_class(name)
    assert cls.name == name
    for sc in (load_scenario(ROOT / "scenarios" / "example1.yaml"), parse_scenario(MIXED, "m")):
        check_capabilities(cls, sc)
        assert planning_types(sc, name) == make_backend(name, sc).envelope()
        assert default_link(name) == cls.default_link


@pytest.mark.slow  # about 3 s of JSBSim (two vehicles, 45 s of flight)
@pytest.mark.parametrize("name", BACKENDS)
def test_every_backend_flies_conformingly_and_clamps_to_its_envelope(name):
    sc = parse_scenario(MIXED, "m")
    backend = make_backend(name, sc)
    vehicles = starts(sc)[:2]
    check_backend(backend, vehicles)
    check_envelope(backend, vehicles)


def test_the_envelope_check_finds_a_backend_that_does_not_clamp():
    sc = parse_scenario(MIXED, "m")
    backend = make_backend("kinematic", sc)
    narrow = {i: vt.__class__(vt.name, vt.alpha_theta, vt.alpha_v, vt.v_min_mps,
                              vt.v_min_mps + 1.0, vt.turn_rate_max_dps, vt.airframe)
              for i, vt in backend.envelope().items()}  # fmt: skip
    backend.envelope = lambda: dict(narrow)  # a fake: claims less than model (1) flies
    with pytest.raises(AssertionError, match="outside its envelope"):
        check_envelope(backend, starts(sc)[:1], hold_s=10.0)


def test_backends_differ_in_what_they_ask_of_a_scenario():
    low = MIXED.replace("altitude_m: 1000", "altitude_m: 100")
    sc = parse_scenario(low, "low")
    check_scenario(sc, "kinematic")  # model (1) is planar
    with pytest.raises(ScenarioError, match=r"vehicles\[0\]\.altitude_m: on jsbsim must be"):
        check_scenario(sc, "jsbsim")
    # the kinematic planners fly the file's types; JSBSim's the identified envelope of type1
    kin, jsb = planning_types(sc, "kinematic"), planning_types(sc, "jsbsim")
    assert kin[1] == jsb[1] == sc.vehicle_type(sc.vehicles[1])  # written out: as asked
    assert kin[7] != jsb[7] and jsb[7].airframe == "f16"


def test_an_unknown_backend_is_named_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown backend 'xplane'; choose from \('kinematic'"):
        backend_class("xplane")


def test_a_backend_made_without_a_scenario_says_so_and_can_be_bound():
    sc = parse_scenario(MIXED, "m")
    backend = backend_class("kinematic")()
    with pytest.raises(RuntimeError, match="made without a scenario"):
        backend.envelope()
    assert backend.bind(sc).planning_type(7) == sc.vehicle_type(sc.vehicles[2])
    with pytest.raises(KeyError, match="no vehicle 2"):
        backend.planning_type(2)


def test_no_module_tells_backends_apart_by_name():
    pattern = re.compile(r"""(==|!=|\bin)\s*\(?\s*["'](jsbsim|kinematic)["']""")
    found = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in sorted((ROOT / "sitl_bridge").rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not found, found


def test_the_planner_side_learns_the_jsbsim_envelope_without_loading_jsbsim():
    code = (
        "import sys; from sitl_bridge.scenario import load_scenario; "
        "from sitl_bridge.world.backends import planning_types; "
        "t = planning_types(load_scenario('scenarios/example1.yaml'), 'jsbsim'); "
        "assert t[1].airframe == 'f16' and t[1].turn_rate_max_dps < 20, t; "
        "assert 'jsbsim' not in sys.modules, 'jsbsim loaded'"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
