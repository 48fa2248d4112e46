"""Random scenarios (``sitl-bridge scenario random``) and start-pose jitter (``batch --jitter``),
each from a seeded ``numpy.random.Generator``: the same arguments give the same file.

Placement rules of a random scenario (every target is engageable: it needs at most as many
vehicles as there are, and the default formulation reaches any point):

- vehicles start within ``3 + 0.5 M`` km of the origin, at least 300 m apart, on a uniform
  heading, at a uniform speed within their type's range, at altitudes inside the band every
  type's airframe configuration was identified over (:func:`altitudes_m`: 1000-1600 m for the
  shipped ones, so JSBSim flies them where their envelope was measured, and ``run`` gives no
  altitude warning), each its own while they fit 30 m apart;
- targets lie 8-25 km from the origin at a uniform bearing, at least 3 km apart;
- ``required`` is uniform in A..B, capped at the number of vehicles;
- types are drawn uniformly from ``types`` (built-in ``type1``/``type2``, or an identified
  airframe configuration such as ``f16-agile``, which becomes ``{airframe: f16-agile}``).

Jitter (``batch --jitter``): per seed, every vehicle's start is moved by up to 500 m in x and y,
its heading by up to 20 degrees and its speed by up to 5 m/s (kept within its type's range)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import yaml

from planners.model import BUILTIN_TYPES
from sitl_bridge.scenario import Scenario, parse_scenario

JITTER_POSITION_M = 500.0
JITTER_HEADING_DEG = 20.0
JITTER_SPEED_MPS = 5.0


ALTITUDE_STEP_M = 150.0  # between vehicles' altitudes, while the band has room
MIN_ALTITUDE_STEP_M = 30.0  # the least separation before altitudes repeat


def altitudes_m(count: int, band_m: tuple[float, float] | None) -> list[float]:
    """``count`` default altitudes inside ``band_m`` (lowest, highest): from its bottom, 150 m
    apart while they fit, else closer (at least 30 m), repeating from the bottom beyond that.
    ``None`` (no identified band): 1000 m plus 150 m times (k mod 11), as before."""
    if band_m is None:
        return [1000.0 + ALTITUDE_STEP_M * (k % 11) for k in range(count)]
    lo, hi = band_m
    span = hi - lo
    step = ALTITUDE_STEP_M if count < 2 else min(ALTITUDE_STEP_M, span / (count - 1))
    step = max(step, MIN_ALTITUDE_STEP_M)
    levels = max(1, math.floor(span / step + 1e-9) + 1)
    return [round(lo + step * (k % levels), 1) for k in range(count)]


def _band(vtypes: dict) -> tuple[float, float] | None:
    """The altitudes every type's airframe configuration was identified over (the common
    band), or ``None`` when one has none recorded."""
    from sitl_bridge.airframes import AirframeError, load_identified

    lo, hi = -math.inf, math.inf
    for vt in vtypes.values():
        try:
            band = [float(a) for a in load_identified(vt.airframe).get("altitudes_m", ()) or ()]
        except AirframeError:
            return None
        if not band:
            return None
        lo, hi = max(lo, min(band)), min(hi, max(band))
    return (lo, hi) if lo <= hi else None


def random_scenario(
    vehicles: int,
    targets: int,
    required: tuple[int, int] = (1, 3),
    types: Sequence[str] = ("type1", "type2"),
    seed: int = 0,
    name: str | None = None,
) -> str:
    """A valid scenario file (YAML text) by the placement rules above."""
    if not 1 <= vehicles <= 250 or not 1 <= targets <= 250:
        raise ValueError("--vehicles and --targets: 1..250 each")
    lo, hi = required
    if not 1 <= lo <= hi:
        raise ValueError(f"--required: need 1 <= A <= B, got {lo}:{hi}")
    from sitl_bridge.airframes import configurations, identified_vehicle_type

    vtypes = {}
    for t in types:
        if t in BUILTIN_TYPES:
            vtypes[t] = BUILTIN_TYPES[t]
        elif t in configurations():
            vtypes[t] = identified_vehicle_type(t, t)
        else:
            known = ", ".join([*BUILTIN_TYPES, *configurations()])
            raise ValueError(f"--types: unknown type {t!r} (known: {known})")
    rng = np.random.default_rng(seed)
    alts = altitudes_m(vehicles, _band(vtypes))
    radius = 3000.0 + 500.0 * vehicles
    starts: list[tuple[float, float]] = []
    doc_vehicles = []
    for k in range(vehicles):
        for _ in range(1000):
            r, b = radius * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
            x, y = r * math.cos(b), r * math.sin(b)
            if all(math.hypot(x - u, y - v) >= 300.0 for u, v in starts):
                break
        starts.append((x, y))
        tname = list(vtypes)[int(rng.integers(len(vtypes)))]
        vt = vtypes[tname]
        doc_vehicles.append({
            "id": k + 1, "type": tname, "x_m": round(x, 1), "y_m": round(y, 1),
            "heading_deg": round(float(rng.uniform(0, 360)), 1),
            "speed_mps": round(float(rng.uniform(vt.v_min_mps, vt.v_max_mps)), 1),
            "altitude_m": alts[k],
        })  # fmt: skip
    spots: list[tuple[float, float]] = []
    doc_targets = []
    for j in range(targets):
        for _ in range(1000):
            r, b = rng.uniform(8000.0, 25000.0), rng.uniform(0, 2 * math.pi)
            x, y = r * math.cos(b), r * math.sin(b)
            if all(math.hypot(x - u, y - v) >= 3000.0 for u, v in spots):
                break
        spots.append((x, y))
        m = int(rng.integers(lo, hi + 1))
        doc_targets.append(
            {"id": j + 1, "x_m": round(x, 1), "y_m": round(y, 1), "required": min(m, vehicles)}
        )
    doc: dict = {"name": name or f"random-v{vehicles}-t{targets}-s{seed}", "seed": seed}
    custom = {t: {"airframe": t} for t in vtypes if t not in BUILTIN_TYPES}
    if custom:
        doc["vehicle_types"] = custom
    doc["vehicles"] = doc_vehicles
    doc["targets"] = doc_targets
    header = (
        f"# sitl-bridge scenario random --vehicles {vehicles} --targets {targets} --required "
        f"{lo}:{hi} --types {','.join(types)} --seed {seed}\n"
    )
    text = header + _dump(doc)
    parse_scenario(text, "<random>")  # it is valid, or this is a bug
    return text


def _dump(doc: dict) -> str:
    """Block style at the top, one flow-style line a vehicle or target."""
    lines = []
    for key, value in doc.items():
        if isinstance(value, list):
            lines.append(f"{key}:")
            for v in value:
                flow = yaml.safe_dump(v, default_flow_style=True, width=1000, sort_keys=False)
                lines.append(f"  - {flow.strip()}")
        else:
            body = yaml.safe_dump({key: value}, default_flow_style=False, sort_keys=False)
            lines.append(body.rstrip())
    return "\n".join(lines) + "\n"


def jitter(scenario: Scenario, seed: int) -> Scenario:
    """The scenario with every vehicle's start moved by the seed (see the module's ranges)."""
    rng = np.random.default_rng([seed, 0x6A17])
    moved = []
    for v in scenario.vehicles:
        vt = scenario.vehicle_type(v)
        dx, dy = rng.uniform(-JITTER_POSITION_M, JITTER_POSITION_M, size=2)
        dh = rng.uniform(-JITTER_HEADING_DEG, JITTER_HEADING_DEG)
        dv = rng.uniform(-JITTER_SPEED_MPS, JITTER_SPEED_MPS)
        moved.append(
            replace(
                v, x_m=v.x_m + float(dx), y_m=v.y_m + float(dy),
                heading_deg=(v.heading_deg + float(dh)) % 360.0,
                speed_mps=min(max(v.speed_mps + float(dv), vt.v_min_mps), vt.v_max_mps),
            )
        )  # fmt: skip
    return replace(scenario, vehicles=tuple(moved))
