"""Reading the project's TOML description files with errors that name the file."""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import tomllib

from metro.core import read_input

from ._exceptions import KinematicsError

T = TypeVar("T")


@functools.lru_cache(maxsize=16)
def _parsed(text: str) -> dict:
    return tomllib.loads(text)


def parse_toml(text: str) -> dict:
    """Parse TOML text: a robot, layout or error file's, or that text as a campaign stores it.

    Each distinct text is parsed once per process (the cache is keyed by the text itself,
    so it is never stale); the caller gets its own copy of the document.

    Parameters
    ----------
    text : str

    Returns
    -------
    dict

    Raises
    ------
    tomllib.TOMLDecodeError
    """
    return copy.deepcopy(_parsed(text))


def read_toml(path: str | Path, error: type[KinematicsError] = KinematicsError) -> dict:
    """Parse a TOML file; a missing or malformed file raises ``error`` naming it.

    The one TOML loader of the robot, layout and error files: the bytes come from
    :func:`core.read_input`, so a file parsed here, stored as text and hashed in the
    same command is read from disk once.

    Parameters
    ----------
    path : str or Path
    error : type
        The domain error to raise.

    Returns
    -------
    dict
    """
    path = Path(path)
    try:
        return parse_toml(read_input(path).text())
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a TOML file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{path}: not valid TOML here (arrays or tables nested too deeply)") from None


def build_from_toml(path: str | Path, from_dict: Callable[[dict], T],
                    error: type[KinematicsError] = KinematicsError) -> T:
    """Read ``path`` and build an object with ``from_dict``; field errors get the file name.

    Parameters
    ----------
    path : str or Path
    from_dict : callable
        Builds the object from the parsed mapping, raising ``error`` on bad fields.
    error : type
        The domain error to raise (and to prefix with the file name).

    Returns
    -------
    object
        What ``from_dict`` returns.
    """
    doc = read_toml(path, error)
    try:
        return from_dict(doc)
    except error as exc:
        raise error(f"{path}: {exc}") from None
