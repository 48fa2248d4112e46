"""Everything that touches the world: links, MAVLink, backends, the runner, reports, the CLI."""

from importlib import metadata as _metadata

try:  # one source: pyproject.toml's version, as installed
    __version__ = _metadata.version("sitl-bridge")
except _metadata.PackageNotFoundError:  # pragma: no cover - run from a bare checkout
    __version__ = "0+unknown"
