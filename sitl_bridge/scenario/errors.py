"""The one error of scenario files (``FILE: key.path: reason``) and how its messages name keys
and values."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

ROOT = "<root>"
KeyPath = tuple[str | int, ...]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; ``str()`` is ``"source: key_path: reason"``.

    ``key_path`` looks like ``vehicles[2].speed_mps``, or ``<root>`` for problems with the whole
    document (unreadable file, YAML syntax, not a mapping)."""

    def __init__(self, source: str, key_path: str, reason: str) -> None:
        super().__init__(f"{source}: {key_path}: {reason}")
        self.source = source
        self.key_path = key_path
        self.reason = reason

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across worker processes
        return (type(self), (self.source, self.key_path, self.reason))


def format_path(path: KeyPath) -> str:
    if not path:
        return ROOT
    out = []
    for i, part in enumerate(path):
        if isinstance(part, int):
            out.append(f"[{part}]")
        else:
            out.append(part if i == 0 else f".{part}")
    return "".join(out)


def short_repr(value: Any, limit: int = 40) -> str:
    """``repr(value)``, shortened in the middle when long (an error line stays one short line;
    a 400-digit number is not echoed whole)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    digits = f", {len(text)} digits" if isinstance(value, int) else f", {len(text)} characters"
    return f"{text[: limit // 2]}...{text[-8:]} ({type(value).__name__}{digits})"


def describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {short_repr(value)}"
    if isinstance(value, int | float):
        return f"{type(value).__name__} {short_repr(value)}"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list | tuple):
        return "a list"
    return f"{type(value).__name__} {short_repr(value)}"
