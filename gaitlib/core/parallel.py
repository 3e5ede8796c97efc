"""How many worker threads gaitlib uses by default: the cores this process may run on."""

from __future__ import annotations

__all__ = [
    "available_cores",
]


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports it)."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
