"""Whether the compiled (numba) kernels can run here and are loaded - without importing numba.

numba's import costs ~0.3 s and loading a kernel from its on-disk cache as much again, so
the callers decide from these facts whether a compiled path repays itself; the kernels
themselves (:mod:`metrology._kernel`, :mod:`metrology._io._track`) import numba.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from functools import cache

_LOADED: set[str] = set()


@cache
def available() -> bool:
    """Return True when numba is installed and ``METRO_JIT`` is not ``0`` (numba is not imported)."""
    if os.environ.get("METRO_JIT", "1").strip() == "0":
        return False
    return importlib.util.find_spec("numba") is not None


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask: taskset, cgroup cpusets), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def numba_loaded() -> bool:
    """Return True when numba is imported in this process (a kernel's remaining cost is its cache load)."""
    return "numba" in sys.modules


def loaded(kernel: str) -> bool:
    """Return True once the named kernel (``"pose"``, ``"track"``) has run in this process."""
    return kernel in _LOADED


def mark_loaded(kernel: str) -> None:
    """Record that the named kernel has run in this process (no loading cost left)."""
    _LOADED.add(kernel)
