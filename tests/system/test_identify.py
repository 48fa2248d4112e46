"""``sitl-bridge identify``: every committed aircraft/*.yaml is what identification produces (the
command that made it is in its first line), and each configuration meets what it is for."""

from __future__ import annotations

import shlex
from pathlib import Path

import jsbsim
import pytest
import yaml

from sitl_bridge.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.jsbsim]

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ("f16", "f16-agile", "f16-agile-light")


def _reidentify(config: str, tmp_path: Path) -> tuple[dict, dict]:
    path = ROOT / "aircraft" / f"{config}.yaml"
    header = path.read_text().splitlines()[0]
    command = shlex.split(header.split(": ", 1)[1])
    assert command[:3] == ["sitl-bridge", "identify", "f16"]
    opts = command[3:]
    i = opts.index("--out")
    assert opts[i + 1] == f"aircraft/{config}.yaml"
    opts[i + 1] = str(tmp_path / f"{config}.yaml")
    assert main(["identify", "f16", *opts]) == 0
    fresh = yaml.safe_load((tmp_path / f"{config}.yaml").read_text())
    return fresh, yaml.safe_load(path.read_text())


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> dict[str, dict]:
    tmp = tmp_path_factory.mktemp("identify")
    out = {}
    for config in CONFIGS:
        fresh, committed = _reidentify(config, tmp)
        assert fresh == committed, config  # JSBSim is deterministic: the file is reproducible
        out[config] = fresh
    return out


@pytest.mark.parametrize("config", CONFIGS)
def test_every_configuration_is_reproduced_and_holds_altitude_and_speed(identified, config):
    res = identified[config]
    assert res["jsbsim_version"] == jsbsim.__version__
    for key in (
        "alpha_theta",
        "alpha_v",
        "v_min_mps",
        "v_max_mps",
        "turn_rate_max_dps",
        "fit_rms_heading_deg",
        "fit_rms_speed_mps",
        "max_altitude_error_m",
    ):
        assert key in res
    assert res["alpha_theta"] > 0 and res["alpha_v"] > 0
    assert res["v_min_mps"] < res["v_max_mps"]
    # planners get what the aircraft sustains everywhere, below the airframe's best level turn
    assert res["turn_rate_max_dps"] == min(res["sustained_turn_rate_dps"].values())
    for key, rate in res["sustained_turn_rate_dps"].items():
        assert rate < res["best_turn_rate_dps"][key]
    # measured 20.75 / 24.86 / 27.49 m (f16 / agile / agile-light; 2026-12-16, the committed
    # aircraft/*.yaml this test reproduces): the configurations' 30 m altitude band, not 2x
    assert res["max_altitude_error_m"] <= 30.0
    assert res["fit_rms_speed_mps"] <= 0.15  # measured 0.056-0.07 (2026-12-16, same files)


def test_default_configuration_is_the_close_fit(identified):
    """The default answers like model (1) with one turn rate: heading fit within 2 deg over the
    step set, and one turn-rate limit that the aircraft sustains at every speed and altitude."""
    res = identified["f16"]
    assert res["fit_rms_heading_deg"] <= 2.0  # measured 1.877 (2026-12-16, aircraft/f16.yaml)
    assert not res["turn_limit_scheduled"]
    limit = res["reference_model"]["turn_rate_max_dps"]
    for key, rate in res["sustained_turn_rate_dps"].items():
        assert abs(rate - limit) < 0.03 * limit, (key, rate)
    # the planners' model is the fitted one
    assert abs(res["planning_rms_heading_deg"] - res["fit_rms_heading_deg"]) < 0.1


@pytest.mark.parametrize("config", ["f16-agile", "f16-agile-light"])
def test_agile_configurations_turn_at_90_percent_of_best(identified, config):
    """``--turn-fraction 0.92 --scheduled``: the autopilot sustains at least 90 % of the
    airframe's best sustained level turn at every speed and altitude, holding altitude within
    30 m; the price is the heading fit (no margin is left to catch up the roll-in lag)."""
    res = identified[config]
    fractions = res["sustained_fraction_of_best"]
    assert len(fractions) == 6
    assert min(fractions.values()) >= 0.9, fractions
    assert res["turn_rate_max_dps"] > identified["f16"]["turn_rate_max_dps"]
    assert res["fit_rms_heading_deg"] > identified["f16"]["fit_rms_heading_deg"]


def test_light_fuel_turns_harder(identified):
    light, full = identified["f16-agile-light"], identified["f16-agile"]
    assert light["fuel_lbs_per_internal_tank"] == 500.0
    for key, rate in light["best_turn_rate_dps"].items():
        assert rate > full["best_turn_rate_dps"][key]


def test_identify_rejects_unknown_airframes(capsys):
    assert main(["identify", "b747"]) == 2
    assert capsys.readouterr().err.startswith("error: identify: unknown airframe")


@pytest.mark.parametrize(
    ("opts", "message"),
    [
        (["--turn-fraction", "1.5"], "--turn-fraction must be in (0, 1]"),
        (["--fuel-lbs", "-3"], "--fuel-lbs must be in (0, 1500]"),
        (["--type", "type9"], "--type must be one of type1, type2"),
        (["--altitudes", "100"], "--altitudes must be within 300..6000 m"),
    ],
)
def test_identify_rejects_bad_options(capsys, opts, message):
    assert main(["identify", "f16", *opts]) == 2
    assert message in capsys.readouterr().err
