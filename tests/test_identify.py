"""``sitl-bridge identify``: the committed aircraft/f16.yaml is what identification produces."""

from __future__ import annotations

from pathlib import Path

import jsbsim
import yaml

from sitl_bridge.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_identify_reproduces_the_committed_f16_result(tmp_path, capsys):
    out = tmp_path / "f16.yaml"
    assert main(["identify", "f16", "--out", str(out)]) == 0
    fresh = yaml.safe_load(out.read_text())
    committed = yaml.safe_load((ROOT / "aircraft" / "f16.yaml").read_text())
    assert fresh == committed  # JSBSim is deterministic: the file is reproducible
    assert fresh["jsbsim_version"] == jsbsim.__version__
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
        assert key in fresh
    assert fresh["alpha_theta"] > 0 and fresh["alpha_v"] > 0
    assert fresh["v_min_mps"] < fresh["v_max_mps"]
    # the identified limit is what the airframe sustains, below its best level turn
    assert fresh["turn_rate_max_dps"] <= min(fresh["best_turn_rate_dps"].values())
    assert fresh["max_altitude_error_m"] <= 30.0
    assert fresh["fit_rms_speed_mps"] <= 1.0


def test_identify_rejects_unknown_airframes(capsys):
    assert main(["identify", "b747"]) == 2
    assert capsys.readouterr().err.startswith("error: identify: unknown airframe")
