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

ROOT = Path(__file__).resolve().parents[2]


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
    from sitl_bridge.world.backends import check_scenario

    check_scenario(load_scenario(path), "kinematic")


def test_jsbsim_advance_always_advances_time():
    from sitl_bridge.world.jsbsim_backend import JSBSimBackend

    b = JSBSimBackend()
    b.reset([])
    b.advance(0.001)  # less than half a frame used to round to none: time stood still
    assert b.time_s == pytest.approx(1 / 120)
    b.advance(0.0)
    assert b.time_s == pytest.approx(1 / 120)


# ------------------------------------------------------------------ issue 17, items 10 and 12


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    from sitl_bridge.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


def test_an_all_zero_signing_key_is_refused(tmp_path, capsys):
    key = tmp_path / "zero.key"
    key.write_text("0" * 64 + "\n")
    key.chmod(0o600)
    path = str(_tiny(tmp_path))
    for argv in (["serve", path, "--backend", "kinematic"],
                 ["plan", path, "--connect", "udpout:127.0.0.1:14560"]):  # fmt: skip
        code, _, err = _main(capsys, *argv, "--signing-key", str(key))
        assert code == 2 and "all zeros" in err and "openssl rand -hex 32" in err, err
        assert len(err.strip().splitlines()) == 1
    from sitl_bridge.mavlink.signing import Signing

    with pytest.raises(ValueError, match="all zeros"):
        Signing(bytes(32))


@pytest.mark.parametrize("option", ["--connect", "--gcs"])
def test_udpin_port_0_is_refused_where_someone_must_find_it(tmp_path, capsys, option):
    cmd = "plan" if option == "--connect" else "serve"
    code, _, err = _main(capsys, cmd, str(_tiny(tmp_path)), "--backend", "kinematic", option,
                         "udpin:127.0.0.1:0")  # fmt: skip
    assert code == 2 and f"error: {option}: 'udpin:127.0.0.1:0': port 0" in err, err


def test_random_scenarios_say_what_is_wrong_with_types_and_required(capsys):
    code, _, err = _main(capsys, "scenario", "random", "--vehicles", "3", "--targets", "2",
                         "--types", "")  # fmt: skip
    assert code == 2 and err.startswith("error: --types: give at least one vehicle type"), err
    code, _, err = _main(capsys, "scenario", "random", "--vehicles", "3", "--targets", "2",
                         "--types", " , ")  # fmt: skip
    assert code == 2 and "--types: give at least one" in err, err
    for bad in ("1:99999999999999999999", "0:2", "3:2", "251:251"):
        code, _, err = _main(capsys, "scenario", "random", "--vehicles", "3", "--targets", "2",
                             "--required", bad)  # fmt: skip
        assert code == 2 and err.startswith("error: --required: A:B with 1 <= A <= B <= 250"), err
        assert "high" not in err and "int64" not in err


@pytest.mark.slow
def test_serve_warns_of_a_network_wide_gcs_and_of_allow_sysid_beside_a_key(tmp_path):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = _tiny(tmp_path)
    base = ["serve", str(path), "--backend", "kinematic", "--realtime", "50", "--max-time-s",
            "1", "--base-port", "0"]  # fmt: skip
    open_gcs = _cli(*base, "--gcs", f"udpin:0.0.0.0:{port}")
    assert open_gcs.returncode == 0, open_gcs.stderr
    assert f"warning: the ground-station endpoint udpin:0.0.0.0:{port} listens beyond this " \
        "machine, without message signing" in open_gcs.stdout, open_gcs.stdout  # fmt: skip
    local = _cli(*base, "--gcs", f"udpin:127.0.0.1:{port}")
    assert local.returncode == 0 and "warning" not in local.stdout + local.stderr
    key = tmp_path / "key"
    key.write_text(os.urandom(32).hex())
    key.chmod(0o600)
    both = _cli(*base, "--gcs", f"udpout:127.0.0.1:{port}", "--signing-key", str(key),
                "--allow-sysid", "7")  # fmt: skip
    assert both.returncode == 0, both.stderr
    assert "warning: --allow-sysid is ignored with --signing-key" in both.stderr, both.stderr


@pytest.mark.slow
def test_identify_on_ctrl_c_ends_with_one_line(tmp_path):
    import signal
    import time

    out = tmp_path / "f16.yaml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "identify", "f16", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.monotonic() + 60.0  # hang guard
    while "jsbsim" not in maps.read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)  # imported and flying its step responses (they take minutes)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [f"identify: interrupted; {out} not written"], err
    assert not out.exists()
