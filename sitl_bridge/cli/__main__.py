"""``python -m sitl_bridge.cli``: the ``sitl-bridge`` command."""

import sys

from sitl_bridge.cli.main import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
