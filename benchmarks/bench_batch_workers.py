"""What workers buy a batch: the same batch of random JSBSim scenarios over MAVLink, run by
``sitl-bridge batch`` with 1 worker, 2 workers and ``--ray`` (a local cluster of 2 CPUs).

Each round runs the three side by side (the order turned round by round, so that no mode always
goes first on a shared machine); printed: every command's wall time (Ray's includes starting
and stopping its local cluster) with the cores the rest of the machine took meanwhile (from
/proc/stat less the command's own CPU time), the medians, the ratios 1 worker / 2 workers
(issue 10's goal: at least 1.8) and Ray / pool (2 workers), and whether the three gave the same
``batch.csv`` rows (timing columns aside).

Run: ``python benchmarks/bench_batch_workers.py [--scenarios 8] [--rounds 2] [--seed 100]``
(about 6 minutes with the defaults on a 2-core machine)."""

from __future__ import annotations

import argparse
import csv
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl_bridge.scenario_gen import random_scenario  # noqa: E402

TIMING = ("wall_s", "max_decision_compute_s")
MODES = {
    "1 worker": ["--workers", "1"],
    "2 workers": ["--workers", "2"],
    "ray (2 CPUs)": ["--ray", "--workers", "2"],
}


def scenarios(into: Path, n: int, seed: int) -> list[str]:
    """n random scenarios of 5-6 vehicles and 3-4 targets (m_j 1-3; type1, type2, f16-agile)."""
    paths = []
    for k in range(n):
        text = random_scenario(
            5 + k % 2, 3 + k % 2, required=(1, 3), types=("type1", "type2", "f16-agile"),
            seed=seed + k, name=f"bench{k}",
        )  # fmt: skip
        p = into / f"bench{k}.yaml"
        p.write_text(text)
        paths.append(str(p))
    return paths


def busy_s() -> float:
    """CPU seconds the whole machine has been busy (every process, every core: /proc/stat)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    user, nice, system, _idle, _iowait, irq, softirq, steal = fields[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def batch(paths: list[str], mode: list[str], out: Path) -> tuple[float, float, float, list]:
    """The command's wall time, its own CPU seconds and the CPU seconds the rest of the machine
    took meanwhile (other users of a shared machine; Ray's workers count as the command's only
    when reaped), and its rows."""
    argv = [sys.executable, "-m", "sitl_bridge.cli", "batch", *paths, "--backend", "jsbsim",
            "--link", "mavlink", "--no-plot", "--out", str(out), *mode]  # fmt: skip
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    b0, t0 = busy_s(), time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    wall, busy = time.perf_counter() - t0, busy_s() - b0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    ours = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(mode)}: exit {proc.returncode}: {proc.stderr}")
    with (out / "batch.csv").open(newline="") as f:
        rows = [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]
    return wall, ours, max(0.0, busy - ours), rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100)
    args = ap.parse_args()
    walls: dict[str, list[float]] = {m: [] for m in MODES}
    others: dict[str, list[float]] = {m: [] for m in MODES}
    rows: dict[str, list[dict]] = {}
    same = True
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        paths = scenarios(Path(tmp), args.scenarios, args.seed)
        for r in range(args.rounds):
            order = list(MODES) if r % 2 == 0 else list(reversed(MODES))
            for mode in order:
                out = Path(tmp) / f"r{r}-{mode[0]}"
                wall, ours, other, got = batch(paths, MODES[mode], out)
                walls[mode].append(wall)
                others[mode].append(other / wall)
                print(f"round {r + 1}: {mode:13s} {wall:6.1f} s  (cores: its own "
                      f"{ours / wall:.2f}, the rest of the machine {other / wall:.2f})",
                      flush=True)  # fmt: skip
                first = rows.setdefault("first", got)
                same = same and got == first
    load1 = os.getloadavg()
    med = {m: statistics.median(w) for m, w in walls.items()}
    n = args.scenarios
    print(f"\n{n} random JSBSim scenarios (5-6 vehicles, 3-4 targets) over mavlink, "
          f"{args.rounds} rounds; load average {load0[0]:.2f} before, {load1[0]:.2f} after "
          f"({os.cpu_count()} cores, shared)")  # fmt: skip
    for m, w in walls.items():
        print(f"  {m:13s} median {med[m]:6.1f} s  (rounds {', '.join(f'{x:.1f}' for x in w)}; "
              f"others took {', '.join(f'{x:.2f}' for x in others[m])} cores)")  # fmt: skip
    ratios = [a / b for a, b in zip(walls["1 worker"], walls["2 workers"], strict=True)]
    rays = [a / b for a, b in zip(walls["ray (2 CPUs)"], walls["2 workers"], strict=True)]
    print(f"  1 worker / 2 workers: {med['1 worker'] / med['2 workers']:.2f} "
          f"(rounds {', '.join(f'{x:.2f}' for x in ratios)}; goal >= 1.8)")  # fmt: skip
    print(f"  ray / pool (2 workers): {med['ray (2 CPUs)'] / med['2 workers']:.2f} "
          f"(rounds {', '.join(f'{x:.2f}' for x in rays)})")  # fmt: skip
    print("  (others: cores the rest of the machine took; for Ray they include Ray's own daemons)")
    print(f"  rows equal across all ({len(rows['first'])} rows, timing columns aside): {same}")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
