"""pytest plugin (installed with the package, entry point ``pytest11``): fly scenarios from a
user's own test suite and check that engagements stay simultaneous.

    def test_my_fleet(sitl_run):
        result = sitl_run("my.yaml", backend="jsbsim")  # my.yaml beside this test file
        assert result.all_engaged
        assert result.max_spread_s <= 0.05 and result.max_miss_m <= 30.0

``sitl_run(scenario_path, backend="kinematic", link=None, seed=None, *, latency_s=None,
impair=None, jitter=False, realtime=None, record_every_s=0.5, charge_compute=False)`` flies
the scenario to its end and returns a :class:`SitlResult`:

- ``scenario_path``: a relative path is taken from the folder of the test file that asks for
  the fixture (as ``request.path.parent``), wherever pytest runs from; an absolute one as it is;
- ``backend``: ``kinematic`` or ``jsbsim``; ``link``: ``direct`` or ``mavlink`` (None: the
  backend's default, mavlink on jsbsim); ``seed``: replaces the file's;
- ``latency_s``: seconds each way on either link (None: 0.05 on mavlink, 0 on direct);
  ``impair``: what the link does to what it carries (mavlink: datagrams; direct: telemetry
  samples and setpoint batches), ``"loss=0.1,dup=0.05,reorder=0.05,delay=0.02,jitter=0.01"``
  (any subset) or an ``ImpairSpec``; ``jitter``: move every start
  by the seed as ``batch --jitter`` does; ``realtime``: follow the wall clock at this factor
  (0.01..1000; None: lockstep); ``record_every_s``: trajectory rows; ``charge_compute``:
  setpoints take effect after the decision's wall time.

Every setting is checked once, by :class:`~sitl_bridge.runspec.RunSpec`, with the bounds the
command line has: a bad one (``realtime=0``, ``latency_s=float("nan")``) raises
:class:`~sitl_bridge.runspec.RunSpecError` naming it and its range, before anything flies.

Every test that uses the fixture gets the ``sitl`` marker (``pytest -m "not sitl"`` leaves
them out). The command-line option ``--sitl-backend kinematic|jsbsim`` switches every such run
of a suite to that backend (its default link with it, unless a test names one)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest


@dataclass(frozen=True)
class SitlResult:
    """What a test checks of a run (from the referee's ground truth), with the whole
    ``summary.json`` dict and the run itself."""

    all_engaged: bool
    max_spread_s: float | None  # over engaged attempts; None when nothing was engaged
    max_miss_m: float | None
    total_time_s: float | None
    engagements: list[dict[str, Any]]
    summary: dict[str, Any]
    run: Any  # sitl_bridge.runner.RunResult


def pytest_addoption(parser: pytest.Parser) -> None:
    from sitl_bridge.world.backends import BACKENDS

    group = parser.getgroup("sitl-bridge")
    group.addoption(
        "--sitl-backend",
        choices=BACKENDS,
        default=None,
        help="fly every sitl_run of the suite on this backend",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "sitl: flies a scenario through the sitl_run fixture (sitl-bridge)"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if "sitl_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.sitl)


def fly(
    scenario_path: str | os.PathLike[str],
    backend: str = "kinematic",
    link: str | None = None,
    seed: int | None = None,
    *,
    latency_s: float | None = None,
    impair: Any = None,
    jitter: bool = False,
    realtime: float | None = None,
    record_every_s: float = 0.5,
    charge_compute: bool = False,
    base_dir: str | os.PathLike[str] | None = None,
) -> SitlResult:
    """One run, as the ``sitl_run`` fixture does it (usable without pytest too): a relative
    ``scenario_path`` is taken from ``base_dir`` (None: the working directory)."""
    from sitl_bridge.report import summary
    from sitl_bridge.runner import run
    from sitl_bridge.runspec import RunSpec

    path = Path(scenario_path)
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
        if not path.exists() and Path(scenario_path).exists():  # the working directory's
            raise FileNotFoundError(
                f"sitl_run: {path} does not exist: a relative path is taken from the test "
                f"file's folder ({base_dir}); {scenario_path} is one from the working "
                "directory: give it from the test file's folder (or an absolute path)"
            )
    spec = RunSpec.from_file(
        path, seed=seed, backend=backend, link=link, latency_s=latency_s, impair=impair,
        jitter=jitter, realtime=realtime, record_every_s=record_every_s,
        charge_compute=charge_compute,
    )  # fmt: skip
    result = run(spec)
    engaged = [a for a in result.attempts if a.engaged]
    summ = summary(result)
    return SitlResult(
        result.all_engaged,
        max((a.spread_s for a in engaged), default=None),
        max((d for a in engaged for _, d in a.miss_m), default=None),
        result.total_time_s,
        summ["engagements"],
        summ,
        result,
    )


@pytest.fixture
def sitl_run(request: pytest.FixtureRequest) -> Callable[..., SitlResult]:
    """``sitl_run(scenario_path, backend="kinematic", link=None, seed=None, *, latency_s=None,
    impair=None, jitter=False, realtime=None, record_every_s=0.5, charge_compute=False)``: a
    relative ``scenario_path`` is taken from this test file's folder."""
    forced = request.config.getoption("--sitl-backend", default=None)
    here = Path(request.path).parent

    def _run(
        scenario_path: str | os.PathLike[str],
        backend: str = "kinematic",
        link: str | None = None,
        seed: int | None = None,
        **settings: Any,
    ) -> SitlResult:
        return fly(scenario_path, forced or backend, link, seed, base_dir=here, **settings)

    return _run
