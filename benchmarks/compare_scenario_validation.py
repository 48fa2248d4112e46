"""Old and new scenario validation side by side on mutated scenario texts: the same records or
the same error line for every text, and, for every text that parsed, the same backend rules
(check, planning types, warnings) on both backends.

    PYTHONPATH=$PWD python benchmarks/compare_scenario_validation.py N \\
        OLD/sitl_bridge/scenario.py OLD/sitl_bridge/airframes.py

OLD is a checkout from before scenario/ became a package (e.g. 1d7735d); run it from the new
tree's top. Prints the counts; exits 1 on any difference."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from sitl_bridge import scenario as new
from sitl_bridge.world import backends

NUM = re.compile(r"(?<=: )-?\d+(\.\d+)?")
KEY = re.compile(r"\b([a-z_]+):")
VALUES = ["0", "-1", "1e3", "1.0e3", "0.001", "99999999", "true", "null", "'x'", "[]", "{}",
          "0.004", "250", "251", "20", "90", "121", "148", "0.05", "0.0333", "1:30", "nan",
          ".inf", "f16-agile"]  # fmt: skip
KEYS = ["speed", "vehicle", "n_pp", "airframe", "identified", "x_m", "required", "alpha_theta"]
RULE_VALUES = ["100", "300", "5000", "16000", "0.0333", "0.1", "f16-agile", "800"]


def _module(name: str, path: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _texts() -> list[str]:
    sys.path.insert(0, "tests")
    import scenario_texts

    out = [Path(f"scenarios/example{i}.yaml").read_text() for i in (1, 2, 3)]
    more = vars(scenario_texts).values()
    return out + [v for v in more if isinstance(v, str) and "vehicles" in v]


def _outcome(mod: ModuleType, text: str) -> tuple[str, ...]:
    try:
        return ("ok", repr(mod.parse_scenario(text, "f")))
    except mod.ScenarioError as exc:
        return ("err", str(exc))
    except Exception as exc:
        return ("exc", type(exc).__name__, str(exc))


def _call(f: Any, *args: Any) -> tuple[str, str]:
    try:
        return ("ok", repr(f(*args)))
    except Exception as exc:
        return (type(exc).__name__, str(exc))


def _replace(t: str, m: re.Match[str], value: str) -> str:
    return t[: m.start()] + value + t[m.end() :]


def main() -> int:
    count = int(sys.argv[1])
    old = _module("old_scenario", sys.argv[2])
    old_af = _module("old_airframes", sys.argv[3])
    texts = _texts()
    rng = np.random.default_rng(7)
    n = same = errors = 0
    for _ in range(count):
        t = texts[rng.integers(len(texts))]
        for _ in range(rng.integers(1, 3)):
            r = rng.random()
            if r < 0.85:
                ms = list((NUM if r < 0.6 else KEY).finditer(t))
                if ms:
                    m = ms[rng.integers(len(ms))]
                    t = _replace(t, m, VALUES[rng.integers(len(VALUES))] if r < 0.6
                                 else KEYS[rng.integers(len(KEYS))] + ":")  # fmt: skip
            else:
                lines = t.splitlines()
                del lines[rng.integers(len(lines))]
                t = "\n".join(lines)
        a, b = _outcome(old, t), _outcome(new, t)
        n += 1
        same += a == b
        errors += a[0] == "err"
        if a != b:
            print("DIFF", a, b, sep="\n  ")
    print(f"{n} texts, {same} the same, {errors} of them errors, {n - errors} parsed or other")
    rng = np.random.default_rng(8)
    k = same_rules = 0
    for _ in range(count):
        t = texts[rng.integers(len(texts))]
        ms = list(NUM.finditer(t))
        t = _replace(t, ms[rng.integers(len(ms))], str(rng.choice(RULE_VALUES)))
        try:
            sc_old, sc_new = old.parse_scenario(t, "f"), new.parse_scenario(t, "f")
        except Exception:
            continue
        for b in ("kinematic", "jsbsim"):
            k += 1
            was = (_call(old.check_backend, sc_old, b), _call(old_af.planning_types, sc_old, b),
                   _call(old_af.altitude_warnings, sc_old, b))  # fmt: skip
            now = (_call(backends.check_scenario, sc_new, b),
                   _call(backends.planning_types, sc_new, b),
                   _call(backends.altitude_warnings, sc_new, b))  # fmt: skip
            same_rules += was == now
            if was != now:
                print("RULES DIFF", b, was, now, sep="\n  ")
    print(f"{k} scenario x backend pairs, {same_rules} with the same check, planning types and "
          "warnings")  # fmt: skip
    return 0 if same == n and same_rules == k else 1


if __name__ == "__main__":
    raise SystemExit(main())
