"""Output files of a run: ``summary.json``, ``trajectory.csv``, ``trajectory.png``.

Every file is written through :mod:`sitl_bridge.outputs` (a temporary file renamed into place,
nothing written through a link or into a FIFO), so a directory never holds a half-written
file. matplotlib is imported only for the figure."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from sitl_bridge.outputs import OutputError, json_safe, write_atomic, write_files_together
from sitl_bridge.runner import RunResult

TRAJECTORY_COLUMNS = (
    "time_s", "vehicle", "x_m", "y_m", "altitude_m", "heading_deg", "speed_mps", "state", "target",
)  # fmt: skip


def summary(result: RunResult) -> dict[str, Any]:
    """The ``summary.json`` contract (docs/cli.md, "Output files"), plus a few extra fields."""
    return {
        "scenario": result.scenario,
        "backend": result.backend,
        "link": result.link,
        "seed": result.seed,
        "all_engaged": result.all_engaged,
        "total_time_s": result.total_time_s,
        "max_decision_compute_s": result.max_decision_compute_s,
        "engagements": [
            {
                "target": a.target,
                "vehicles": list(a.vehicles),
                "assigned_at_s": a.assigned_at_s,
                "planned_arrival_s": a.planned_arrival_s,
                "arrivals_s": {str(v): t for v, t in a.arrivals_s},
                "miss_m": {str(v): d for v, d in a.miss_m},
                "spread_s": a.spread_s,
                "engaged": a.engaged,
                "reason": a.reason,
            }
            for a in result.attempts
        ],
        "faults": [{"vehicle": v, "time_s": t} for v, t in result.faults],
        "gcs_takeovers": [
            {"vehicle": k.vehicle, "mode": k.mode, "from_s": k.from_s, "until_s": k.until_s}
            for k in result.gcs_takeovers
        ],
        "judged_by": "referee (ground truth at every simulation frame)",
        "disagreements": [
            {
                "target": d.target,
                "assigned_at_s": d.assigned_at_s,
                "planner_engaged": d.planner_engaged,
                "referee_engaged": d.referee_engaged,
            }
            for d in result.disagreements
        ],
        "planner_view": {
            "engaged_targets": sorted({a.target for a in result.planner_attempts if a.engaged}),
            "attempts": len(result.planner_attempts),
        },
        "unengaged_targets": [j for j, _ in result.unengaged],
        "unengaged_reasons": {str(j): r for j, r in result.unengaged},
        "decisions": len(result.decisions),
        "replans": result.replans,
        "end_time_s": result.end_time_s,
        "wall_s": result.wall_s,
        "link_stats": result.link_stats,
    }


def trajectory_csv(result: RunResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TRAJECTORY_COLUMNS)
    for r in result.trajectory:
        w.writerow([
            f"{r.time_s:.3f}", r.vehicle, f"{r.x_m:.3f}", f"{r.y_m:.3f}", f"{r.altitude_m:.2f}",
            f"{r.heading_deg:.3f}", f"{r.speed_mps:.3f}", r.state,
            "" if r.target is None else r.target,
        ])  # fmt: skip
    return buf.getvalue()


def plot_trajectory(result: RunResult, path: Path) -> None:
    """The paper's kind of figure: targets (+), start poses (o and a heading tick), paths."""
    write_atomic(path, trajectory_png(result))


# the key of trajectory.png's symbols (what the figure tests look for)
SYMBOL_KEY = (
    "target T (m: vehicles required; engagement time)",
    "start of vehicle V",
    "heading at the start",
    "vehicle lost",
    "taken by a ground station",
)


def trajectory_figure(result: RunResult) -> Any:
    """The figure of :func:`trajectory_png` (a matplotlib Figure; the caller closes it)."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(7.5, 7.6), dpi=110)
    by_vehicle: dict[int, list] = {}
    for r in result.trajectory:
        by_vehicle.setdefault(r.vehicle, []).append(r)
    for vid, rows in sorted(by_vehicle.items()):
        dead = next((k for k, r in enumerate(rows) if r.state == "inactive"), None)
        flown = rows if dead is None else rows[: dead + 1]  # a lost vehicle ends at an x
        xs = [r.x_m / 1000 for r in flown]
        ys = [r.y_m / 1000 for r in flown]
        (line,) = ax.plot(xs, ys, lw=1.1, label=f"V{vid}")
        colour = line.get_color()
        if dead is not None:
            ax.plot(xs[-1], ys[-1], "x", color=colour, ms=9, mew=2)
        was = ""
        for k, r in enumerate(flown):  # where a ground station took it (the path goes on)
            now = r.state[4:] if r.state.startswith("gcs:") else ""
            if now and now != was:
                ax.plot(xs[k], ys[k], "D", mfc="none", mec=colour, ms=8, mew=1.5)
                ax.annotate(
                    "go-to" if now == "GUIDED" else now, (xs[k], ys[k]),
                    textcoords="offset points", xytext=(6, -10), fontsize=7, color=colour,
                )  # fmt: skip
            was = now
    for s in result.starts:
        th = math.radians(90.0 - s.heading_deg)
        ax.plot(s.x_m / 1000, s.y_m / 1000, "o", mfc="none", mec="k", ms=7)
        ax.plot(
            [s.x_m / 1000, s.x_m / 1000 + 1.2 * math.cos(th)],
            [s.y_m / 1000, s.y_m / 1000 + 1.2 * math.sin(th)],
            "k-",
            lw=1.5,
        )
        ax.annotate(
            f"V{s.vehicle}",
            (s.x_m / 1000, s.y_m / 1000),
            textcoords="offset points",
            xytext=(-12, -13),
            fontsize=8,
        )
    engaged_at: dict[int, float] = {}
    for a in result.attempts:
        if a.engaged and a.arrivals_s:
            t_eng = max(t for _, t in a.arrivals_s)
            engaged_at[a.target] = min(engaged_at.get(a.target, t_eng), t_eng)
    for t in result.targets:
        done = engaged_at.get(t.target)
        colour = "k" if done is not None else "r"
        ax.plot(t.x_m / 1000, t.y_m / 1000, "+", color=colour, ms=12, mew=2)
        when = "not engaged" if done is None else f"{done:.1f} s"
        ax.annotate(
            f"T{t.target} m={t.required} {when}",
            (t.x_m / 1000, t.y_m / 1000),
            textcoords="offset points",
            xytext=(7, 5),
            fontsize=8,
            color=colour,
            fontweight="bold",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": colour, "lw": 0.6,
                  "alpha": 0.85},
        )  # fmt: skip
    total = result.total_time_s
    ax.set_title(
        f"{result.scenario} ({result.backend}): "
        + (
            f"all targets engaged at {total:.1f} s"
            if total is not None
            else f"{len(result.unengaged)} target(s) not engaged"
        )
    )
    ax.set_xlabel("x (km, east)")
    ax.set_ylabel("y (km, north)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best", title="paths", title_fontsize=7,
              ncol=1 + len(by_vehicle) // 12)  # fmt: skip
    key = [
        Line2D([], [], ls="", marker="+", color="k", ms=10, mew=2),
        Line2D([], [], ls="", marker="o", mfc="none", mec="k", ms=7),
        Line2D([], [], ls="-", color="k", lw=1.5),
        Line2D([], [], ls="", marker="x", color="0.3", ms=8, mew=2),
        Line2D([], [], ls="", marker="D", mfc="none", mec="0.3", ms=7, mew=1.5),
    ]
    fig.legend(key, SYMBOL_KEY, loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.subplots_adjust(bottom=0.14)
    return fig


def trajectory_png(result: RunResult) -> bytes:
    """The figure of :func:`plot_trajectory`, as PNG bytes."""
    fig = trajectory_figure(result)  # sets the Agg backend before pyplot is imported
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


RUN_FILES = ("summary.json", "trajectory.csv", "trajectory.png")


def summary_json(result: RunResult) -> str:
    """``summary.json``'s text: valid JSON (a non-finite number would be ``NaN``, which JSON
    has not; it is written as null)."""
    return json.dumps(json_safe(summary(result)), indent=2, allow_nan=False)


def write_outputs(result: RunResult, out_dir: str | Path, plot: bool = True) -> Path:
    """Write the run's files into ``out_dir`` together (all or none, see
    :func:`~sitl_bridge.outputs.write_files_together`); without ``plot``, a ``trajectory.png``
    left there by another run is removed, so that the directory holds one run's files.
    :class:`~sitl_bridge.outputs.OutputError` when they cannot be written."""
    out = Path(out_dir)
    files = {
        "summary.json": summary_json(result).encode(),
        "trajectory.csv": trajectory_csv(result).encode(),
    }
    if plot:
        files["trajectory.png"] = trajectory_png(result)
    write_files_together(out, files)
    stale = out / "trajectory.png"
    if not plot and (stale.is_file() or stale.is_symlink()):
        try:
            stale.unlink()
        except OSError as exc:
            raise OutputError(0, f"cannot remove the old {stale}: {exc.strerror}") from None
    return out


def _cell(value: float | None, digits: int) -> str:
    """A table cell: ``-`` for what an attempt has not (no arrival, no spread, not finite)."""
    import math

    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}"


def engagement_table(result: RunResult) -> str:
    """The short table ``sitl-bridge run`` prints."""
    lines = [
        f"{'target':>6} {'vehicles':>10} {'assigned s':>10} {'planned s':>10} "
        f"{'arrived s':>10} {'spread s':>9} {'max miss m':>10}  result"
    ]
    for a in result.attempts:
        arrived = _cell(max((t for _, t in a.arrivals_s), default=None), 2)
        miss = _cell(max((d for _, d in a.miss_m), default=None), 2)
        spread = _cell(a.spread_s, 3)
        lines.append(
            f"{a.target:>6} {','.join(map(str, a.vehicles)):>10} {a.assigned_at_s:>10.2f} "
            f"{a.planned_arrival_s:>10.2f} {arrived:>10} {spread:>9} {miss:>10}  "
            + ("engaged" if a.engaged else f"failed: {a.reason}")
        )
    total = result.total_time_s
    lines.append(
        f"all engaged: {result.all_engaged}   total time: "
        + ("-" if total is None else f"{total:.2f} s")
        + f"   max decision compute: {result.max_decision_compute_s:.4f} s"
        + f"   faults: {', '.join(f'{v}@{t:.1f}s' for v, t in result.faults) or 'none'}"
    )
    for j, reason in result.unengaged:
        lines.append(f"target {j} not engaged: {reason}")
    return "\n".join(lines)
