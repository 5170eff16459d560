"""The ``metro`` command line: thin commands over the library packages."""

import os
import signal as _signal
import sys as _sys
from pathlib import Path as _Path


def _interrupted_while_starting(signum, frame) -> None:  # noqa: ARG001
    # Ctrl-C before any command ran (the imports take a moment): nothing was written yet

    os.write(2, b"interrupted; nothing was changed\n")
    os._exit(130)


if _Path(_sys.argv[0]).name == "metro":  # the console script only; cli.main.main restores the default
    _signal.signal(_signal.SIGINT, _interrupted_while_starting)
