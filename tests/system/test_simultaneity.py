"""The project's headline, as a test: under JSBSim dynamics, commanded over MAVLink with the
default link latency (0.05 s each way), cooperating aircraft still arrive together: the paper's
examples and ten seeded random scenarios (m_j 1-3, Table III's two types and f16-agile)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_bridge.scenario_gen import random_scenario

pytestmark = [pytest.mark.slow, pytest.mark.jsbsim, pytest.mark.network]

ROOT = Path(__file__).resolve().parents[2]


def _check(result, scenario_path=None):
    run = result.run
    n_active = len(run.starts) - len(run.faults)
    engaged = {a.target for a in run.attempts if a.engaged}
    for t in run.targets:
        if t.required <= n_active:
            assert t.target in engaged, (t, run.unengaged)
    assert result.summary["link"] == "mavlink" and "delay=0.05" in run.link_stats["impair"]
    return result.max_spread_s, result.max_miss_m


@pytest.mark.parametrize("name", ["example2", "example3"])  # example1: test_mavlink_run
def test_the_papers_examples_on_jsbsim_over_mavlink(name, sitl_run):
    spread, miss = _check(sitl_run(ROOT / "scenarios" / f"{name}.yaml", backend="jsbsim"))
    print(f"{name} on jsbsim over mavlink: worst spread {spread:.4f} s, worst miss {miss:.1f} m")
    # measured 0.0059 s / 0.89 m (example2) and 0.0044 s / 0.60 m (example3) (2026-12-16, this
    # test with -s; lockstep: it repeats; earlier versions measured up to 12.9 m and 33.2 m)
    assert spread <= 0.012
    assert miss <= 1.8


@pytest.mark.parametrize("seed", range(1, 11))
def test_random_scenarios_on_jsbsim_over_mavlink(seed, sitl_run, tmp_path):
    path = tmp_path / f"r{seed}.yaml"
    path.write_text(random_scenario(6, 4, (1, 3), ("type1", "type2", "f16-agile"), seed))
    spread, miss = _check(sitl_run(path, backend="jsbsim"))
    print(f"random seed {seed}: worst spread {spread:.4f} s, worst miss {miss:.1f} m")
    # measured over the ten (2026-12-16, this test with -s; lockstep: it repeats): spread at
    # most 0.0106 s (seed 7), miss at most 1.8 m (seed 10)
    assert spread <= 0.021
    assert miss <= 3.6
