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

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_sitl_run_flies_a_scenario_and_reports_its_engagements(sitl_run, tmp_path):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    result = sitl_run(path, seed=3)
    assert result.all_engaged and result.summary["seed"] == 3
    assert result.summary["backend"] == "kinematic" and result.summary["link"] == "direct"
    (e,) = result.engagements
    # measured 0.0012 s and 0.0016 m (2026-12-16, this test, kinematic: it repeats)
    assert e["engaged"] and result.max_spread_s == e["spread_s"] <= 0.0025
    assert result.max_miss_m == max(e["miss_m"].values()) <= 0.004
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


# ------------------------------------------------------------------ issue 21 (7), 17 (9)


@pytest.mark.parametrize(
    "setting,value,says",
    [
        ("realtime", 0, "realtime: simulated seconds per wall second: a number in 0.01..1000"),
        ("realtime", -1, "realtime: "),
        ("realtime", 1e-9, "realtime: "),
        ("realtime", float("inf"), "realtime: "),
        ("latency_s", float("nan"), "latency_s: seconds each way: a number in 0..10, got nan"),
        ("latency_s", -3, "latency_s: "),
        ("record_every_s", float("nan"), "record_every_s: "),
        ("record_every_s", 0, "record_every_s: "),
        ("impair", "loss=2", "impair: loss: a probability in 0..1"),
        ("impair", "loss=nan", "impair: "),
    ],
)
def test_sitl_run_refuses_bad_settings_before_flying(sitl_run, tmp_path, setting, value, says):
    """The plugin checks through RunSpec, with the command line's bounds: realtime=0 was a
    ZeroDivisionError, 1e-9 a hang, latency_s=nan a run that engaged nothing."""
    from sitl_bridge.runspec import RunSpecError

    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    link = "mavlink" if setting in ("latency_s", "impair") else None
    with pytest.raises(RunSpecError) as info:
        sitl_run(path, link=link, **{setting: value})
    assert str(info.value).startswith(says)


@pytest.mark.slow  # 3.5 s measured
def test_sitl_run_has_documented_link_settings_and_no_link_options(sitl_run, tmp_path):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    r = sitl_run(path, link="mavlink", latency_s=0.1, impair="dup=0.2", jitter=True, seed=4)
    assert r.all_engaged and r.summary["link"] == "mavlink"
    assert r.summary["link_stats"]["to_planner_duplicated"] > 0  # the impairment took effect
    assert "delay=0.1" in r.summary["link_stats"]["impair"]  # the latency with it
    moved = r.run.starts[0]
    assert (moved.x_m, moved.y_m) != (0.0, 0.0)  # jittered by the seed
    with pytest.raises(TypeError):
        sitl_run(path, link_options={"impair": "loss=0.1"})


@pytest.mark.slow  # two inner sessions, 15 s measured
def test_relative_paths_are_the_test_files_and_tests_are_marked_sitl(pytester):
    """`pytest sub/test_x.py` from the parent: "pair.yaml" is sub/pair.yaml. The `sitl` marker
    is registered (no warning under --strict-markers) and deselects these tests."""
    sub = pytester.mkdir("sub")
    (sub / "pair.yaml").write_text(PAIR)
    (sub / "test_x.py").write_text(
        "def test_flies(sitl_run):\n"
        "    assert sitl_run('pair.yaml').all_engaged\n"
        "def test_plain():\n"
        "    pass\n"
    )
    ran = pytester.runpytest("--strict-markers", "-p", "no:cacheprovider", "sub/test_x.py")
    ran.assert_outcomes(passed=2)
    left_out = pytester.runpytest("-m", "not sitl", "-p", "no:cacheprovider", "sub/test_x.py")
    left_out.assert_outcomes(passed=1, deselected=1)


def test_a_path_from_the_working_directory_says_where_relative_paths_start(tmp_path, monkeypatch):
    from sitl_bridge.pytest_plugin import fly

    (tmp_path / "pair.yaml").write_text(PAIR)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match="from the test file's folder"):
        fly("pair.yaml", base_dir=tmp_path / "tests")


def test_the_wheel_lists_every_package_of_the_tree():
    """setuptools takes the packages pyproject.toml names, no others: a subpackage missing
    there (sitl_bridge.identify was, so a wheel's `sitl-bridge identify` failed to import) is
    missing from every wheel. The wheel test above builds one; this checks the list quickly."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    here = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("planners", "sitl_bridge")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert here <= listed, sorted(here - listed)
    assert "sitl_bridge.aircraft" in listed and config["package-dir"]["sitl_bridge.aircraft"]
