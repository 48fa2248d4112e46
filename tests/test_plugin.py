"""The pytest plugin users install with the package: the sitl_run fixture and --sitl-backend,
from this suite, from an inner pytest session, and from a wheel in a fresh virtual environment."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest
from scenario_texts import PAIR

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_sitl_run_flies_a_scenario_and_reports_its_engagements(sitl_run, tmp_path):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    result = sitl_run(path, seed=3)
    assert result.all_engaged and result.summary["seed"] == 3
    assert result.summary["backend"] == "kinematic" and result.summary["link"] == "direct"
    (e,) = result.engagements
    assert e["engaged"] and result.max_spread_s == e["spread_s"] <= 0.05
    assert result.max_miss_m == max(e["miss_m"].values()) <= 10.0
    assert result.total_time_s == pytest.approx(max(e["arrivals_s"].values()))
    over = sitl_run(path, link="mavlink")
    assert over.summary["link"] == "mavlink" and over.all_engaged


@pytest.mark.slow
def test_sitl_backend_switches_every_run_of_a_suite(pytester, tmp_path):
    (tmp_path / "pair.yaml").write_text(PAIR)
    pytester.makepyfile(
        f"""
        def test_it(sitl_run):
            r = sitl_run({str(tmp_path / "pair.yaml")!r})
            assert r.all_engaged
            print("BACKEND", r.summary["backend"], r.summary["link"])
        """
    )
    plain = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    plain.assert_outcomes(passed=1)
    assert "BACKEND kinematic direct" in plain.stdout.str()
    switched = pytester.runpytest_subprocess("-s", "--sitl-backend", "jsbsim")
    switched.assert_outcomes(passed=1)
    assert "BACKEND jsbsim mavlink" in switched.stdout.str()


@pytest.mark.slow
def test_a_wheel_in_a_fresh_venv_runs_a_users_suite(tmp_path):
    """Build a wheel from the checkout, install it (and its dependencies, from the package index
    or pip's cache) into a new virtual environment outside the checkout, write a scenario with
    `sitl-bridge scenario random` and run a user's test file that uses sitl_run on it."""
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    (wheel,) = wheels.glob("sitl_bridge-*.whl")
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", str(wheel), "pytest"],
        check=True, capture_output=True, timeout=900, env=clean,
    )  # fmt: skip
    work = tmp_path / "user"
    work.mkdir()
    subprocess.run(
        [str(env_dir / "bin" / "sitl-bridge"), "scenario", "random", "--vehicles", "4",
         "--targets", "2", "--required", "1:2", "--seed", "11", "--out", "mine.yaml"],
        check=True, cwd=work, timeout=120, env=clean,
    )  # fmt: skip
    (work / "test_mine.py").write_text(
        "def test_simultaneous(sitl_run):\n"
        "    r = sitl_run('mine.yaml', backend='jsbsim')\n"
        "    assert r.all_engaged, r.summary['unengaged_targets']\n"
        "    assert r.max_spread_s <= 0.1 and r.max_miss_m <= 40.0\n"
        "    import sitl_bridge\n"
        "    print('FROM', sitl_bridge.__file__)\n"
    )
    proc = subprocess.run(
        [str(py), "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "test_mine.py"],
        cwd=work, capture_output=True, text=True, timeout=600, env=clean,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout
    assert str(env_dir) in proc.stdout.split("FROM", 1)[1]  # the wheel, not the checkout
