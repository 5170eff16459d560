"""Read any DCC back: its schema version, validity against the vendored schema, results and signature.

:func:`read_dcc` parses a DCC (metro's or another writer's), validates it against
the vendored DCC 3.2.0 schema (a DCC of another schema version is reported as such,
with what the 3.2.0 schema finds), lists every measured quantity of its results
(value, unit, U and k, limit and conformity where stated) and verifies an enveloped
XML signature when there is one.
"""

from __future__ import annotations

import base64
import binascii
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._dcc import DccError
from ._dcc_model import DSI_UNITS
from ._dcc_schema import DCC_NS, DS_NS, SCHEMA_VERSION, SI_NS, schema_errors

_NS = {"dcc": DCC_NS, "si": SI_NS, "ds": DS_NS}


@dataclass(frozen=True)
class DccRow:
    """One measured quantity of a DCC's results (every field as written, ``""`` when absent).

    Attributes
    ----------
    result : str
        The result's name.
    section : str
        The name of the measurement result it belongs to (metro: one per robot state).
    name : str
        The quantity's name (or its D-SI label).
    label : str
        The D-SI label (metro writes the characteristic key, ``AT_p_mm``).
    value, unit : str
        Value (several, space-separated, for a list) and D-SI unit.
    expanded_u, coverage_factor : str
        Expanded uncertainty and its coverage factor k.
    limit : str
        Upper acceptance limit.
    conformity : str
        ``pass``, ``fail``, ``conditionalPass`` ...
    ident : str
        The quantity's XML id.
    ref_type : str
        Its ``refType`` (``basic_measuredValue``; metro: ``metro_cycles`` for a result's cycles n).
    """

    result: str
    name: str
    label: str
    value: str
    unit: str
    expanded_u: str
    coverage_factor: str
    limit: str
    conformity: str
    ident: str = ""
    ref_type: str = ""
    section: str = ""


@dataclass(frozen=True, eq=False)
class DccReading:
    """What :func:`read_dcc` found.

    Attributes
    ----------
    path : str
    schema_version : str
        As the file declares it.
    errors : tuple of str
        Problems found by the vendored 3.2.0 schema (empty: valid).
    identifier : str
        The unique identifier (certificate number).
    rows : tuple of DccRow
    signature : str
        ``""`` (unsigned), ``"valid"`` or ``"invalid: <why>"``.
    signer : str
        The signing certificate's subject, when signed.
    document_name : str
    document : bytes
        The embedded document (the PDF report), ``b""`` when none.
    """

    path: str
    schema_version: str
    errors: tuple[str, ...]
    identifier: str
    rows: tuple[DccRow, ...]
    signature: str = ""
    signer: str = ""
    document_name: str = ""
    document: bytes = b""

    @property
    def valid(self) -> bool:
        """True when the file is a DCC 3.2.0, valid against the schema, and any signature verifies."""
        return (self.schema_version == SCHEMA_VERSION and not self.errors
                and self.signature in ("", "valid"))


def format_dsi_unit(unit: str) -> str:
    r"""Return a D-SI unit the way metro prints units (``\milli\metre`` -> ``mm``), else as written.

    Examples
    --------
    >>> format_dsi_unit(r"\milli\metre"), format_dsi_unit(r"\kelvin")
    ('mm', 'kelvin')
    """
    known = {dsi: unit for unit, dsi in DSI_UNITS.items()}
    return known.get(unit, unit.replace("\\", " ").strip() or "—")


def _first(element: Any, path: str) -> str:
    found = element.find(path, _NS)
    return "" if found is None or found.text is None else " ".join(found.text.split())


def _name(element: Any) -> str:
    contents = element.findall("dcc:name/dcc:content", _NS)
    english = [c for c in contents if c.get("lang") in (None, "en")]
    chosen = (english or contents)[:1]
    return " ".join((chosen[0].text or "").split()) if chosen else ""


def _values(quantity: Any) -> tuple[str, str, str, str, str]:
    """(label, value, unit, U, k) of a quantity's D-SI element (real, realListXMLList, hybrid)."""
    real = quantity.find("si:real", _NS)
    if real is not None:
        return (_first(real, "si:label"), _first(real, "si:value"), _first(real, "si:unit"),
                _first(real, "si:expandedUnc/si:uncertainty"),
                _first(real, "si:expandedUnc/si:coverageFactor"))
    listed = quantity.find("si:realListXMLList", _NS)
    if listed is None:
        listed = quantity.find("si:hybrid/si:realListXMLList", _NS)
    if listed is not None:
        return (_first(listed, "si:labelXMLList"), _first(listed, "si:valueXMLList"),
                _first(listed, "si:unitXMLList"),
                _first(listed, "si:expandedUncXMLList/si:uncertaintyXMLList"),
                _first(listed, "si:expandedUncXMLList/si:coverageFactorXMLList"))
    return "", "", "", "", ""


def _rows(root: Any) -> tuple[DccRow, ...]:
    out = []
    for result in root.iterfind(".//dcc:measurementResults//dcc:results/dcc:result", _NS):
        result_name = _name(result)
        section = _name(next(result.iterancestors(f"{{{DCC_NS}}}measurementResult")))
        for quantity in result.iterfind(".//dcc:quantity", _NS):
            if any(a.tag == f"{{{DCC_NS}}}metaData" for a in quantity.iterancestors()):
                continue  # a limit or calibration value stated about another quantity
            label, value, unit, u, k = _values(quantity)
            if not value:
                continue
            meta = quantity.find("dcc:measurementMetaData/dcc:metaData[dcc:conformity]", _NS)
            if meta is None:
                meta = quantity.find("dcc:measurementMetaData/dcc:metaData[dcc:conformityXMLList]", _NS)
            conformity = limit = ""
            if meta is not None:
                conformity = _first(meta, "dcc:conformity") or _first(meta, "dcc:conformityXMLList")
                upper = meta.find("dcc:data/dcc:quantity[@refType='basic_acceptanceLimitUpper']", _NS)
                if upper is not None:
                    limit = _values(upper)[1]
            out.append(DccRow(result_name, _name(quantity) or label, label, value, unit, u, k, limit,
                              conformity, quantity.get("id", ""), quantity.get("refType", ""), section))
    return tuple(out)


def _verify(data: bytes, cert: str | Path | None) -> tuple[str, str]:
    """Verify the enveloped signature: against ``cert`` when given, else the one embedded in it."""
    from cryptography import x509
    from lxml import etree
    from signxml import XMLVerifier
    from signxml.exceptions import InvalidInput, InvalidSignature

    root = etree.fromstring(data)
    embedded = root.find("ds:Signature/ds:KeyInfo/ds:X509Data/ds:X509Certificate", _NS)
    if cert is not None:
        try:
            pem = Path(cert).read_bytes()
        except OSError as exc:
            raise DccError(f"{cert}: cannot read the certificate ({exc.strerror or exc})") from None
    elif embedded is not None and embedded.text:
        body = "".join(embedded.text.split())
        pem = ("-----BEGIN CERTIFICATE-----\n" + body + "\n-----END CERTIFICATE-----\n").encode()
    else:
        return "invalid: no certificate in the signature (give the signer's certificate)", ""
    try:
        signer = x509.load_pem_x509_certificate(pem).subject.rfc4514_string()
    except ValueError as exc:
        raise DccError(f"{cert or 'the signature'}: not a PEM X.509 certificate ({exc})") from None
    try:
        XMLVerifier().verify(data, x509_cert=pem.decode("ascii"), expect_references=1)
    except (InvalidSignature, InvalidInput, ValueError) as exc:
        return f"invalid: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", signer
    return "valid", signer


def read_dcc(path: str | Path, cert: str | Path | None = None) -> DccReading:
    """Read, validate and (when signed) verify a DCC file.

    Parameters
    ----------
    path : str or Path
    cert : str or Path, optional
        The signer's X.509 certificate (PEM) to verify the signature against; without it
        the certificate embedded in the signature is used (integrity only: who signed is
        then what the file says).

    Returns
    -------
    DccReading

    Raises
    ------
    DccError
        Not readable, not XML, or not a DCC.
    """
    from lxml import etree

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DccError(f"{path}: {exc.strerror or exc}") from None
    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise DccError(f"{path}: line {exc.lineno}: not XML ({exc.msg})") from None
    if root.tag != f"{{{DCC_NS}}}digitalCalibrationCertificate":
        raise DccError(f"{path}: not a DCC (root element {etree.QName(root).localname!r}, "
                       f"namespace {etree.QName(root).namespace or 'none'})")
    signature, signer = "", ""
    if root.find("ds:Signature", _NS) is not None:
        signature, signer = _verify(data, cert)
    document = root.find("dcc:document", _NS)
    blob, name = b"", ""
    if document is not None:
        name = _first(document, "dcc:fileName")
        try:
            blob = base64.b64decode("".join((document.findtext("dcc:dataBase64", "", _NS)).split()))
        except binascii.Error:
            blob = b""
    return DccReading(str(path), root.get("schemaVersion", ""), tuple(schema_errors(root)),
                      _first(root, "dcc:administrativeData/dcc:coreData/dcc:uniqueIdentifier"),
                      _rows(root), signature, signer, name, blob)
