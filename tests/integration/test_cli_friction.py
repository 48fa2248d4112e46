"""What a new user meets first on the command line: ``--version``, every default in
``--help``, ``run --realtime`` on the kinematic backend reaching a ground station, ``scenario
random --out`` saying what it wrote, and ``-`` (not ``nan``) for what a failed attempt has not."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from scenario_texts import PAIR, TINY

from sitl_bridge.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def test_version_comes_from_the_package_metadata(capsys):
    assert main(["--version"]) == 0
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert capsys.readouterr().out.strip() == f"sitl-bridge {version}"


def _subparsers(parser):
    for action in parser._actions:
        if action.choices and isinstance(action.choices, dict):
            for name, sub in action.choices.items():
                yield name, sub
                yield from ((f"{name} {n}", s) for n, s in _subparsers(sub))


def test_every_default_is_shown_in_help(monkeypatch):
    monkeypatch.setenv("COLUMNS", "2000")  # one line an option
    parser = build_parser()
    checked = 0
    for name, sub in _subparsers(parser):
        text = sub.format_help()
        for action in sub._actions:
            default = action.default
            if not action.option_strings or default in (None, False) or action.help is None:
                continue
            if default == "==SUPPRESS==":
                continue
            lines = text.splitlines()
            opt = action.option_strings[0]
            k = next(i for i, ln in enumerate(lines)
                     if re.match(rf"\s+{re.escape(opt)}([ ,]|$)", ln))  # fmt: skip
            block = [lines[k]]  # the option's line and its help's own lines
            block += [ln for ln in lines[k + 1 : k + 3] if ln.startswith(" " * 6)][:1]
            assert "default" in " ".join(block), (name, opt, block)
            checked += 1
    assert checked >= 15  # measured: 18 options with a default
    serve = dict(_subparsers(parser))["serve"].format_help()
    assert re.search(r"--backend [^\n]*\n?[^\n]*\(default: jsbsim\)", serve)


@pytest.mark.slow
def test_realtime_on_kinematic_mirrors_to_a_ground_station(tmp_path, capsys):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(5.0)
        port = gcs.getsockname()[1]
        argv = ["run", str(path), "--out", str(tmp_path / "out"), "--realtime", "200",
                "--gcs", f"udpout:127.0.0.1:{port}", "--no-plot"]  # fmt: skip
        assert main(argv) == 0
        data = gcs.recv(65535)  # the vehicles' telemetry reached the ground station
    assert data[0] == 0xFD  # a MAVLink 2 frame
    err = capsys.readouterr().err
    assert "--link mavlink" in err and "--realtime and --gcs" in err
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert doc["link"] == "mavlink" and doc["all_engaged"]


def test_realtime_on_an_explicit_direct_link_says_nothing_is_mirrored(tmp_path, capsys):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    argv = ["run", str(path), "--out", str(tmp_path / "out"), "--realtime", "1000",
            "--link", "direct", "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    assert "nothing is sent to a ground station" in capsys.readouterr().err


def test_scenario_random_out_says_what_it_wrote(tmp_path, capsys):
    out = tmp_path / "r.yaml"
    argv = ["scenario", "random", "--vehicles", "3", "--targets", "2", "--seed", "5",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {out}: 3 vehicles, 2 targets (seed 5)") and out.is_file()


@pytest.mark.slow
def test_a_failed_attempt_shows_a_dash_not_nan(tmp_path):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR + "faults:\n  - {vehicle: 1, time_s: 5.0}\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", "run", str(path), "--out", str(tmp_path / "o"),
         "--no-plot"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if "failed:" in ln]
    assert rows and "vehicle 1 lost" in rows[0]
    assert "nan" not in proc.stdout
    assert rows[0].split()[4:7] == ["-", "-", "-"]  # arrived, spread, max miss


def test_identify_help_shows_the_identifications_own_options(capsys):
    assert main(["identify", "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: sitl-bridge identify [-h]" in out and "about 2 min of one core" in out
    for option in ("--out", "--altitudes", "--turn-fraction", "--fuel-lbs", "--scheduled",
                   "--connect", "--sysid"):  # fmt: skip
        assert f"  {option}" in out, option  # the real help, not only prose naming them
