"""The figures people read: trajectory.png and batch.png, checked by the artists they hold
(legend entries, texts, lines, bars), not by pixels."""

from __future__ import annotations

import json
import re

import pytest
from scenario_texts import SMALL

from sitl_bridge.batch import batch_figure, run_batch, run_file
from sitl_bridge.report import SYMBOL_KEY, trajectory_figure
from sitl_bridge.runner import run
from sitl_bridge.runspec import BatchJob, RunSpec
from sitl_bridge.scenario import parse_scenario


@pytest.fixture(scope="module")
def small_run():
    return run(parse_scenario(SMALL, "small"), "kinematic")


@pytest.mark.slow
def test_trajectory_png_has_a_key_and_labels_targets_apart_from_vehicles(small_run):
    import matplotlib.pyplot as plt

    fig = trajectory_figure(small_run)
    try:
        ax = fig.axes[0]
        assert [t.get_text() for t in fig.legends[0].get_texts()] == list(SYMBOL_KEY)
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["V1", "V2"]
        texts = [t.get_text() for t in ax.texts]
        engaged = {a.target: max(t for _, t in a.arrivals_s) for a in small_run.attempts
                   if a.engaged}  # fmt: skip
        for target, required in ((1, 2), (2, 1)):
            assert f"T{target} m={required} {engaged[target]:.1f} s" in texts
        assert "V1" in texts and "V2" in texts
        assert not any(re.fullmatch(r"\d+", t) for t in texts)  # no bare numbers to confuse
        markers = {ln.get_marker() for ln in ax.get_lines()}
        assert {"+", "o"} <= markers and not markers & {"x", "D"}  # nobody lost, nor taken
    finally:
        plt.close(fig)


@pytest.mark.slow
def test_batch_png_names_the_scenario_draws_the_goals_and_leaves_out_single_vehicles(
    tmp_path, small_scenario
):
    import matplotlib.pyplot as plt

    sc = small_scenario
    jobs = [BatchJob(RunSpec(sc.with_seed(s))) for s in (1, 2)]
    rows = run_batch(jobs, tmp_path, workers=1)
    summaries = [json.loads((tmp_path / run_file(*r.identity)).read_text()) for r in rows]
    goals = {"small": (sc.planner.simultaneity_tolerance_s, sc.planner.capture_radius_m)}
    fig = batch_figure(rows, summaries, goals)
    try:
        assert fig._suptitle.get_text().startswith("small: 2 runs")
        spread_ax, miss_ax = fig.axes
        for ax, goal in ((spread_ax, "simultaneity tolerance 1 s"),
                         (miss_ax, "capture radius 50 m")):  # fmt: skip
            (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith(goal)]
            assert goal in [t.get_text().split(" (")[0] for t in ax.get_legend().get_texts()]
            if len(line.get_xdata()):  # drawn, within the axis of the values
                assert ax.get_xlim()[1] >= line.get_xdata()[0]
        pairs = [e for s in summaries for e in s["engagements"] if e["engaged"]]
        multi = [e for e in pairs if len(e["vehicles"]) >= 2]
        singles = len(pairs) - len(multi)
        assert singles == 2 and len(multi) == 2  # one target of each kind a run
        assert sum(p.get_height() for p in spread_ax.patches) == len(multi)
        assert f"({singles} by one left out)" in spread_ax.get_title()
        misses = [d for e in pairs for d in e["miss_m"].values()]
        edges = [p.get_x() + p.get_width() for p in miss_ax.patches]
        assert max(edges) >= max(misses)  # the largest miss is inside the bins
        assert sum(p.get_height() for p in miss_ax.patches) == len(misses)
        assert miss_ax.get_yscale() == "log" and spread_ax.get_yscale() == "log"
    finally:
        plt.close(fig)
