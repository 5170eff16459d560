"""The installed metro version, for provenance records and ``--version``."""

from __future__ import annotations

import functools
from importlib import metadata


@functools.cache  # (the code this process runs does not change: one metadata scan per process)
def software_version() -> str:
    """Return the installed version of the ``metro-toolkit`` distribution.

    Returns
    -------
    str
        The version string, or ``"0+unknown"`` when metro runs from a source tree
        that was never installed.
    """
    try:
        return metadata.version("metro-toolkit")
    except metadata.PackageNotFoundError:
        return "0+unknown"
