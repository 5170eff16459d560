"""HDF5 encoding of the campaign store: attributes, series and their filters, a link-following walk.

What :mod:`metrology._campaign` builds its schema on: JSON attributes, chunked series with
HDF5's own filters (:func:`_filters`: the ``compression`` policy), constant series as fill
values, fixed-length UTF-8 strings, and a walk that follows the index's external links.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._exceptions import CampaignError

if TYPE_CHECKING:
    import h5py

_CHUNK_BYTES = 1 << 20


# --------------------------------------------------------------------------- attributes
def _encode_attr(value: Any) -> Any:
    """Attribute value as HDF5 can store it: mappings and lists become JSON text."""
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, default=_json_default)
    if isinstance(value, Path):
        return str(value)
    if value is None:
        return "null"
    return value


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def _decode_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, str):
        if value == "null":
            return None
        if value[:1] in "{[":
            with contextlib.suppress(ValueError):
                return json.loads(value)
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _attrs(obj: h5py.HLObject) -> dict[str, Any]:
    return {str(k): _decode_attr(v) for k, v in obj.attrs.items()}


# --------------------------------------------------------------------------- datasets
COMPRESSIONS: tuple[str, ...] = ("auto", "gzip", "none")
#: floating-point series that "auto" compresses: regular times, sigmas of few distinct values
_REGULAR_FLOATS = frozenset({"time_s", "sigma_mm"})
#: gzip level 1 + shuffle, HDF5's own filters (readable by every HDF5 tool)
_GZIP: dict[str, Any] = {"compression": "gzip", "compression_opts": 1, "shuffle": True}


def _filters(name: str, values: np.ndarray, compression: str) -> dict[str, Any]:
    """HDF5 filter keywords of a series under a compression policy.

    ``gzip``: every series. ``none``: none (chunked only). ``auto``: integer, boolean and
    text series, times and sigmas (they shrink 100-fold); the other floating-point
    series - measured coordinates, poses, covariances, uncertainties, errors - stay
    unfiltered: gzip saves 15-35 % of their noise at 10-50 times the write time
    (docs/performance.md).
    """
    if compression == "gzip" or (compression == "auto" and (values.dtype.kind != "f"
                                                            or name in _REGULAR_FLOATS)):
        return dict(_GZIP)
    return {}


def _put(group: h5py.Group, name: str, values: np.ndarray, unit: str, compression: str = "auto"
         ) -> h5py.Dataset:
    """Write a chunked, resizable series with its ``unit`` attribute (filters: :func:`_filters`)."""
    values = np.asarray(values)
    if values.dtype.kind == "U":
        values = _encode_strings(values)
    if values.dtype == object:
        raise CampaignError(f"dataset {group.name}/{name}: object arrays cannot be stored")
    if values.ndim == 0:
        dset = group.create_dataset(name, data=values)
    else:
        row_bytes = max(1, values.itemsize * math.prod(values.shape[1:]))
        rows = max(1, min(max(values.shape[0], 1), _CHUNK_BYTES // row_bytes))
        layout = {"chunks": (rows, *values.shape[1:]), "maxshape": (None, *values.shape[1:]),
                  **_filters(name, values, compression)}
        constant = _constant_value(values)
        if constant is not None:
            # every element the same bits (no exported sigmas: NaN; one sigma for all): the
            # dataset's fill value holds it and no chunk is written - any HDF5 reader returns
            # the value everywhere, without deflating or inflating 69 MB of one number
            dset = group.create_dataset(name, shape=values.shape, dtype=values.dtype, fillvalue=constant,
                                        **layout)
        else:
            dset = group.create_dataset(name, data=values, **layout)
    dset.attrs["unit"] = unit
    return dset


#: series shorter than this are written as they are, even when constant
_CONSTANT_MIN_VALUES = 4096


def _constant_value(values: np.ndarray) -> np.generic | None:
    """Return the single value of a long series whose elements all have the same bits, else None."""
    if values.size < _CONSTANT_MIN_VALUES or values.itemsize not in (1, 2, 4, 8) or values.dtype.fields:
        return None
    bits = np.ascontiguousarray(values).reshape(-1).view(f"u{values.itemsize}")
    head = bits[:_CONSTANT_MIN_VALUES]  # noisy series leave here, without a pass over all of it
    if head.min() != head.max() or bits.min() != bits.max():
        return None
    return values.reshape(-1)[0]


def _encode_strings(values: np.ndarray) -> np.ndarray:
    """Fixed-length UTF-8 bytes for a string array (one encode per distinct value)."""
    import pandas as pd

    codes, uniques = pd.factorize(np.asarray(values).reshape(-1))
    encoded = [str(u).encode("utf-8") for u in uniques]
    width = max((len(e) for e in encoded), default=1) or 1
    table = np.array(encoded or [b""], dtype=f"S{width}")
    return table[codes].reshape(np.shape(values)) if len(codes) else np.empty(np.shape(values), f"S{width}")


def _decode_strings(values: np.ndarray) -> np.ndarray:
    """Object array of str from fixed-length bytes (one decode per distinct value)."""
    codes, uniques = _decode_codes(values)
    return uniques[codes] if len(codes) else np.empty(0, dtype=object)


def _decode_codes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-value codes (n,) and the distinct decoded strings (object array) of fixed-length bytes.

    Short ids (<= 8 bytes, the usual case) are hashed as 64-bit integers instead of
    sorted as strings; codes follow first appearance in that case.
    """
    import pandas as pd

    flat = np.asarray(values).reshape(-1)
    if not len(flat):
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=object)
    if flat.dtype.itemsize <= 8:
        keys = np.ascontiguousarray(flat.astype("S8")).view(np.uint64)
        codes, unique_keys = pd.factorize(keys)
        uniques = np.ascontiguousarray(np.asarray(unique_keys, dtype=np.uint64)).view("S8")
    else:
        uniques, codes = np.unique(flat, return_inverse=True)
    table = np.array([u.decode("utf-8") for u in uniques], dtype=object)
    return np.asarray(codes).reshape(-1), table


def walk(group: h5py.Group, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Yield ``(relative name, object)`` for everything below ``group``, following external links.

    ``visititems`` stops at links; a campaign index reaches its run files through them.
    """
    for key in group:
        obj = group[key]
        name = f"{prefix}{key}"
        yield name, obj
        if hasattr(obj, "keys"):
            yield from walk(obj, name + "/")
