"""What kind of file a path holds, so that no command overwrites a file of another kind.

An output's kind follows its name (``.csv``, ``.json``, ``.toml``, ``.pt``, ``.h5``, ``.html``,
``.pdf``); an existing file's kind is read from its first bytes (HDF5, zip, PDF signatures)
or, for TOML, from its tables (a campaign manifest has ``[campaign]`` and ``[runs...]``).
The CLI group checks every output of every command with :func:`check_output`
(cli/_guard.py holds which suffixes each command writes).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import tomllib

from ._atomic import OutputError

#: output suffix -> the kind of file written under that name
KINDS_BY_SUFFIX: dict[str, str] = {
    ".csv": "CSV", ".json": "JSON", ".toml": "TOML", ".pt": "model checkpoint", ".h5": "campaign HDF5",
    ".hdf5": "campaign HDF5", ".hdf": "campaign HDF5", ".he5": "campaign HDF5", ".html": "HTML",
    ".pdf": "PDF", ".md": "Markdown", ".tsv": "TSV", ".c3d": "C3D",
}

_SIGNATURES = ((b"\x89HDF\r\n\x1a\n", "campaign HDF5"), (b"PK\x03\x04", "model checkpoint"),
               (b"%PDF-", "PDF"))


def file_kind(path: str | os.PathLike[str]) -> str | None:
    r"""Return the kind of an existing file that a text output must not replace, else None.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    str or None
        ``"campaign HDF5"`` (the HDF5 signature), ``"model checkpoint"`` (a zip archive: what
        ``torch.save`` writes), ``"PDF"``, ``"campaign manifest"`` (a TOML file with a
        ``[campaign]`` and a ``[runs]`` table); None for a missing file or any other file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "c.h5"
    >>> _ = f.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(8))
    >>> file_kind(f)
    'campaign HDF5'
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        return None
    for signature, kind in _SIGNATURES:
        if head.startswith(signature):
            return kind
    if path.suffix.lower() == ".toml":
        try:
            tables = tomllib.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError, OSError):
            return None
        if isinstance(tables.get("campaign"), dict) and "runs" in tables:
            return "campaign manifest"
    return None


def check_output(path: str | os.PathLike[str], suffixes: Iterable[str], command: str,
                 option: str = "-o") -> str:
    """Refuse an output whose name a command cannot write, or that holds a file of another kind.

    Parameters
    ----------
    path : path-like
        The output as given.
    suffixes : iterable of str
        The suffixes the command writes (``".csv"``; ``""`` for a name without one).
    command : str
        The command, for the message (``"metro export"``).
    option : str
        The option that names the output.

    Returns
    -------
    str
        The suffix of ``path`` (lower case): the format to write.

    Raises
    ------
    OutputError
        One line naming the output: the suffix is not one of ``suffixes``, or the file
        exists and is a campaign, a model checkpoint, a PDF or a campaign manifest that
        the output would not be (nothing is written).
    """
    suffixes = tuple(suffixes)
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        names = " or ".join(f"*{s}" for s in suffixes if s) or "a name without a suffix"
        writes = ", ".join(KINDS_BY_SUFFIX.get(s, s) for s in suffixes if s)
        given = suffix or "a name without a suffix"
        raise OutputError(f"{path}: {command} writes {writes} files ({option} {names}), not {given}; "
                          f"nothing was written")
    existing = file_kind(path)
    if existing is not None and existing != KINDS_BY_SUFFIX.get(suffix):
        written = KINDS_BY_SUFFIX.get(suffix, "other")
        raise OutputError(f"{path}: is a {existing} file; {command} would replace it with a {written} "
                          f"file; not overwritten (choose another name)")
    return suffix
