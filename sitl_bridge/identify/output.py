"""Where identification results are written: the one function that writes them."""

from __future__ import annotations

from pathlib import Path

from sitl_bridge.outputs import write_atomic


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all, by the rules of
    :mod:`sitl_bridge.outputs` (a temporary beside it, no link followed, only a regular file
    replaced); the folder is made if missing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, text)
