"""Issue 17 B and 21 (6): every output through one helper (no link followed, only regular files
replaced, nothing half-written on a full disk), FIFOs that do not hang, one batch at a time in
a directory (a real flock across two processes), resume keyed by the scenario file and every
setting, with its rows checked, and a batch's summary read back from what it wrote. Real files,
FIFOs, symbolic links and a real full filesystem (a 64 KiB tmpfs, which needs root: those tests
are skipped, saying so, where mounting is not allowed)."""

from __future__ import annotations

import csv
import json
import os
import re
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scenario_texts import PAIR, TINY
from test_outputs import _one_error_line

import sitl_bridge.batch as batch_mod
from sitl_bridge.cli import main
from sitl_bridge.outputs import (
    LOCK_NAME,
    AtomicFile,
    DirectoryLockedError,
    OutputError,
    append_regular,
    lock_directory,
    write_atomic,
    write_files_together,
)

ROOT = Path(__file__).resolve().parents[2]
MID = TINY.replace("x_m: 3000", "x_m: 40000")  # about 300 s simulated, a second or more


def _cli(*argv: str, timeout: float = 60, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", *map(str, argv)],
        capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env,
    )  # fmt: skip


def _error_line(proc: subprocess.CompletedProcess) -> str:
    return _one_error_line(proc, "error: ")


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


@pytest.fixture
def victim(tmp_path) -> Path:
    """A file elsewhere that no output may overwrite."""
    path = tmp_path / "elsewhere" / "precious.txt"
    path.parent.mkdir()
    path.write_text("precious\n")
    return path


@pytest.fixture
def full_fs(tmp_path):
    """A real 64 KiB filesystem (tmpfs), filled to the last block by the test."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def _leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".") and p.name != LOCK_NAME)


# ------------------------------------------------------------------ the helper


@pytest.mark.parametrize("kind", ["fifo", "directory", "symlink", "device"])
def test_a_destination_that_is_not_a_regular_file_is_refused_and_left_alone(tmp_path, victim, kind):
    dest = tmp_path / "out.bin"
    if kind == "fifo":
        os.mkfifo(dest)
    elif kind == "directory":
        dest.mkdir()
    elif kind == "symlink":
        dest.symlink_to(victim)
    else:
        dest = Path(os.devnull)
    before = os.lstat(dest)
    with pytest.raises(OutputError, match="exists and is a"):
        write_atomic(dest, b"data")
    after = os.lstat(dest)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode)
    assert victim.read_text() == "precious\n"
    if kind != "device":
        assert _leftovers(tmp_path) == []


def test_temporaries_are_unpredictable_and_a_planted_link_is_not_followed(tmp_path, victim):
    """The old code wrote `.NAME.tmp` through whatever was there: a link to a file elsewhere
    overwrote that file."""
    for name in (".summary.json.tmp", ".trajectory.csv.tmp", ".trajectory.png.tmp"):
        (tmp_path / name).symlink_to(victim)
    write_files_together(tmp_path, {"summary.json": b"{}", "trajectory.csv": b"a\n",
                                    "trajectory.png": b"png"})  # fmt: skip
    assert victim.read_text() == "precious\n"
    assert (tmp_path / "summary.json").read_bytes() == b"{}"
    assert all((tmp_path / n).is_symlink() for n in (".summary.json.tmp",))  # untouched


def test_outputs_get_an_ordinary_files_mode_not_mkstemps(tmp_path):
    old = os.umask(0o027)
    try:
        write_atomic(tmp_path / "a.json", b"{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.json").st_mode) == 0o640  # 0o666 & ~umask


def test_append_does_not_block_on_a_fifo_nor_follow_a_link(tmp_path, victim):
    fifo = tmp_path / "batch.csv"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    with pytest.raises(OutputError, match="FIFO"):
        append_regular(fifo)
    assert time.monotonic() - t0 < 5  # a hang guard: opening a FIFO to write blocks forever
    link = tmp_path / "link.csv"
    link.symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        append_regular(link)
    assert victim.read_text() == "precious\n"


def test_a_full_disk_at_close_leaves_no_temporary_file(full_fs):
    """The last buffer is written only when the file is closed: that is where a full disk
    shows, after every write() succeeded (the old tlog writer lost its abort there)."""
    f = AtomicFile(full_fs / "run.tlog", buffering=1 << 20)
    f.write(b"x" * 200_000)  # in the buffer: no error yet
    with pytest.raises(OutputError, match="No space left on device"):
        f.commit()
    assert list(full_fs.iterdir()) == []
    with pytest.raises(OutputError, match="No space left on device"):
        write_atomic(full_fs / "big.json", b"y" * 200_000)
    assert list(full_fs.iterdir()) == []


def test_the_tlog_on_a_full_disk_is_an_error_and_absent(full_fs):
    from sitl_bridge.mavlink.codec import TlogWriter

    w = TlogWriter(full_fs / "run.tlog")
    frame = bytes([0xFE, 9]) + bytes(6 + 9 + 2)  # a MAVLink 1 frame, 17 bytes
    for k in range(10_000):  # 250 KB of stamped frames, all in the buffer
        w.write(k * 0.01, frame)
    with pytest.raises(OutputError, match="No space left on device"):
        w.close()
    assert list(full_fs.iterdir()) == []


# ------------------------------------------------------------------ commands


def test_run_tlog_onto_a_full_disk_is_one_error_and_leaves_nothing(full_fs, tmp_path, tiny):
    """The old writer's close() failed before its rename and left a partial temporary file."""
    (full_fs / "filler").write_bytes(b"z" * 60_000)  # the tiny run's tlog: 38.6 KB measured
    out = tmp_path / "o"
    proc = _cli("run", tiny, "--link", "mavlink", "--tlog", full_fs / "run.tlog", "--out", out,
                "--no-plot")  # fmt: skip
    line = _error_line(proc)
    assert line.startswith(f"error: --tlog: cannot write {full_fs / 'run.tlog'}: No space left")
    assert [p.name for p in full_fs.iterdir()] == ["filler"]
    assert not out.exists()


def test_scenario_random_out_on_a_full_or_read_only_location(full_fs, tmp_path):
    (full_fs / "filler").write_bytes(b"z" * 60_000)
    big = ["scenario", "random", "--vehicles", "250", "--targets", "50", "--seed", "1"]
    line = _error_line(_cli(*big, "--out", full_fs / "s.yaml"))
    assert line.startswith("error: --out: cannot write ") and "No space left" in line
    assert sorted(p.name for p in full_fs.iterdir()) == ["filler"]  # no 0-byte temporary
    subprocess.run(["mount", "-o", "remount,ro", str(full_fs)], check=True)
    line = _error_line(_cli(*big, "--out", full_fs / "s.yaml"))
    assert "Read-only file system" in line
    ok = _cli("scenario", "random", "--vehicles", "2", "--targets", "1", "--out",
              tmp_path / "fine.yaml")  # fmt: skip
    assert ok.returncode == 0 and (tmp_path / "fine.yaml").read_text().count("\nname: ") == 1


@pytest.mark.parametrize("what", ["fifo", "link"])
def test_scenario_random_out_onto_a_fifo_or_a_link(tmp_path, victim, what):
    dest = tmp_path / "s.yaml"
    if what == "fifo":
        os.mkfifo(dest)
    else:
        (tmp_path / ".s.yaml.tmp").symlink_to(victim)  # the old temporary name
    proc = _cli("scenario", "random", "--vehicles", "2", "--targets", "1", "--out", dest,
                timeout=30)  # fmt: skip
    if what == "fifo":
        assert "is a FIFO" in _error_line(proc) and stat.S_ISFIFO(os.lstat(dest).st_mode)
    else:
        assert proc.returncode == 0 and dest.read_text().count("\nname: ") == 1
    assert victim.read_text() == "precious\n"


@pytest.mark.parametrize("target", ["fifo", "devnull", "directory"])
def test_run_and_serve_tlog_that_is_not_a_regular_file_fail_before_flying(tmp_path, tiny, target):
    dest = {"fifo": tmp_path / "t.tlog", "devnull": Path(os.devnull), "directory": tmp_path}[target]
    if target == "fifo":
        os.mkfifo(dest)
    run = _cli("run", tiny, "--link", "mavlink", "--tlog", dest, "--out", tmp_path / "o",
               timeout=30)  # fmt: skip
    assert _error_line(run).startswith("error: --tlog: ")
    assert not (tmp_path / "o").exists()
    t0 = time.monotonic()
    serve = _cli("serve", tiny, "--backend", "kinematic", "--tlog", dest, "--base-port", "0",
                 "--max-time-s", "5", timeout=30)  # fmt: skip
    assert _error_line(serve).startswith("error: --tlog: ")
    assert "serving" not in serve.stdout  # refused before the vehicles were served
    assert time.monotonic() - t0 < 20  # a hang guard
    if target != "directory":
        assert not stat.S_ISREG(os.lstat(dest).st_mode)  # still a FIFO / the device


@pytest.mark.parametrize("resume", [False, True])
def test_a_fifo_batch_csv_is_refused_not_waited_on(tmp_path, tiny, resume):
    out = tmp_path / "b"
    out.mkdir()
    os.mkfifo(out / "batch.csv")
    argv = ["batch", tiny, "--workers", "1", "--out", out, "--no-plot"]
    line = _error_line(_cli(*argv, *(["--resume"] if resume else []), timeout=30))
    assert "FIFO" in line
    assert stat.S_ISFIFO(os.lstat(out / "batch.csv").st_mode)


def test_a_linked_batch_csv_or_run_file_temporary_overwrites_nothing(
    tmp_path, tiny, victim, capsys
):
    out = tmp_path / "b"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / ".tiny_seed0_kinematic.json.tmp").symlink_to(victim)
    assert main(["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot",
                 "--seeds", "0"]) == 0  # fmt: skip
    assert json.loads((out / "runs" / "tiny_seed0_kinematic.json").read_text())["seed"] == 0
    assert victim.read_text() == "precious\n"
    capsys.readouterr()
    other = tmp_path / "c"
    other.mkdir()
    (other / "batch.csv").symlink_to(victim)
    assert main(["batch", str(tiny), "--workers", "1", "--out", str(other), "--force"]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "precious\n"


# ------------------------------------------------------------------ one batch at a time


def test_a_second_process_into_a_locked_directory_gets_one_clear_error(tmp_path, tiny):
    out = tmp_path / "b"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time\nfrom sitl_bridge.outputs import lock_directory\n"
         "with lock_directory(sys.argv[1], 'batch'):\n    print('held', flush=True)\n"
         "    time.sleep(60)\n", str(out)],
        stdout=subprocess.PIPE, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        line = _error_line(_cli("batch", tiny, "--workers", "1", "--out", out))
        assert f"in use by another batch (pid {holder.pid})" in line
        assert not (out / "batch.csv").exists()
        with pytest.raises(DirectoryLockedError), lock_directory(out):
            pass
    finally:
        holder.kill()
        holder.wait()
    with lock_directory(out):  # free once the holder has gone, however it ended
        pass


@pytest.mark.slow
def test_two_batches_into_one_out_the_second_is_refused_and_the_first_keeps_its_rows(
    tmp_path,
):
    far = tmp_path / "far.yaml"
    far.write_text(MID)
    out = tmp_path / "b"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "batch", str(far), "--seeds", "1:3",
         "--workers", "1", "--out", str(out), "--no-plot"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env,
    )  # fmt: skip
    try:
        lock = out / LOCK_NAME
        deadline = time.monotonic() + 60
        while not (lock.exists() and lock.read_text().strip()):
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.05)
        second = _cli("batch", far, "--seeds", "5:7", "--workers", "1", "--out", out)
        assert "in use by another batch" in _error_line(second)
        _, err = first.communicate(timeout=300)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert [r["seed"] for r in rows] == ["1", "2"]


# ------------------------------------------------------------------ a batch directory


def _counting_run(calls: list[tuple[int, str]]):
    from sitl_bridge.runner import run as real

    def counting(spec, *args, **kw):
        calls.append((spec.seed, spec.link))
        return real(spec, *args, **kw)

    return counting


def test_a_batch_into_a_directory_that_holds_one_needs_resume_or_force(
    tmp_path, tiny, capsys, monkeypatch
):
    out = tmp_path / "b"
    base = ["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot"]
    assert main([*base, "--seeds", "1:4"]) == 0
    capsys.readouterr()
    assert main([*base, "--seeds", "1:2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: --out: {out} already holds a batch (batch.csv, 3 run files)")
    assert "--resume" in err and "--force" in err
    assert len(list(csv.DictReader((out / "batch.csv").open()))) == 3  # untouched
    assert main([*base, "--seeds", "1:2", "--force"]) == 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["tiny_seed1_kinematic.json"]
    assert [r["seed"] for r in csv.DictReader((out / "batch.csv").open())] == ["1"]


def test_resume_reruns_rows_of_other_settings_or_another_scenario_file_and_says_so(
    tmp_path, tiny, capsys, monkeypatch
):
    calls: list[tuple[int, str]] = []
    monkeypatch.setattr(batch_mod, "run", _counting_run(calls))
    out = tmp_path / "b"
    base = ["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot", "--seeds", "1:3"]
    assert main(base) == 0
    assert main([*base, "--resume"]) == 0  # the same batch: nothing to run
    assert calls == [(1, "direct"), (2, "direct")]
    capsys.readouterr()
    calls.clear()
    assert main([*base, "--resume", "--link", "mavlink", "--latency-s", "0"]) == 0
    assert calls == [(1, "mavlink"), (2, "mavlink")]
    err = capsys.readouterr().err
    assert "resume: running tiny seed 1 (kinematic) again: its scenario file or settings" in err
    rows = list(csv.DictReader((out / "batch.csv").open()))
    assert [(r["seed"], r["link"]) for r in rows] == [("1", "mavlink"), ("2", "mavlink")]
    calls.clear()
    for changed in (["--latency-s", "0.01"], ["--impair", "loss=0.01"]):
        assert main([*base, "--resume", "--link", "mavlink", *changed]) == 0
        assert len(calls) == 2, changed  # every setting is in the key
        calls.clear()
    tiny.write_text(TINY + "# the file changed\n")  # same scenario, other bytes
    assert main([*base, "--resume", "--link", "mavlink", "--impair", "loss=0.01"]) == 0
    assert len(calls) == 2


@pytest.mark.parametrize("column,value", [("total_time_s", "nan"), ("max_miss_m", "inf"),
                                          ("all_engaged", "maybe"), ("engaged", "-1"),
                                          ("worst_spread_s", "junk")])  # fmt: skip
def test_resume_reruns_corrupt_rows_saying_which_and_prints_no_nan(
    tmp_path, tiny, capsys, monkeypatch, column, value
):
    calls: list[tuple[int, str]] = []
    monkeypatch.setattr(batch_mod, "run", _counting_run(calls))
    out = tmp_path / "b"
    base = ["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot", "--seeds", "1:3"]
    assert main(base) == 0
    path = out / "batch.csv"
    rows = list(csv.DictReader(path.open()))
    rows[1][column] = value
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    capsys.readouterr()
    calls.clear()
    assert main([*base, "--resume"]) == 0
    assert calls == [(2, "direct")]
    captured = capsys.readouterr()
    assert f"resume: running tiny seed 2 (kinematic) again: {column}: {value!r}" in captured.err
    assert "nan" not in captured.out and "inf" not in captured.out
    again = list(csv.DictReader(path.open()))
    assert again[1][column] not in ("nan", "inf", "maybe", "-1", "junk")


def test_resume_reruns_a_row_whose_run_file_is_gone(tmp_path, tiny, capsys, monkeypatch):
    calls: list[tuple[int, str]] = []
    monkeypatch.setattr(batch_mod, "run", _counting_run(calls))
    out = tmp_path / "b"
    base = ["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot", "--seeds", "1:3"]
    assert main(base) == 0
    (out / "runs" / "tiny_seed1_kinematic.json").unlink()
    calls.clear()
    capsys.readouterr()
    assert main([*base, "--resume"]) == 0
    assert calls == [(1, "direct")]
    assert "runs/tiny_seed1_kinematic.json is missing" in capsys.readouterr().err


def test_after_resume_the_summary_counts_every_engagement_from_the_run_files(tmp_path, capsys):
    """Two targets a run: the summary after --resume counts both of every kept run (the old
    code counted a kept run by its worst spread only), and batch.png's title every run."""
    two = tmp_path / "two.yaml"
    two.write_text(PAIR.replace("required: 2", "required: 1") + "  - {id: 2, x_m: 6000, y_m: "
                   "-3000, required: 1}\n")  # fmt: skip
    out = tmp_path / "b"
    base = ["batch", str(two), "--workers", "1", "--out", str(out)]
    assert main([*base, "--seeds", "1:3"]) == 0
    first = capsys.readouterr().out
    assert main([*base, "--seeds", "1:4", "--resume"]) == 0
    resumed = capsys.readouterr().out
    n_first = int(re.search(r"spread \((\d+) engagements\)", first).group(1))
    n_resumed = int(re.search(r"spread \((\d+) engagements\)", resumed).group(1))
    assert n_first == 4 and n_resumed == 6  # 2 targets x 2 runs, then x 3 (1 kept x 2 + ...)
    assert resumed.startswith("runs: 3 ")
    rows = batch_mod.load_results(out, _jobs(two, range(1, 4)))
    assert [len(r.spreads_s) for r in rows] == [2, 2, 2]


def _jobs(path: Path, seeds) -> list:
    from sitl_bridge.runspec import BatchJob, RunSpec

    return [BatchJob(RunSpec.from_file(path, seed=s)) for s in seeds]


def test_batch_csv_numbers_are_rounded(tmp_path, tiny, capsys):
    out = tmp_path / "b"
    assert main(["batch", str(tiny), "--workers", "1", "--out", str(out), "--no-plot",
                 "--seeds", "1:3"]) == 0  # fmt: skip
    text = (out / "batch.csv").read_text()
    long = re.findall(r"\d+\.\d{7,}", text)
    assert not long, long  # e.g. 172.45000000000496 before
    (row, _) = list(csv.DictReader(text.splitlines())), None
    assert float(row[0]["end_time_s"]) > 0


def test_run_and_batch_outputs_that_are_fifos_fail_before_flying(tmp_path, tiny, capsys):
    out = tmp_path / "o"
    out.mkdir()
    os.mkfifo(out / "trajectory.csv")
    t0 = time.monotonic()
    assert main(["run", str(tiny), "--out", str(out), "--workers", "1"]) == 2
    assert "trajectory.csv exists and is a FIFO" in capsys.readouterr().err
    b = tmp_path / "b"
    (b / "runs").mkdir(parents=True)
    os.mkfifo(b / "runs" / "tiny_seed0_kinematic.json")
    assert main(["batch", str(tiny), "--seeds", "0", "--out", str(b), "--workers", "1"]) == 2
    assert "tiny_seed0_kinematic.json exists and is a FIFO" in capsys.readouterr().err
    assert time.monotonic() - t0 < 30  # a hang guard
    assert not (b / "batch.csv").exists()
