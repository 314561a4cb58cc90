"""When the CLI was first imported (:data:`T_IMPORTED`, ``time.perf_counter``), and :func:`wall_seconds`: the
seconds since the process started, what ``bench register`` reports as ``wall_seconds``. Imported first by
:mod:`.entry`, so the fallback clock starts before any subcommand's imports."""
from __future__ import annotations

import os
import time

#: ``time.perf_counter()`` when the CLI was first imported: the clock where the process's start cannot be read
T_IMPORTED = time.perf_counter()


def wall_seconds() -> float:
    """Seconds since this process started (the interpreter's own start-up and every import included): the
    kernel's start time of the process (``/proc/self/stat``, against ``/proc/uptime``: 10 ms ticks), else since
    this module was imported."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = float(f.read().rpartition(")")[2].split()[19])  # field 22: starttime, in clock ticks
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError, AttributeError):
        return time.perf_counter() - T_IMPORTED
