"""benchmarks/compare_summaries.py's comparison: what counts as a change of behaviour (every
field of summary.json but the ones a clock measures). The runs themselves are the script's;
this checks the field-by-field comparison on real summaries' shapes, without flying."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

from compare_summaries import differences, timing_key  # noqa: E402

SUMMARY = {
    "scenario": "example1", "backend": "kinematic", "link": "direct", "seed": 1,
    "all_engaged": True, "total_time_s": 258.32609375825103,
    "max_decision_compute_s": 0.0259, "wall_s": 17.1,
    "engagements": [{"target": 4, "vehicles": [2, 3], "arrivals_s": {"2": 51.09529194744822},
                     "spread_s": 0.00037913207606, "engaged": True}],
    "link_stats": {"setpoints": 22749},
}  # fmt: skip


def test_timing_fields_are_left_out_and_everything_else_compared():
    other = copy.deepcopy(SUMMARY)
    other["wall_s"], other["max_decision_compute_s"] = 99.0, 1.0
    assert differences(SUMMARY, other) == []
    assert all(timing_key(k) for k in ("wall_s", "max_decision_compute_s", "cpu_s"))
    assert not any(timing_key(k) for k in ("total_time_s", "end_time_s", "spread_s", "seed"))
    arrival = other["engagements"][0]["arrivals_s"]
    arrival["2"] = math.nextafter(arrival["2"], 100.0)  # exact: the runs are deterministic
    other["seed"] = 7
    assert differences(SUMMARY, other) == [
        "seed (1 vs 7)",
        "engagements[0].arrivals_s.2 (51.09529194744822 vs 51.095291947448224)",
    ]


def test_missing_fields_lengths_types_and_ignored_paths():
    other = copy.deepcopy(SUMMARY)
    del other["link"]
    other["faults"] = []
    other["engagements"].append(other["engagements"][0])
    other["all_engaged"] = 1  # equal to True in Python, but not the same JSON
    assert differences(SUMMARY, other) == [
        "link (only in old)", "all_engaged (True vs 1)", "engagements (length 1 vs 2)",
        "faults (only in new)",
    ]  # fmt: skip
    other = copy.deepcopy(SUMMARY)
    other["link_stats"]["setpoints"] = 1
    assert differences(SUMMARY, other) == ["link_stats.setpoints (22749 vs 1)"]
    assert differences(SUMMARY, other, ignore=("link_stats",)) == []
