"""How many CPU cores this process may run on."""

from __future__ import annotations

import os


def available_cores() -> int:
    """Cores in this process's affinity mask (Linux), else the machine's core count; >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
