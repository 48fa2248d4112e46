"""Issue 11 A: input that used to give a traceback, run away or be misread, now one ``error:`` line
(exit 2, nothing written) or a bounded run. Scenario-file level (sitl_bridge.scenario)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from scenario_texts import TINY

from sitl_bridge.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]


def _cli(*argv: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", *argv],
        capture_output=True, text=True, timeout=timeout, cwd=kw.pop("cwd", ROOT), **kw,
    )  # fmt: skip


def _one_error_line(proc: subprocess.CompletedProcess, *parts: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("char", ["\x00", "\x07", "\x1b"])
def test_control_characters_are_one_error_line(tmp_path, char):
    path = tmp_path / "ctl.yaml"
    path.write_text(TINY.replace("name: tiny", f"name: ti{char}ny"))
    out = tmp_path / "out"
    line = _one_error_line(_cli("run", str(path), "--out", str(out)), "control character")
    assert "line 1, column 9" in line
    assert not out.exists()


def test_base_60_heading_is_not_a_number():
    with pytest.raises(ScenarioError, match=r"heading_deg: expected a number, got string '1:30'"):
        parse_scenario(TINY.replace("heading_deg: 90", "heading_deg: 1:30"), "s.yaml")


def test_long_numbers_are_not_echoed_whole():
    big = "9" * 400
    with pytest.raises(ScenarioError) as info:
        parse_scenario(TINY.replace("id: 1, x_m: 3000", f"id: {big}, x_m: 3000"), "s.yaml")
    assert len(str(info.value)) < 250 and "400 digits" in str(info.value)
    assert "MAVLink" in str(info.value)  # says why target ids stop at 250


def test_target_id_cap_says_why():
    with pytest.raises(ScenarioError, match=r"targets\[0\]\.id: must be <= 250 \(target ids"):
        parse_scenario(TINY.replace("id: 1, x_m: 3000", "id: 251, x_m: 3000"), "s.yaml")


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("x_m: 3000", "x_m: 1.0e+308", "targets[0].x_m"),
        ("x_m: 3000", "x_m: 1.0e+9", "targets[0].x_m"),
        ("x_m: 0, y_m: 0", "x_m: 2.1e+9, y_m: 0", "vehicles[0].x_m"),
        ("x_m: 0, y_m: 0", "x_m: 400000, y_m: 400000", "vehicles[0].x_m"),  # 566 km away
        ("speed_mps: 135}", "speed_mps: 135, altitude_m: 1.0e+300}", "altitude_m"),
        ("speed_mps: 135}", "speed_mps: 135, altitude_m: 1}", "altitude_m"),
        ("speed_mps: 135}", "speed_mps: 135}\nplanner: {control_period_s: 1.0e-6}",
         "planner.control_period_s"),
        ("speed_mps: 135}", "speed_mps: 135}\nplanner: {replan_period_s: 1.0e-6, "
         "control_period_s: 1.0e-6}", "planner.control_period_s"),
        ("speed_mps: 135}", "speed_mps: 135}\nplanner: {max_time_s: 1.0e+9}", "max_time_s"),
        ("name: tiny", "name: " + "n" * 250, "name"),
        ("name: tiny", "name: tiny\nseed: " + "7" * 30, "seed"),
    ],
)  # fmt: skip
def test_physically_meaningless_values_are_rejected(old, new, key):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(TINY.replace(old, new, 1), "s.yaml")
    assert f"{key}: " in str(info.value) and "\n" not in str(info.value)


def test_a_period_of_one_frame_and_far_targets_within_bounds_are_valid():
    text = TINY.replace("x_m: 3000", "x_m: 499000") + "planner: {control_period_s: 0.008333333}\n"
    sc = parse_scenario(text, "s.yaml")
    assert sc.targets[0].x_m == 499000.0


def test_scenario_file_size_is_bounded(tmp_path):
    path = tmp_path / "big.yaml"
    with path.open("w") as f:
        f.write(TINY)
        f.write("# " + "x" * (256 * 1024) + "\n")
    with pytest.raises(ScenarioError, match="larger than 256 KiB"):
        load_scenario(path)


@pytest.mark.parametrize("special", ["/dev/zero", "/dev/null", "fifo", "dir"])
def test_scenario_must_be_a_regular_file(tmp_path, special):
    if special == "fifo":
        path = str(tmp_path / "fifo.yaml")
        os.mkfifo(path)
    elif special == "dir":
        path = str(tmp_path)
    else:
        path = special
    result: list = []

    def load() -> None:
        try:
            load_scenario(path)
        except ScenarioError as exc:
            result.append(exc)

    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(10)
    assert not t.is_alive(), "blocked reading the scenario file"
    assert result and "cannot read file" in str(result[0])


def test_cli_rejects_dev_zero_quickly(tmp_path):
    _one_error_line(_cli("run", "/dev/zero", "--out", str(tmp_path / "o"), timeout=30), "regular")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("speed_mps: 135}", "speed_mps: 135, altitude_m: 100}", "vehicles[0].altitude_m"),
        ("speed_mps: 135}", "speed_mps: 135, altitude_m: 15000}", "vehicles[0].altitude_m"),
        ("speed_mps: 135}", "speed_mps: 135}\nplanner: {control_period_s: 0.013}",
         "planner.control_period_s"),
    ],
)  # fmt: skip
def test_jsbsim_bounds_altitudes_to_the_band_and_periods_to_whole_frames(tmp_path, old, new, key):
    path = tmp_path / "j.yaml"
    path.write_text(TINY.replace(old, new, 1))
    out = tmp_path / "out"
    proc = _cli("run", str(path), "--backend", "jsbsim", "--out", str(out), "--workers", "1")
    _one_error_line(proc, f"{path}: {key}: on jsbsim must be")
    assert not out.exists()
    # the same file is valid on the kinematic backend (model (1) is planar)
    from sitl_bridge.scenario import check_backend

    check_backend(load_scenario(path), "kinematic")


def test_jsbsim_advance_always_advances_time():
    from sitl_bridge.world.jsbsim_backend import JSBSimBackend

    b = JSBSimBackend()
    b.reset([])
    b.advance(0.001)  # less than half a frame used to round to none: time stood still
    assert b.time_s == pytest.approx(1 / 120)
    b.advance(0.0)
    assert b.time_s == pytest.approx(1 / 120)
