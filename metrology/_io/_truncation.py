"""One truncation policy for every reader whose format declares its length (docs/formats.md).

A file that holds fewer frames than its header declares (C3D header frame range,
Motive ``Total Exported Frames``, QTM ``NO_OF_FRAMES``, TRC ``NumFrames``) is refused
by default with one line naming the declared and found counts; with
``accept_truncated`` it is read with a warning, and the record
(:func:`truncation_record`) goes into the table's (or the poses') ``metadata["truncated"]``,
from where the ingest workflow copies it into the run's provenance. A file that holds
MORE frames than it declares contradicts its own header and is always refused.
"""

from __future__ import annotations

from os import PathLike

from .._exceptions import IngestError, TruncatedFileError


def check_declared_frames(path: str | PathLike[str], field: str, declared: int | None, found: int, *,
                          accept_truncated: bool = False, where: str = "") -> dict | None:
    """Apply the truncation policy to one file.

    Parameters
    ----------
    path : path-like
        The file (named in messages).
    field : str
        The header field that declares the length, e.g. ``"NO_OF_FRAMES"``.
    declared : int or None
        Frames the header declares (None: the file declares no length; nothing checked).
    found : int
        Frames the file holds.
    accept_truncated : bool
        Read a file that holds fewer frames than declared (else refuse it).
    where : str
        Location of the field, e.g. ``"line 2: "``.

    Returns
    -------
    dict or None
        The truncation record (:func:`truncation_record`) of an accepted cut file, else None.

    Raises
    ------
    TruncatedFileError
        Fewer frames than declared, and ``accept_truncated`` is false.
    IngestError
        More frames than declared.
    """
    if declared is None or declared == found:
        return None
    if found > declared:
        raise IngestError(f"{path}: {where}{field} declares {declared} frame(s) but the file holds {found}: "
                          "the header contradicts the data")
    message = (f"{path}: {where}{field} declares {declared} frame(s) but the file holds {found} "
               f"(truncated file, {declared - found} frame(s) missing); nothing read")
    if not accept_truncated:
        hint = f" (accept a truncated file to read the {found} frame(s) it holds)"
        raise TruncatedFileError(message + hint, path=str(path), field=field, declared=declared, found=found,
                                 reason=message)
    return truncation_record(path, field, declared, found)


def truncation_record(path: str | PathLike[str], field: str, declared: int, found: int) -> dict:
    """Return the JSON record of an accepted truncated file: path, field, declared and found frames."""
    return {"path": str(path), "field": field, "declared_frames": int(declared), "found_frames": int(found)}


def truncation_warning(record: dict) -> str:
    """Return the one-line warning of an accepted truncated file."""
    missing = record["declared_frames"] - record["found_frames"]
    return (f"{record['path']}: truncated file accepted: {record['field']} declares "
            f"{record['declared_frames']} frame(s), the file holds {record['found_frames']} "
            f"({missing} missing)")
