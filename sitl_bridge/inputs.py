"""Every input file the tool reads whole (scenario files, vehicle-type and airframe files) is
read here: a regular file of at most a given size, never a FIFO, a terminal or ``/dev/zero``,
which would block or grow without bound. The counterpart of :mod:`sitl_bridge.outputs`; this
module imports only the standard library."""

from __future__ import annotations

import os
import stat

# 256 KiB: 250 vehicles and 250 targets take about 50 kB; YAML parsing in Python takes seconds
# a MiB (about 10 s a MiB of flow-style mappings on the 2-core development machine).
MAX_SCENARIO_BYTES = 256 * 1024


class InputTooLargeError(OSError):
    """An input file larger than its limit."""


def read_text_bounded(path: str | os.PathLike[str], max_bytes: int = MAX_SCENARIO_BYTES) -> str:
    """The UTF-8 text of the regular file at ``path``; :class:`OSError` (with a one-line
    ``strerror``) when it is not a regular file or is larger than ``max_bytes``, and
    :class:`UnicodeDecodeError` when it is not UTF-8. Opening does not block on a FIFO."""
    fd = os.open(os.fspath(path), os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise OSError(0, f"{kind} (scenario files are regular files)")
        if st.st_size > max_bytes:
            raise InputTooLargeError(0, f"larger than {_size(max_bytes)} ({_size(st.st_size)})")
        chunks = []
        left = max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
        data = b"".join(chunks)
    finally:
        os.close(fd)
    if len(data) > max_bytes:  # it grew while being read
        raise InputTooLargeError(0, f"larger than {_size(max_bytes)}")
    return data.decode("utf-8")


def _size(n: int) -> str:
    if n >= 1024 * 1024:
        return f"{n / (1024 * 1024):.3g} MiB"
    return f"{n / 1024:.3g} KiB" if n >= 1024 else f"{n} bytes"
