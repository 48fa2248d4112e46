"""Everything that touches the world: links, MAVLink, backends, the runner, reports, the CLI."""

__version__ = "0.1.0"
