"""A signal to pytest ends the run; it does not fail the test in flight (tests/conftest.py).

Checked from the outside: an inner pytest session with this suite's conftest runs a test that,
like an in-process command under test, takes the signal and turns it into its own status."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

INNER = """
import time
from pathlib import Path

def test_a_command_that_turns_the_signal_into_its_status():
    Path("started").write_text("1")
    try:
        time.sleep(30)
        status = 0
    except KeyboardInterrupt:
        status = 143  # as `run` and `batch` answer a SIGTERM
    assert status == 0

def test_never_reached():
    pass
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_run_without_failing_the_test_in_flight(tmp_path, sig):
    shutil.copy(HERE.parent / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_inner.py").write_text(INNER)
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_inner.py"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60  # a guard against a hang, not a timing
        while not (tmp_path / "started").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()
            time.sleep(0.05)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    text = out.decode()
    assert proc.returncode == pytest.ExitCode.INTERRUPTED, text
    assert f"stopped by {sig.name}" in text, text
    assert "failed" not in text and "passed" not in text, text
