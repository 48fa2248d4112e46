"""One run, described once: :class:`RunSpec` (scenario, backend, link, seed and every link and
run setting), validated in its constructor, and :class:`BatchJob` (a spec and where its
results go). ``sitl-bridge run`` and ``batch``, the pytest plugin and the runner build one;
nothing else checks these numbers.

Every number that reaches a run has its bounds in :data:`BOUNDS`, checked by
:func:`check_number` wherever it enters (command line, plugin, batch, API); a bad one is a
:class:`RunSpecError` naming the setting and what it accepts. A spec's :attr:`RunSpec.key` is a
hash of the scenario file's bytes and of every setting that changes the run: a batch row
carries it, and ``--resume`` keeps a row only when its key is the job's."""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any

from sitl_bridge.impair import LIMITS as IMPAIR_LIMITS
from sitl_bridge.impair import ImpairSpec

if TYPE_CHECKING:
    from sitl_bridge.scenario import Scenario

LINKS = ("direct", "mavlink")
DEFAULT_LATENCY_S = 0.05  # each way, on the mavlink link
DEFAULT_RECORD_EVERY_S = 0.5


class RunSpecError(ValueError):
    """A run setting out of its bounds: ``key`` (the setting's name) and ``reason``."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason

    def as_option(self) -> str:
        """The message with the setting as its command-line option (``--latency-s: ...``)."""
        name = self.key.split(".")[0]
        return f"--{name.replace('_', '-')}: {self.reason}" + (
            "" if "." not in self.key else f" ({self.key})"
        )


@dataclass(frozen=True)
class Bound:
    """A closed range ``low..high`` (``low_open``: ``low`` itself excluded) of a finite
    number, and what the number is."""

    low: float
    high: float
    what: str
    low_open: bool = False

    def text(self) -> str:
        lo = f"> {self.low:g} and at most {self.high:g}" if self.low_open else (
            f"in {self.low:g}..{self.high:g}")  # fmt: skip
        return f"{self.what}: a number {lo}"


MAX_TIME_S = 86_400.0  # one day of simulated time
# the scenario's own limits (sitl_bridge.scenario: MAX_RADIUS_M, MAX_N_P, MAX_P), for the
# numbers that reach a problem from the command line (solve);
# tests/integration/test_cli.py checks they agree
MAX_RADIUS_M = 100_000.0
MAX_N_P = 20
MAX_P = 50
BOUNDS: dict[str, Bound] = {
    # 0.01: a hundred wall seconds per simulated second, already slow motion; below it a run
    # never visibly moves (1e-9 would take 30 years for one second)
    "realtime": Bound(0.01, 1000.0, "simulated seconds per wall second"),
    "latency_s": Bound(0.0, 10.0, "seconds each way"),
    "record_every_s": Bound(0.001, 3600.0, "simulated seconds between trajectory rows"),
    "discover_timeout_s": Bound(0.1, 3600.0, "wall seconds to wait for the vehicles"),
    "max_time_s": Bound(0.0, MAX_TIME_S, "simulated seconds", low_open=True),
    "heartbeat_timeout_s": Bound(0.1, 600.0, "simulated seconds"),
    **{f"impair.{k}": Bound(low, high, what) for k, (low, high, what) in IMPAIR_LIMITS.items()},
    "heading_deg": Bound(-360.0, 360.0, "compass degrees"),
    "time_s": Bound(0.0, MAX_TIME_S, "terminal time of problem 2, seconds", low_open=True),
    "radius_m": Bound(0.0, MAX_RADIUS_M, "loiter radius of problem 3, metres", low_open=True),
    "n_p": Bound(1, MAX_N_P, "pieces of the paper formulation"),
    "p": Bound(1, MAX_P, "integration steps a piece"),
}
MAX_ALTITUDES = 12  # identify --altitudes: each one is a set of flights of several minutes


def check_number(key: str, value: Any, bound: str | None = None) -> float:
    """``value`` as a float when it is a finite number within ``BOUNDS[bound or key]``;
    :class:`RunSpecError` naming ``key`` otherwise (nan, inf, a string, a bool)."""
    b = BOUNDS[bound or key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RunSpecError(key, f"{b.text()}, got {value!r}")
    x = float(value)
    ok = math.isfinite(x) and (x > b.low if b.low_open else x >= b.low) and x <= b.high
    if not ok:
        raise RunSpecError(key, f"{b.text()}, got {value!r}")
    return x


def check_altitudes(values: Any) -> tuple[float, ...]:
    """``identify --altitudes``: 1..:data:`MAX_ALTITUDES` of them (each value's range is the
    identification's own check, by the airframe)."""
    alts = tuple(values)
    if not 1 <= len(alts) <= MAX_ALTITUDES:
        raise RunSpecError("altitudes", f"1..{MAX_ALTITUDES} altitudes (each takes minutes to "
                                        f"fly), got {len(alts)}")  # fmt: skip
    return alts


def default_link(backend: str) -> str:
    """``mavlink`` on JSBSim (the project's purpose: real aircraft, real link), ``direct`` on the
    kinematic backend."""
    from sitl_bridge.world.backends import default_link as of  # here: stays light to import

    return of(backend)


_LINK_EXTRAS = ("lockstep", "heartbeat_timeout_s", "base_port", "outages")


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run, validated at construction (:class:`RunSpecError`).

    ``link`` and ``latency_s`` None are resolved to the backend's default link and its
    default latency (:data:`DEFAULT_LATENCY_S` on ``mavlink``, 0 on ``direct``). ``impair``:
    an :class:`~sitl_bridge.impair.ImpairSpec` or its text (either link; none by default).
    ``jitter``: the scenario's starts were moved by the seed (recorded, it is part of the
    key). ``realtime``: follow the wall clock at this factor (None: lockstep). ``gcs``,
    ``tlog``, ``allow_sysids``, ``signing_key`` and ``link_extra`` (``lockstep``,
    ``heartbeat_timeout_s``, ``base_port``, ``outages``) go to the MAVLink link only.
    ``scenario_sha256``: of the file's bytes (empty when the scenario was not read from a file)."""

    scenario: Scenario
    backend: str = "kinematic"
    link: str | None = None
    latency_s: float | None = None
    impair: ImpairSpec | str | None = None
    jitter: bool = False
    realtime: float | None = None
    record_every_s: float = DEFAULT_RECORD_EVERY_S
    charge_compute: bool = False
    gcs: tuple[str, ...] = ()
    tlog: str | None = None
    allow_sysids: tuple[int, ...] = ()
    signing_key: bytes | None = field(default=None, repr=False)
    link_extra: Mapping[str, Any] = field(default_factory=dict)
    scenario_sha256: str = ""

    def __post_init__(self) -> None:
        from sitl_bridge.world.world import BACKENDS  # here: this module stays light to import

        set_ = object.__setattr__
        if self.backend not in BACKENDS:
            raise RunSpecError("backend", f"one of {', '.join(BACKENDS)}, got {self.backend!r}")
        link = self.link or default_link(self.backend)
        if link not in LINKS:
            raise RunSpecError("link", f"one of {', '.join(LINKS)}, got {self.link!r}")
        set_(self, "link", link)
        lat = DEFAULT_LATENCY_S if self.latency_s is None and link == "mavlink" else self.latency_s
        set_(self, "latency_s", check_number("latency_s", lat or 0.0))
        imp = self.impair
        if isinstance(imp, str):
            try:
                imp = ImpairSpec.parse(imp)
            except ValueError as exc:
                raise RunSpecError("impair", str(exc).removeprefix("--impair: ")) from None
        if imp is not None:
            if not isinstance(imp, ImpairSpec):
                raise RunSpecError("impair", f"an ImpairSpec or its text, got {imp!r}")
            for f in fields(imp):
                check_number(f"impair.{f.name}", getattr(imp, f.name))
            imp = imp if imp.active else None
        set_(self, "impair", imp)
        if self.realtime is not None:
            set_(self, "realtime", check_number("realtime", self.realtime))
        set_(self, "record_every_s", check_number("record_every_s", self.record_every_s))
        for name in ("jitter", "charge_compute"):
            if not isinstance(getattr(self, name), bool):
                raise RunSpecError(name, f"True or False, got {getattr(self, name)!r}")
        set_(self, "gcs", tuple(self.gcs))
        set_(self, "allow_sysids", tuple(self.allow_sysids))
        for s in self.allow_sysids:
            if isinstance(s, bool) or not isinstance(s, int) or not 1 <= s <= 255:
                raise RunSpecError("allow_sysid", f"a system id 1..255, got {s!r}")
        if self.tlog is not None:
            set_(self, "tlog", os.fspath(self.tlog))
        extra = dict(self.link_extra)
        unknown = sorted(set(extra) - set(_LINK_EXTRAS))
        if unknown:
            raise RunSpecError("link_options", f"unknown {', '.join(unknown)} (known: "
                               f"{', '.join(_LINK_EXTRAS)})")  # fmt: skip
        if "heartbeat_timeout_s" in extra:
            check_number("heartbeat_timeout_s", extra["heartbeat_timeout_s"])
        set_(self, "link_extra", extra)
        if link == "direct":
            used = [n for n, v in (("gcs", self.gcs), ("tlog", self.tlog),
                                   ("allow_sysid", self.allow_sysids),
                                   ("signing_key", self.signing_key),
                                   ("link_options", extra)) if v]  # fmt: skip
            if used:
                why = "in-process: no ground stations, no MAVLink"
                raise RunSpecError(used[0], f"needs the mavlink link (the direct link is {why})")

    # ------------------------------------------------------------------ derived
    @property
    def seed(self) -> int:
        return self.scenario.seed

    def link_options(self) -> dict[str, Any]:
        """The keyword arguments of the link: on ``direct`` ``latency_s`` and ``impair`` when
        set (empty by default); on ``mavlink`` the latency folded into the impairment's delay,
        and the MAVLink settings."""
        if self.link != "mavlink":
            direct: dict[str, Any] = {}
            if self.latency_s:
                direct["latency_s"] = self.latency_s
            if self.impair is not None:
                direct["impair"] = self.impair
            return direct

        opts: dict[str, Any] = {
            "impair": ImpairSpec.of(self.impair, self.latency_s),
            **self.link_extra,
        }
        if self.realtime is not None:
            opts.setdefault("lockstep", False)
        if self.gcs:
            opts["gcs"] = list(self.gcs)
        if self.tlog is not None:
            opts["tlog"] = self.tlog
        if self.allow_sysids:
            opts["allow_sysids"] = self.allow_sysids
        if self.signing_key is not None:
            opts["signing_key"] = self.signing_key
        return opts

    def settings(self) -> dict[str, Any]:
        """Every setting that changes what the run does, as plain JSON values (the key's
        input; the scenario enters by its file's hash, or its content without one)."""
        from dataclasses import asdict

        return {
            "backend": self.backend, "link": self.link, "seed": self.seed,
            "latency_s": self.latency_s,
            "impair": None if self.impair is None else asdict(self.impair),
            "jitter": self.jitter, "realtime": self.realtime,
            "record_every_s": self.record_every_s, "charge_compute": self.charge_compute,
            "signed": self.signing_key is not None,
            "link_extra": {k: repr(v) for k, v in sorted(self.link_extra.items())},
        }  # fmt: skip

    @cached_property
    def key(self) -> str:
        """16 hex digits of a SHA-256 over the scenario file's bytes (or, without a file, the
        scenario itself), its name and every setting."""
        scenario = self.scenario_sha256 or repr(self.scenario)
        text = json.dumps([scenario, self.scenario.name, self.settings()], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_file(
        cls, path: str | os.PathLike[str], seed: int | None = None, **settings: Any
    ) -> RunSpec:
        """The spec of the scenario file at ``path`` (its seed replaced by ``seed``; its
        starts moved by the seed with ``jitter=True``), hashing the file's bytes.
        :class:`~sitl_bridge.scenario.ScenarioError` for a bad file."""
        scenario, sha = read_scenario(path)
        return cls.of(scenario, seed=seed, scenario_sha256=sha, **settings)

    @classmethod
    def of(cls, scenario: Scenario, seed: int | None = None, **settings: Any) -> RunSpec:
        """The spec of ``scenario`` with ``seed`` (None: its own) and ``jitter`` applied."""
        if seed is not None:
            scenario = scenario.with_seed(seed)
        if settings.get("jitter"):
            from sitl_bridge.scenario_gen import jitter

            scenario = jitter(scenario, scenario.seed)
        return cls(scenario, **settings)


def read_scenario(path: str | os.PathLike[str]) -> tuple[Scenario, str]:
    """The scenario at ``path`` and the SHA-256 of the file's bytes."""
    from sitl_bridge.inputs import read_text_bounded
    from sitl_bridge.scenario import load_scenario

    scenario = load_scenario(path)
    try:
        data = read_text_bounded(path).encode("utf-8")
    except (OSError, UnicodeDecodeError):  # changed under us since: the key will not match
        data = b""
    return scenario, hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class BatchJob:
    """One run of a batch: its spec; rows and run files are named from it."""

    spec: RunSpec

    @property
    def key(self) -> str:
        return self.spec.key

    @property
    def identity(self) -> tuple[str, int, str]:
        """(scenario name, seed, backend): what the run file is named by."""
        return (self.spec.scenario.name, self.spec.seed, self.spec.backend)

    @property
    def run_file(self) -> str:
        """The run's summary JSON under the batch directory."""
        name, seed, backend = self.identity
        return f"runs/{name}_seed{seed}_{backend}.json"
