"""The vendored DCC 3.2.0 schema (PTB) and offline validation.

The schema files ship in ``reports/schemas/dcc/`` (their origin and licence in its
README.md) and are read through :mod:`importlib.resources`.  ``dcc_3_2_0.xsd``
imports the D-SI and XML-signature schemas by URL; those namespaces are mapped to
the vendored files and xmlschema is told to open local files only, so validation
never reaches the network.
"""

from __future__ import annotations

import contextlib
import functools
from importlib import resources
from typing import Any

SCHEMA_VERSION = "3.2.0"
DCC_NS = "https://ptb.de/dcc"
SI_NS = "https://ptb.de/si"
DS_NS = "http://www.w3.org/2000/09/xmldsig#"
_FILES = {"dcc": "dcc_3_2_0.xsd", SI_NS: "dsi_2_1_0.xsd", DS_NS: "ds_0_1.xsd"}
_KEEP = contextlib.ExitStack()  # keeps the files of a zipped install extracted while the process lives


@functools.lru_cache(maxsize=1)
def dcc_schema() -> Any:
    """Return the DCC 3.2.0 schema (an ``xmlschema.XMLSchema``), loaded once (~0.8 s).

    Returns
    -------
    xmlschema.XMLSchema
    """
    import xmlschema

    folder = resources.files("metro.reports").joinpath("schemas", "dcc")
    paths = {key: str(_KEEP.enter_context(resources.as_file(folder.joinpath(name))))
             for key, name in _FILES.items()}
    locations = {ns: paths[ns] for ns in (SI_NS, DS_NS)}
    return xmlschema.XMLSchema(paths["dcc"], locations=locations, allow="local")


def schema_errors(root: Any, limit: int = 20) -> list[str]:
    """Validate an lxml element tree against the vendored DCC 3.2.0 schema.

    Parameters
    ----------
    root : lxml.etree._Element or _ElementTree
    limit : int
        At most this many errors are returned.

    Returns
    -------
    list of str
        ``"<path>: <reason>"`` per error; empty when valid.
    """
    out = []
    for error in dcc_schema().iter_errors(root):
        out.append(f"{error.path or '/'}: {error.reason or error.message}")
        if len(out) >= limit:
            break
    return out
