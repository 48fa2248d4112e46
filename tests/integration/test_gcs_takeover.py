"""A vehicle a ground station takes (LOITER, then GUIDED again) is shown as taken, not lost: in
trajectory.csv (state ``gcs:LOITER``), in summary.json (``gcs_takeovers`` and the attempt's
reason) and in trajectory.png (the path goes on, a diamond, no lost-aircraft cross)."""

from __future__ import annotations

import csv
import io
import json

import pytest
from mav_client import run_with_mode_switches

from sitl_bridge.report import SYMBOL_KEY, summary_json, trajectory_csv, trajectory_figure
from sitl_bridge.scenario import parse_scenario

FAR = """name: far
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type2, x_m: 0, y_m: 3000, heading_deg: 45, speed_mps: 130}
  - {id: 3, type: type1, x_m: 2000, y_m: -2000, heading_deg: 0, speed_mps: 140}
  - {id: 4, type: type2, x_m: -3000, y_m: 1000, heading_deg: 120, speed_mps: 125}
targets:
  - {id: 1, x_m: 30000, y_m: 4000, required: 2}
  - {id: 2, x_m: 4000, y_m: -30000, required: 2}
"""


@pytest.fixture(scope="module")
def taken_run():
    """Vehicle 1 to LOITER at 20 s and back to GUIDED at 60 s, by a ground station's own
    socket (sysid 250) on the run's --gcs endpoint."""
    return run_with_mode_switches(parse_scenario(FAR, "far"))


@pytest.mark.slow
def test_the_csv_and_the_summary_say_a_ground_station_took_it(taken_run):
    result, sent = taken_run
    rows = list(csv.DictReader(io.StringIO(trajectory_csv(result))))
    states = [r["state"] for r in rows if r["vehicle"] == "1"]
    assert "inactive" not in states  # never "lost"
    taken = [float(r["time_s"]) for r in rows if r["vehicle"] == "1" and r["state"] == "gcs:LOITER"]
    # measured 0.5 s (the next 0.5 s row after the command: the rows' spacing, not 2x) and 0.05 s
    # (2026-12-16, this test, lockstep)
    assert taken and min(taken) == pytest.approx(sent[12], abs=0.6)
    assert max(taken) == pytest.approx(sent[15], abs=0.1)
    assert all(r["target"] == "" for r in rows if r["state"].startswith("gcs:"))
    assert any(s != "gcs:LOITER" for s, t in zip(states, [float(r["time_s"]) for r in rows
               if r["vehicle"] == "1"], strict=True) if t > sent[15] + 1)  # fmt: skip

    doc = json.loads(summary_json(result))
    (k,) = doc["gcs_takeovers"]
    assert k["vehicle"] == 1 and k["mode"] == "LOITER"
    assert k["from_s"] == pytest.approx(sent[12], abs=0.1)  # measured 0.05 s (2026-12-16)
    assert k["until_s"] == pytest.approx(sent[15], abs=0.1)  # measured 0.05 s
    reasons = [e["reason"] for e in doc["engagements"] if 1 in e["vehicles"] and not e["engaged"]]
    assert reasons and reasons[0] == "a ground station took vehicle 1 in LOITER"
    assert doc["all_engaged"]


@pytest.mark.slow
def test_the_figure_draws_the_path_on_with_a_diamond_and_no_cross(taken_run):
    import matplotlib.pyplot as plt

    result, _ = taken_run
    fig = trajectory_figure(result)
    try:
        ax = fig.axes[0]
        (path,) = [ln for ln in ax.get_lines() if ln.get_label() == "V1"]
        colour = path.get_color()
        n_rows = sum(1 for r in result.trajectory if r.vehicle == 1)
        assert len(path.get_xdata()) == n_rows  # everything it flew, after the takeover too
        marks = [ln.get_marker() for ln in ax.get_lines()
                 if ln is not path and ln.get_markeredgecolor() == colour]  # fmt: skip
        assert marks == ["D"]  # one takeover, no lost-aircraft "x"
        assert any(t.get_text() == "LOITER" for t in ax.texts)
        key = [t.get_text() for t in fig.legends[0].get_texts()]
        assert key == list(SYMBOL_KEY)
    finally:
        plt.close(fig)
