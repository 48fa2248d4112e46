"""Where the guards that lived here went (issue 18, item 5: "safety.py split into the files it
mixes"); this module only re-exports them, so that older imports keep working. New code imports
from the module named:

* :mod:`sitl_bridge.inputs`: :func:`read_text_bounded`, ``MAX_SCENARIO_BYTES``;
* :mod:`sitl_bridge.outputs`: :func:`check_output_dir`, :func:`write_files_together`,
  :class:`OutputError`, :func:`json_safe`;
* :mod:`sitl_bridge.parallel`: :func:`max_workers`, :func:`ignore_sigint`, :func:`terminate_pool`;
* :mod:`sitl_bridge.signals`: :func:`watch_signals`, :func:`sigints`,
  :func:`signals_through_solvers`, :func:`stopped_status`, :func:`stopped_by`.
"""

from __future__ import annotations

from sitl_bridge.inputs import MAX_SCENARIO_BYTES, InputTooLargeError, read_text_bounded
from sitl_bridge.outputs import OutputError, check_output_dir, json_safe, write_files_together
from sitl_bridge.parallel import ignore_sigint, max_workers, terminate_pool
from sitl_bridge.signals import (
    INTERRUPTED_STATUS,
    TERMINATED_STATUS,
    _count_signal,
    sigints,
    signals_through_solvers,
    stopped_by,
    stopped_status,
    watch_signals,
)

__all__ = [
    "INTERRUPTED_STATUS", "MAX_SCENARIO_BYTES", "TERMINATED_STATUS", "InputTooLargeError",
    "OutputError", "_count_signal", "check_output_dir", "ignore_sigint", "json_safe",
    "max_workers", "read_text_bounded", "sigints", "signals_through_solvers", "stopped_by",
    "stopped_status", "terminate_pool", "watch_signals", "write_files_together",
]  # fmt: skip
