"""Issue 11 A: output directories checked before flying, files written together, batches that
survive a failing run (rows appended as runs finish, --resume), Ctrl-C, and command-line input
that used to be accepted or misreported."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scenario_texts import TINY

import sitl_bridge.batch as batch_mod
from sitl_bridge.cli import main
from sitl_bridge.outputs import LOCK_NAME, OutputError, check_output_dir, write_files_together
from sitl_bridge.runspec import BatchJob, RunSpec

ROOT = Path(__file__).resolve().parents[2]

FAR = TINY.replace("x_m: 3000", "x_m: 300000")  # about 2000 s simulated, several s of wall time


def _cli(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", *argv],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def _one_error_line(proc: subprocess.CompletedProcess, start: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), proc.stderr
    return lines[0]


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


# ------------------------------------------------------------------ output directories


@pytest.mark.parametrize("case", ["under a file", "in /proc", "name too long", "png is a dir", ""])
def test_run_with_an_unusable_out_fails_before_flying(tmp_path, tiny, case):
    (tmp_path / "file").write_text("x")
    out = {
        "under a file": str(tmp_path / "file" / "sub"),
        "in /proc": "/proc/sitl-bridge-test/out",
        "name too long": str(tmp_path / ("d" * 300)),
        "png is a dir": str(tmp_path / "old"),
        "": "",
    }[case]
    if case == "png is a dir":
        (tmp_path / "old" / "trajectory.png").mkdir(parents=True)
    proc = _cli("run", str(tiny), "--out", out, "--workers", "1")
    _one_error_line(proc, "error: --out: ")
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.rglob("summary.json")) and not list(tmp_path.rglob("*.tmp"))
    assert not (ROOT / "summary.json").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_run_into_a_read_only_directory_fails_before_flying(tmp_path, tiny):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _one_error_line(_cli("run", str(tiny), "--out", str(ro / "out")), "error: --out: ")
    finally:
        ro.chmod(0o755)


def test_batch_with_a_run_file_that_is_a_directory_fails_before_flying(tmp_path, tiny):
    out = tmp_path / "b"
    (out / "runs" / "tiny_seed1_kinematic.json").mkdir(parents=True)
    proc = _cli("batch", str(tiny), "--seeds", "0:2", "--workers", "1", "--out", str(out))
    _one_error_line(proc, "error: --out: ")
    assert not (out / "batch.csv").exists()
    assert not (out / "runs" / "tiny_seed0_kinematic.json").exists()


def test_batch_out_empty_is_an_error(tmp_path, tiny):
    proc = _cli("batch", str(tiny), "--out", "")
    _one_error_line(proc, "error: --out: must not be empty")


def test_check_output_dir_leaves_nothing_behind(tmp_path):
    check_output_dir(tmp_path / "a" / "b", ["x.json", "runs/y.json"])
    assert list(tmp_path.iterdir()) == []


def test_files_appear_together_or_not_at_all(tmp_path):
    (tmp_path / "c.png").mkdir()  # the last file cannot be renamed into place
    with pytest.raises(OutputError):
        write_files_together(tmp_path, {"a.json": b"{}", "b.csv": b"x\n", "c.png": b"png"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png"]  # no a.json, no .tmp


def test_no_plot_into_an_old_directory_removes_its_png(tmp_path, tiny, capsys):
    out = tmp_path / "out"
    assert main(["run", str(tiny), "--out", str(out), "--workers", "1"]) == 0
    assert (out / "trajectory.png").exists()
    assert main(["run", str(tiny), "--out", str(out), "--workers", "1", "--no-plot"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]


# ------------------------------------------------------------------ batches


def _failing_run(fail_seeds: set[int], calls: list[int] | None = None):
    from sitl_bridge.runner import run as real

    def fake(spec, *args, **kw):
        if calls is not None:
            calls.append(spec.seed)
        if spec.seed in fail_seeds:  # what a CasADi failure looks like
            raise RuntimeError(".../casadi/core/function.cpp: Error in Function::call for 'nlp'")
        return real(spec, *args, **kw)

    return fake


def test_a_failing_run_is_a_row_and_the_others_survive(tmp_path, tiny, capsys, monkeypatch):
    monkeypatch.setattr(batch_mod, "run", _failing_run({4}))
    out = tmp_path / "b"
    argv = ["batch", str(tiny), "--seeds", "3:6", "--workers", "1", "--out", str(out)]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "--ray" not in captured.err
    assert captured.err.strip().splitlines() == [
        f"error: 1 of 3 runs failed (the error column of {out}/batch.csv says why)"
    ]
    assert "failed runs: 1" in captured.out
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert [r["seed"] for r in rows] == ["3", "4", "5"]
    assert rows[1]["error"].startswith("RuntimeError: ") and rows[1]["total_time_s"] == ""
    assert rows[0]["error"] == rows[2]["error"] == "" and rows[0]["all_engaged"] == "True"
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        "tiny_seed3_kinematic.json", "tiny_seed5_kinematic.json",
    ]  # fmt: skip


def test_rows_are_appended_as_runs_finish(tmp_path, tiny):
    from sitl_bridge.scenario import load_scenario

    sc = load_scenario(tiny)
    out = tmp_path / "b"
    seen: list[list[str]] = []

    def on_done(row):
        with (out / "batch.csv").open() as f:
            seen.append([r["seed"] for r in csv.DictReader(f)])
        assert (out / "runs" / f"tiny_seed{row.seed}_kinematic.json").exists()

    jobs = [BatchJob(RunSpec(sc.with_seed(s))) for s in (1, 2)]
    batch_mod.run_batch(jobs, out, 1, on_done=on_done)
    assert seen == [["1"], ["1", "2"]]


def test_resume_skips_the_runs_batch_csv_has(tmp_path, tiny, capsys, monkeypatch):
    out = tmp_path / "b"
    calls: list[int] = []
    monkeypatch.setattr(batch_mod, "run", _failing_run({4}, calls))
    base = ["batch", str(tiny), "--workers", "1", "--out", str(out)]
    assert main([*base, "--seeds", "3:5"]) == 1  # seed 4 fails
    monkeypatch.setattr(batch_mod, "run", _failing_run(set(), calls))
    calls.clear()
    assert main([*base, "--seeds", "3:6", "--resume"]) == 0
    assert calls == [4, 5]  # 3 was done; 4 had failed
    assert "runs: 3   all targets engaged: 3/3" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert [(r["seed"], r["error"]) for r in rows] == [("3", ""), ("4", ""), ("5", "")]


def test_resume_rejects_a_foreign_batch_csv(tmp_path, tiny, capsys):
    out = tmp_path / "b"
    out.mkdir()
    (out / "batch.csv").write_text("a,b\n1,2\n")
    assert main(["batch", str(tiny), "--out", str(out), "--resume", "--workers", "1"]) == 2
    assert capsys.readouterr().err.startswith("error: --resume: ")
    assert (out / "batch.csv").read_text() == "a,b\n1,2\n"


# ------------------------------------------------------------------ Ctrl-C


def _children(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return []


@pytest.mark.slow
@pytest.mark.parametrize(
    ("command", "how"),
    [("run", "SIGINT"), ("batch", "SIGINT"), ("run", "SIGTERM"), ("batch", "SIGTERM")],
)
def test_a_signal_ends_run_and_batch_with_one_line_and_no_half_written_file(
    tmp_path, tiny, command, how
):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) gives status 130,
    SIGTERM to the command alone (as ``kill`` or a service manager sends it) 143: one line on
    stderr, no traceback, workers gone, and nothing half-written (a run writes nothing; a batch
    keeps the complete rows and JSON of the runs that ended, and no temporary file)."""
    path = tmp_path / "far.yaml"
    path.write_text(FAR.replace("name: tiny", "name: far"))
    out = tmp_path / "out"
    argv = [command, str(path), "--workers", "2", "--out", str(out)]
    if command == "batch":
        argv = [command, str(tiny), str(path), "--seeds", "0:3", "--workers", "2", "--out",
                str(out), "--no-plot"]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", *argv], cwd=ROOT, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:  # the pool is up
        time.sleep(0.1)
    if command == "batch":  # the quick runs end first: their rows must survive
        csv_path = out / "batch.csv"
        while time.monotonic() < deadline and (
            not csv_path.exists() or len(csv_path.read_text().splitlines()) < 4
        ):
            time.sleep(0.1)
    time.sleep(1.0)  # flying
    assert proc.poll() is None, proc.communicate()
    workers = _children(proc.pid)
    t0 = time.monotonic()
    if how == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    took = time.monotonic() - t0
    print(f"{command} {how}: ended in {took:.2f} s")
    assert took < 10  # a guard against hangs (the issue asks for a second; printed above)
    assert proc.returncode == (130 if how == "SIGINT" else 143), err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("interrupted" if how == "SIGINT" else "stopped by SIGTERM")
    time.sleep(0.5)
    assert not [w for w in workers if Path(f"/proc/{w}").exists()]  # no worker left behind
    if command == "run":
        assert not out.exists()
        return
    temporaries = [p for p in out.rglob("*") if p.name.startswith(".") and p.name != LOCK_NAME]
    assert not temporaries  # no temporary file (the lock file stays: removing it would race)
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert {(r["scenario"], r["seed"]) for r in rows} == {("tiny", str(s)) for s in range(3)}
    assert all(not r["error"] and r["all_engaged"] == "True" for r in rows)
    for r in rows:  # each finished run's JSON is whole
        json.loads((out / batch_mod.run_file("tiny", int(r["seed"]), "kinematic")).read_text())


# ------------------------------------------------------------------ command-line input


@pytest.mark.parametrize(
    ("argv", "start"),
    [
        (["run", "{tiny}", "--workers", "100000"], "error: --workers: must be 1.."),
        (["batch", "{tiny}", "--workers", "100000"], "error: --workers: must be 1.."),
        (["batch", "{tiny}", "--seeds", "0:100000000"], "error: --seeds: at most 100000"),
        (["batch", "{tiny}", "{tiny}", "--seeds", "0:60000"], "error: --seeds: at most 100000"),
        (["batch", "{tiny}", "--seeds", ""], "error: --seeds: expected"),
        (["batch", "{tiny}", "--seeds", "0:99999999999"], "error: --seeds: seeds are 0.."),
        (["batch", "{tiny}", "{tiny}"], "error: {tiny}: given twice"),
        (["run", "{tiny}", "--out", ""], "error: --out: must not be empty"),
        (["solve", "--pose", "0,0,90,135", "--target", "1e308,1e308"], "error: --target: "),
        (["solve", "--pose", "2.1e9,0,90,135", "--target", "0,0"], "error: --pose: "),
        (["identify"], "error: identify: which airframe?"),
        (
            [
                "solve",
                "--pose",
                "0,0,90,135",
                "--target",
                "9000,0",
                "--problem",
                "2",
                "--time-s",
                "1e308",
            ],
            "error: --time-s: ",
        ),
        (
            [
                "solve",
                "--pose",
                "0,0,90,135",
                "--target",
                "9000,0",
                "--problem",
                "3",
                "--radius-m",
                "1e308",
            ],
            "error: --radius-m: ",
        ),
    ],
)
@pytest.mark.slow
def test_command_line_nonsense_is_one_error_line(tmp_path, tiny, argv, start):
    argv = [a.replace("{tiny}", str(tiny)) for a in argv]
    out = tmp_path / "never"
    if argv[0] == "batch" and "--out" not in argv:
        argv += ["--out", str(out)]
    line = _one_error_line(_cli(*argv, timeout=30), start.replace("{tiny}", str(tiny)))
    assert "options" not in line  # identify used to say its options were required
    assert not out.exists()


def test_solve_prints_strict_json(capsys):
    assert main(["solve", "--pose", "0,0,90,135", "--target", "499000,0"]) == 0

    def no_constants(name: str):
        raise AssertionError(f"not JSON: {name}")

    out = json.loads(capsys.readouterr().out, parse_constant=no_constants)
    assert out["status"] == "optimal"


def test_an_interrupt_a_solver_reports_as_its_error_still_ends_the_batch(tmp_path, tiny):
    """CasADi turns a Ctrl-C during a solve into a RuntimeError; the batch must not record it
    as a failing run and go on. (The fake run stands for a solve that swallows the signal.)"""
    from sitl_bridge import signals
    from sitl_bridge.scenario import load_scenario

    def swallowing_run(spec, *args, **kw):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        except KeyboardInterrupt:
            raise RuntimeError("Error in Function::call for 'solver': KeyboardInterrupt") from None
        raise AssertionError("no SIGINT")

    old = signal.getsignal(signal.SIGINT)
    old_term = signal.getsignal(signal.SIGTERM)
    try:
        # as in a command's own process, whose handlers are Python's defaults (the suite's
        # conftest installs its own, which watch_signals would rightly leave in place)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signals.watch_signals()
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(batch_mod, "run", swallowing_run)
            with pytest.raises(KeyboardInterrupt):
                batch_mod.run_one(BatchJob(RunSpec(load_scenario(tiny))))
    finally:
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
