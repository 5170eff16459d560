"""Content digest of a campaign HDF5: what "identical outputs" means for resumed runs.

HDF5 files are not byte-reproducible (object addresses, and the store stamps
``created_utc`` times), so two campaigns are compared by content: every group,
dataset (dtype, shape, bytes) and attribute, except the attributes that depend on
*when* something was written, and the index's file table (the run files' SHA-256, which
change with their HDF5 time stamps).  The time-dependent attributes are ``created_utc``, ``creator`` and
``modified_utc`` as plain attributes, ``created_utc`` keys inside JSON-valued
attributes (provenance), and ``model_sha256``: the hash of a model checkpoint, which
records its creation time and training wall time (the model's predictions, stored
in the campaign, are compared).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

TIME_ATTRS: frozenset[str] = frozenset({"created_utc", "creator", "modified_utc", "model_sha256"})


def _strip_times(value: object) -> object:
    if isinstance(value, dict):
        return {k: _strip_times(v) for k, v in value.items() if k not in TIME_ATTRS}
    if isinstance(value, list):
        return [_strip_times(v) for v in value]
    return value


def _attr_bytes(value: object) -> bytes:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        try:
            parsed = json.loads(value)
        except ValueError:
            return value.encode("utf-8")
        return json.dumps(_strip_times(parsed), sort_keys=True).encode("utf-8")
    array = np.asarray(value)
    if array.dtype.kind == "O":
        return repr(array.tolist()).encode("utf-8")
    return array.dtype.str.encode() + repr(array.shape).encode() + array.tobytes()


def campaign_items(path: str | os.PathLike[str],
                   ignore_attrs: frozenset[str] = TIME_ATTRS) -> dict[str, str]:
    """Return ``{object path or 'path@attr': sha256}`` for every object of an HDF5 file.

    Time-stamp attributes (``TIME_ATTRS``) are left out; JSON attributes are compared
    with their ``created_utc`` keys removed.

    Parameters
    ----------
    path : path-like
        An HDF5 file.
    ignore_attrs : frozenset of str
        Attribute names left out (default :data:`TIME_ATTRS`).

    Returns
    -------
    dict of str to str
    """
    import h5py

    items: dict[str, str] = {}

    def add_attrs(name: str, obj: h5py.HLObject) -> None:
        for attr in sorted(obj.attrs):
            if attr in ignore_attrs:
                continue
            items[f"{name}@{attr}"] = hashlib.sha256(_attr_bytes(obj.attrs[attr])).hexdigest()

    def visit(name: str, obj: h5py.HLObject) -> None:
        add_attrs(name, obj)
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            array = np.asarray(data)
            if array.dtype.kind == "O":
                payload = repr([x.decode() if isinstance(x, bytes) else x
                                for x in array.reshape(-1).tolist()]).encode("utf-8")
            else:
                payload = np.ascontiguousarray(array).tobytes()
            header = f"{obj.dtype.str}{obj.shape}".encode()
            items[name] = hashlib.sha256(header + payload).hexdigest()
        else:
            items[name] = "group"

    from metro.metrology import walk_campaign

    with h5py.File(Path(path), "r") as handle:
        add_attrs("/", handle)
        for name, obj in walk_campaign(handle):  # through the index's links to the run files
            visit(name, obj)
    return dict(sorted(items.items()))


def campaign_digest(path: str | os.PathLike[str], ignore_attrs: frozenset[str] = TIME_ATTRS) -> str:
    """Return one SHA-256 over a campaign HDF5's content, time stamps excluded.

    Parameters
    ----------
    path : path-like
        An HDF5 file.
    ignore_attrs : frozenset of str
        Attribute names left out (default :data:`TIME_ATTRS`).

    Returns
    -------
    str
        Equal for two files with the same groups, datasets and attributes.
    """
    items = campaign_items(path, ignore_attrs)
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()


def campaign_differences(a: str | os.PathLike[str], b: str | os.PathLike[str],
                         ignore_attrs: frozenset[str] = TIME_ATTRS) -> list[str]:
    """List the objects whose content differs between two campaign files.

    Parameters
    ----------
    a, b : path-like
    ignore_attrs : frozenset of str
        Attribute names left out (default :data:`TIME_ATTRS`).

    Returns
    -------
    list of str
        ``"only in a: /runs/x"``, ``"differs: /runs/x/poses/pose"`` ...; empty when equal.
    """
    left, right = campaign_items(a, ignore_attrs), campaign_items(b, ignore_attrs)
    out = [f"only in {a}: {k}" for k in left if k not in right]
    out += [f"only in {b}: {k}" for k in right if k not in left]
    out += [f"differs: {k}" for k in left if k in right and left[k] != right[k]]
    return out
