"""``python -m sitl_bridge.scenario [--write]``: print the scenario files' JSON Schema, or
rewrite docs/scenario.md's reference table and docs/scenario.schema.json from the one table
(:mod:`sitl_bridge.scenario.schema`)."""

from __future__ import annotations

import json
import sys

from sitl_bridge.scenario.schema import documents, json_schema


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--write"]:
        for path, text in documents().items():
            path.write_text(text)
        return 0
    if args:
        print("usage: python -m sitl_bridge.scenario [--write]", file=sys.stderr)
        return 2
    print(json.dumps(json_schema(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
