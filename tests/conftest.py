"""The suite uses the project's own pytest plugin (sitl_run, loaded from the package's pytest11
entry point) and pytest's pytester to check the plugin from the outside.

A SIGINT or SIGTERM sent to pytest ends the run: it does not fail the test in flight. The
commands under test turn a signal into their own exit status (130 or 143) when they find
Python's default handlers; this file installs its own, which they leave in place, and ends
the session (pytest's "Interrupted") however the test in flight took the signal."""

import signal
import threading
from pathlib import Path

import pytest

pytest_plugins = ("pytester",)

_stopped_by: int | None = None


def _stop(signum: int, frame: object) -> None:
    global _stopped_by
    _stopped_by = signum
    raise KeyboardInterrupt


def pytest_configure(config: pytest.Config) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    if _stopped_by is not None:
        raise KeyboardInterrupt(f"stopped by {signal.Signals(_stopped_by).name}")
    return report


@pytest.fixture(scope="session")
def small_scenario():
    """:data:`scenario_texts.SMALL` parsed (a frozen record: one for the session)."""
    from scenario_texts import SMALL  # here: this file is also copied alone (test_suite_signals)

    from sitl_bridge.scenario import parse_scenario

    return parse_scenario(SMALL, "small")


@pytest.fixture
def small_yaml(tmp_path: Path) -> Path:
    """:data:`scenario_texts.SMALL` written to ``tmp_path/small.yaml``."""
    from scenario_texts import SMALL

    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    return path
