"""The ``sitl-bridge`` command line, one module a command.

- :mod:`~sitl_bridge.cli.main`: the top-level parser and :func:`main`;
- :mod:`~sitl_bridge.cli.common`: the parser class, the progress bar, the option groups several
  commands share and the checks of their values;
- :mod:`~sitl_bridge.cli.solve`, :mod:`~sitl_bridge.cli.run`, :mod:`~sitl_bridge.cli.batch`,
  :mod:`~sitl_bridge.cli.serve`, :mod:`~sitl_bridge.cli.scenario`, :mod:`~sitl_bridge.cli.plan`,
  :mod:`~sitl_bridge.cli.identify`: each command's options (``add_parser``) and what it does.

Exit code 2 and one line ``error: ...`` on stderr for bad input. ``python -m sitl_bridge.cli``
is the same command as the ``sitl-bridge`` entry point."""

from __future__ import annotations

from sitl_bridge.cli.common import UsageError
from sitl_bridge.cli.main import build_parser, join_negative_coordinates, main

__all__ = ["UsageError", "build_parser", "join_negative_coordinates", "main"]
