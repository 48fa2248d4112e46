"""`sitl-bridge scenario random`, `batch --jitter`, and what a batch reports."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from sitl_bridge.cli import main
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.scenario_gen import (
    JITTER_HEADING_DEG,
    JITTER_POSITION_M,
    JITTER_SPEED_MPS,
    jitter,
    random_scenario,
)


@pytest.mark.parametrize("seed", range(5))
def test_random_scenarios_follow_their_placement_rules(seed):
    text = random_scenario(12, 9, (1, 3), ("type1", "type2", "f16-agile"), seed)
    assert text == random_scenario(12, 9, (1, 3), ("type1", "type2", "f16-agile"), seed)
    sc = parse_scenario(text, "r")
    assert len(sc.vehicles) == 12 and len(sc.targets) == 9
    starts = [(v.x_m, v.y_m) for v in sc.vehicles]
    for i, (x, y) in enumerate(starts):
        assert math.hypot(x, y) <= 3000 + 500 * 12 + 1
        assert all(math.hypot(x - u, y - w) >= 299.9 for u, w in starts[:i])
        vt = sc.vehicle_type(sc.vehicles[i])
        assert vt.v_min_mps <= sc.vehicles[i].speed_mps <= vt.v_max_mps
        assert 1000 <= sc.vehicles[i].altitude_m <= 2500
    spots = [(t.x_m, t.y_m) for t in sc.targets]
    for j, (x, y) in enumerate(spots):
        assert 8000 - 1 <= math.hypot(x, y) <= 25000 + 1
        assert all(math.hypot(x - u, y - w) >= 2999.9 for u, w in spots[:j])
    assert all(1 <= t.required <= 3 for t in sc.targets)
    assert {v.type for v in sc.vehicles} <= {"type1", "type2", "f16-agile"}


@pytest.mark.slow
def test_required_never_exceeds_the_fleet_and_a_random_scenario_is_engaged():
    from sitl_bridge.runner import run

    text = random_scenario(2, 3, (2, 3), ("type1",), seed=4)
    sc = parse_scenario(text, "r")
    assert all(t.required <= 2 for t in sc.targets)
    assert run(sc).all_engaged


@pytest.mark.slow
def test_scenario_random_command(tmp_path, capsys):
    assert main(["scenario", "random", "--vehicles", "4", "--targets", "3", "--seed", "7"]) == 0
    printed = capsys.readouterr().out
    out = tmp_path / "s.yaml"
    argv = ["scenario", "random", "--vehicles", "4", "--targets", "3", "--seed", "7", "--out"]
    assert main([*argv, str(out)]) == 0
    assert out.read_text() == printed
    for bad in (["--vehicles", "0"], ["--required", "3:1"], ["--types", "nope"]):
        proc = subprocess.run(
            [sys.executable, "-m", "sitl_bridge.cli", "scenario", "random", "--vehicles", "4",
             "--targets", "3", *bad], capture_output=True, text=True,
        )  # fmt: skip
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert proc.stderr.startswith("error:")


def test_jitter_moves_starts_within_its_ranges_by_the_seed():
    sc = parse_scenario(random_scenario(8, 3, seed=1), "r")
    a, b = jitter(sc, 5), jitter(sc, 6)
    assert a == jitter(sc, 5) and a != b
    for v0, v in zip(sc.vehicles, a.vehicles, strict=True):
        assert abs(v.x_m - v0.x_m) <= JITTER_POSITION_M and abs(v.y_m - v0.y_m) <= JITTER_POSITION_M
        dh = (v.heading_deg - v0.heading_deg + 180) % 360 - 180
        assert abs(dh) <= JITTER_HEADING_DEG
        assert abs(v.speed_mps - v0.speed_mps) <= JITTER_SPEED_MPS + 1e-9
    moved = [
        math.hypot(v.x_m - v0.x_m, v.y_m - v0.y_m)
        for v0, v in zip(sc.vehicles, a.vehicles, strict=True)
    ]
    assert max(moved) > 50.0


@pytest.mark.slow
def test_a_batch_reports_percentiles_columns_and_a_figure(tmp_path, capsys):
    path = tmp_path / "r.yaml"
    path.write_text(random_scenario(4, 2, (1, 2), seed=2, name="r"))
    out = tmp_path / "b"
    argv = ["batch", str(path), "--seeds", "0:3", "--jitter", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "spread (" in printed and "p95" in printed and "miss (" in printed
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert [r["seed"] for r in rows] == ["0", "1", "2"]
    for r in rows:
        assert r["link"] == "direct" and r["error"] == "" and r["disagreements"] == "0"
        assert float(r["p95_spread_s"]) <= float(r["worst_spread_s"])
        assert float(r["p95_miss_m"]) <= float(r["max_miss_m"])
    assert len({r["total_time_s"] for r in rows}) == 3  # jitter: three different runs
    assert (out / "batch.png").stat().st_size > 10_000
