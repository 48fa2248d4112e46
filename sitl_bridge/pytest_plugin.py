"""pytest plugin (installed with the package, entry point ``pytest11``): fly scenarios from a
user's own test suite and check that engagements stay simultaneous.

    def test_my_fleet(sitl_run):
        result = sitl_run("scenarios/my.yaml", backend="jsbsim")
        assert result.all_engaged
        assert result.max_spread_s <= 0.05 and result.max_miss_m <= 30.0

``sitl_run(scenario_path, backend="kinematic", link=None, seed=None, **options)`` flies the
scenario to its end and returns a :class:`SitlResult`; ``options`` go to
:func:`sitl_bridge.runner.run` (``link_options``, ``realtime``, ``record_every_s``). The
command-line option ``--sitl-backend kinematic|jsbsim`` switches every such run of a suite to
that backend (its default link with it, unless a test names one)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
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
    group = parser.getgroup("sitl-bridge")
    group.addoption(
        "--sitl-backend",
        choices=("kinematic", "jsbsim"),
        default=None,
        help="fly every sitl_run of the suite on this backend",
    )


def fly(
    scenario_path: str | os.PathLike[str],
    backend: str = "kinematic",
    link: str | None = None,
    seed: int | None = None,
    **options: Any,
) -> SitlResult:
    """One run, as the ``sitl_run`` fixture does it (usable without pytest too)."""
    from sitl_bridge.report import summary
    from sitl_bridge.runner import run
    from sitl_bridge.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    if seed is not None:
        scenario = scenario.with_seed(seed)
    result = run(scenario, backend, link=link, **options)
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
    """``sitl_run(scenario_path, backend="kinematic", link=None, seed=None, **options)``."""
    forced = request.config.getoption("--sitl-backend", default=None)

    def _run(
        scenario_path: str | os.PathLike[str],
        backend: str = "kinematic",
        link: str | None = None,
        seed: int | None = None,
        **options: Any,
    ) -> SitlResult:
        return fly(scenario_path, forced or backend, link, seed, **options)

    return _run
