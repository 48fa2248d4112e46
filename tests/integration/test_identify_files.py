"""Where identification results go and where they are read from (issue 21 item 8): a user
folder by default, never the shipped ``aircraft/``; the backend reads the user's first; and
``scenario random``'s default altitudes stay inside the band its types were identified over."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from sitl_bridge import airframes
from sitl_bridge.airframes import load_identified, user_aircraft_dir
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.scenario_gen import altitudes_m, random_scenario
from sitl_bridge.world.backends import altitude_warnings

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def user_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "config" / "aircraft"
    monkeypatch.setenv("SITL_BRIDGE_AIRCRAFT_DIR", str(d))
    return d


def test_user_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("SITL_BRIDGE_AIRCRAFT_DIR", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    assert user_aircraft_dir() == tmp_path / "xdg" / "sitl-bridge" / "aircraft"
    monkeypatch.setenv("SITL_BRIDGE_AIRCRAFT_DIR", str(tmp_path / "mine"))
    assert user_aircraft_dir() == tmp_path / "mine"
    assert airframes.user_types_dir() == tmp_path / "types"


def test_identify_writes_to_the_user_folder_by_default(user_dir):
    from sitl_bridge.cli.identify import build_flights_parser, check_flights_args

    args = build_flights_parser().parse_args([])
    check_flights_args(args)
    assert Path(args.out) == user_dir / "f16.yaml"
    assert airframes.AIRCRAFT_DIR not in Path(args.out).parents


def test_the_users_configuration_is_read_before_the_shipped_one(user_dir):
    user_dir.mkdir(parents=True)
    text = (ROOT / "aircraft" / "f16.yaml").read_text()
    (user_dir / "f16.yaml").write_text(text.replace("alpha_theta: 0.6563", "alpha_theta: 0.61"))
    (user_dir / "mine.yaml").write_text(text)
    assert load_identified("f16")["alpha_theta"] == 0.61
    assert "mine" in airframes.configurations()
    assert airframes.describe_path("f16") == str(user_dir / "f16.yaml")
    assert airframes.describe_path("f16-agile") == "aircraft/f16-agile.yaml"


def test_missing_configuration_names_where_to_write_it(user_dir):
    with pytest.raises(airframes.AirframeError) as exc:
        load_identified("b52")
    assert f"--out {user_dir / 'b52.yaml'}" in str(exc.value)


def test_random_scenarios_stay_inside_the_identified_band(user_dir):
    """More than 5 vehicles used to leave the 1000-1600 m band and warn on JSBSim."""
    for n, types in ((3, "type1"), (12, "type1,type2"), (40, "type1,f16-agile")):
        sc = parse_scenario(random_scenario(n, 3, types=types.split(","), seed=4), "<r>")
        alts = [v.altitude_m for v in sc.vehicles]
        assert min(alts) >= 1000.0 and max(alts) <= 1600.0, alts
        assert altitude_warnings(sc, "jsbsim") == []
    assert altitudes_m(5, (1000.0, 1600.0)) == [1000.0, 1150.0, 1300.0, 1450.0, 1600.0]
    twelve = altitudes_m(12, (1000.0, 1600.0))
    assert len(set(twelve)) == 12 and max(twelve) == 1600.0  # each its own, 54.5 m apart
    many = altitudes_m(30, (1000.0, 1600.0))
    assert [round(b - a, 6) for a, b in itertools.pairwise(many[:21])] == [30.0] * 20
    assert altitudes_m(3, None) == [1000.0, 1150.0, 1300.0]  # no band known: as before
