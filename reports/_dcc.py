"""Write a report's Digital Calibration Certificate (PTB DCC 3.2.0, XML) beside its PDF.

:func:`dcc_xml` turns the report's :class:`reports._dcc_model.DccRecord` (the same
report model the PDF is drawn from) and the PDF's bytes into a DCC: the
administrative data (software, core data, laboratory, responsible persons,
customer, item, statements of the decision rule and of conformity per limit), one
measurement result per robot state (methods, software, instrument, influence
conditions, one result per ISO 9283 characteristic with its D-SI value, U (k = 2)
and limit), and the PDF as the DCC's document.  It is validated against the vendored
schema before anything is written (:func:`write_dcc`); an invalid DCC is a bug
(:class:`DccError`), never a file.  ``sign`` adds an enveloped XML signature (signxml).
"""

from __future__ import annotations

import base64
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from metro.core import atomic_path

from ._dcc_model import (
    CONDITION_REFTYPES,
    DECISION_NORMS,
    DSI_UNITS,
    GUM,
    METHOD_REFERENCE,
    DccCondition,
    DccRecord,
    DccResult,
)
from ._dcc_schema import DCC_NS, SCHEMA_VERSION, SI_NS, schema_errors
from ._exceptions import ReportError
from ._model import Report

_DECIMAL = re.compile(r"[-+]?((\d*\.\d+)|(\d+\.\d*)|(\d+\.?))([Ee][-+]?\d+)?")
ROBOT_CLASS = "6-DOF parallel robot (hexapod)"


class DccError(ReportError):
    """A DCC cannot be written: required fields not stated, or (a bug) the XML is not schema-valid."""


class DccMissing(DccError):
    """The campaign does not state fields the DCC schema requires (``fields``: metadata field names)."""

    def __init__(self, fields: Iterable[str]) -> None:
        self.fields = tuple(fields)
        super().__init__(f"no DCC: not stated: {', '.join(self.fields)}")


def _d(tag: str) -> str:
    return f"{{{DCC_NS}}}{tag}"


def _s(tag: str) -> str:
    return f"{{{SI_NS}}}{tag}"


class _Builder:
    """Small helpers around lxml.etree.SubElement for the DCC's recurring shapes."""

    def __init__(self, lang: str) -> None:
        from lxml import etree

        self.etree = etree
        self.lang = lang

    def el(self, parent: Any, tag: str, text: str | None = None, **attrs: str) -> Any:
        element = self.etree.SubElement(parent, tag if tag.startswith("{") else _d(tag),
                                        {k: v for k, v in attrs.items() if v})
        if text is not None:
            element.text = text
        return element

    def text(self, parent: Any, tag: str, *contents: str, **attrs: str) -> Any:
        element = self.el(parent, tag, **attrs)
        for content in contents:
            self.el(element, "content", content, lang=self.lang)
        return element

    def real(self, parent: Any, value: str, unit: str, label: str = "", expanded_u: str = "") -> Any:
        if not _DECIMAL.fullmatch(value):
            raise DccError(f"DCC: the printed number {value!r} is not a decimal (a bug: report it)")
        real = self.el(parent, _s("real"))
        if label:
            self.el(real, _s("label"), label)
        self.el(real, _s("value"), value)
        self.el(real, _s("unit"), DSI_UNITS[unit])
        if expanded_u:
            unc = self.el(real, _s("expandedUnc"))
            self.el(unc, _s("uncertainty"), expanded_u)
            self.el(unc, _s("coverageFactor"), "2")
            self.el(unc, _s("coverageProbability"), "0.95")
            self.el(unc, _s("distribution"), "normal")
        return real

    def quantity(self, parent: Any, name: str, value: str, unit: str, **attrs: str) -> Any:
        quantity = self.el(parent, "quantity", **attrs)
        self.text(quantity, "name", name)
        self.real(quantity, value, unit)
        return quantity

    def software(self, parent: Any, record: DccRecord) -> None:
        software = self.el(parent, "software")
        self.text(software, "name", "metro")
        self.el(software, "release", record.software)
        self.el(software, "type", "application")
        self.text(software, "description", "metro: metrology of 6-DOF parallel robots (open source); "
                  "wrote this DCC and the PDF it carries from one report model")


def _number(value: float) -> str:
    return f"{value:.6g}"


def _administrative(b: _Builder, root: Any, record: DccRecord) -> None:
    admin = b.el(root, "administrativeData")
    b.software(b.el(admin, "dccSoftware"), record)
    core = b.el(admin, "coreData")
    b.el(core, "countryCodeISO3166_1", record.country)
    b.el(core, "usedLangCodeISO639_1", record.language)
    b.el(core, "mandatoryLangCodeISO639_1", record.language)
    b.el(core, "uniqueIdentifier", record.certificate_number)
    b.el(core, "beginPerformanceDate", record.begin_date)
    b.el(core, "endPerformanceDate", record.end_date)
    b.el(core, "performanceLocation", record.performance_location)
    if record.issue_date:
        b.el(core, "issueDate", record.issue_date)
    item = b.el(b.el(admin, "items"), "item")
    b.text(item, "name", record.robot or ROBOT_CLASS)
    if record.robot:
        b.text(item, "description", ROBOT_CLASS)
    b.text(b.el(item, "manufacturer"), "name", record.robot_manufacturer)
    ids = b.el(item, "identifications")
    for issuer, value, name in (("manufacturer", record.robot_serial, "serial number"),
                                ("other", record.controller, "controller")):
        if value:
            ident = b.el(ids, "identification")
            b.el(ident, "issuer", issuer)
            b.el(ident, "value", value)
            b.text(ident, "name", name)
    lab = b.el(b.el(admin, "calibrationLaboratory"), "contact")
    b.text(lab, "name", record.lab)
    where = b.el(lab, "location")
    b.el(where, "countryCode", record.country)
    b.text(where, "further", record.lab_address)
    persons = b.el(admin, "respPersons")
    # no mainSigner: who signs the DCC is not recorded (an XML signature says it, when made)
    for name, role in ((record.operator, "operator: performed the measurement"),
                       (record.reviewer, "reviewer: reviews and signs the certificate")):
        if name:
            person = b.el(persons, "respPerson")
            b.text(b.el(person, "person"), "name", name)
            b.el(person, "role", role)
    customer = b.el(admin, "customer")
    b.text(customer, "name", record.customer)
    b.text(b.el(customer, "location"), "further", record.customer_address)
    _statements(b, b.el(admin, "statements"), record)


def _statements(b: _Builder, statements: Any, record: DccRecord) -> None:
    if record.rule:
        rule = b.el(statements, "statement", refType="basic_conformity")
        b.text(rule, "name", "decision rule")
        for norm in DECISION_NORMS if record.rule == "guarded" else DECISION_NORMS[1:]:
            b.el(rule, "norm", norm)
        source = f" Limits from {record.limits_source}." if record.limits_source else ""
        b.text(rule, "declaration", f"Decision rule: {record.rule_text}.{source}")
    if not record.reviewer:
        # the PDF says DRAFT on every page until a reviewer is named; the DCC says so too
        draft = b.el(statements, "statement")
        b.text(draft, "name", "DRAFT")
        b.text(draft, "declaration", "DRAFT: no reviewer is named (metro annotate --reviewer); this document "
               "has not been reviewed and is not a valid certificate.")
    verdict = b.el(statements, "statement")
    b.text(verdict, "name", "statement of conformity")
    b.text(verdict, "declaration", record.verdict or "no conformity decision")
    for r in record.results:
        if not r.conformity:
            continue
        statement = b.el(statements, "statement", refId=r.ident, refType="basic_conformity")
        b.text(statement, "name", f"{r.label}, {r.group}")
        u = f", U = {r.expanded_u} {r.unit}" if r.expanded_u else ", U not known"
        b.text(statement, "declaration",
               f"{r.value} {r.unit}{u}, limit {r.limit} {r.unit}: {r.decision} ({record.rule} rule)")
        b.el(statement, "conformity", r.conformity)


def _methods(b: _Builder, parent: Any, results: list[DccResult]) -> None:
    methods = b.el(parent, "usedMethods")
    clauses: dict[str, list[str]] = {}
    for r in results:
        clauses.setdefault(r.clause, []).append(r.label)
    for clause, labels in clauses.items():
        method = b.el(methods, "usedMethod")
        norm, _, reference = clause.partition(", ")
        b.text(method, "name", "; ".join(dict.fromkeys(labels)))
        if norm.startswith("ISO"):
            b.el(method, "norm", norm)
            b.el(method, "reference", f"clause {reference}")
        else:
            b.text(method, "description", clause)
    pose = b.el(methods, "usedMethod", refType="metro_poseDerivation")
    b.text(pose, "name", "pose of the platform in the robot's base frame, and its error")
    b.text(pose, "description", "each frame's 6-DOF platform2base pose (x, y, z in mm; α, β, γ in deg, "
           "R = Rz(γ)·Ry(β)·Rx(α)) from the instrument's target coordinates (circle or rigid layout fits "
           "of the base and platform targets, or the instrument's own 6-DOF poses); error = measured − "
           "commanded pose; only measured poses enter the results")
    b.el(pose, "reference", METHOD_REFERENCE)
    unc = b.el(methods, "usedMethod", refType="basic_uncertainty")
    b.text(unc, "name", "expanded uncertainty")
    b.text(unc, "description", "U = k·u_c with k = 2 (about 95 % for a normal distribution); u_c combines "
           "the instrument's part (the 6×6 pose covariance propagated to first order from the target "
           "coordinates) and the finite number of cycles (type A) in quadrature")
    b.el(unc, "norm", GUM)
    b.el(unc, "norm", "JCGM 102:2011")


def _equipment(b: _Builder, parent: Any, record: DccRecord) -> None:
    if not record.instrument:
        return
    equipment = b.el(b.el(parent, "measuringEquipments"), "measuringEquipment", refType="basic_normalUsed")
    b.text(equipment, "name", record.instrument)
    if record.instrument_certificate:
        dated = f", dated {record.instrument_certificate_date}" if record.instrument_certificate_date else ""
        b.text(equipment, "description", f"calibration certificate {record.instrument_certificate}{dated}")
    if record.instrument_serial:
        ident = b.el(b.el(equipment, "identifications"), "identification")
        b.el(ident, "issuer", "manufacturer")
        b.el(ident, "value", record.instrument_serial)
        b.text(ident, "name", "serial number")
    if record.accuracy:
        quantity = b.el(b.el(equipment, "measuringEquipmentQuantities"), "measuringEquipmentQuantity",
                        refType="metro_accuracyStatement")
        b.text(quantity, "name", "accuracy statement")
        b.text(quantity, "noQuantity", record.accuracy)


def _condition(b: _Builder, parent: Any, c: DccCondition) -> None:
    condition = b.el(parent, "influenceCondition", refType=CONDITION_REFTYPES.get(c.key, ""))
    b.text(condition, "name", c.name)
    if c.note:
        b.text(condition, "description", c.note)
    data = b.el(condition, "data")
    if c.value is not None:
        b.quantity(data, c.name, _number(c.value), c.unit)
    else:
        b.quantity(data, f"{c.name} min", _number(c.low), c.unit)
        b.quantity(data, f"{c.name} max", _number(c.high), c.unit)


def _result(b: _Builder, parent: Any, r: DccResult, rule: str) -> None:
    result = b.el(parent, "result", refType="metro_characteristic")
    b.text(result, "name", r.label)
    where = f"{r.points} frames" if r.key.startswith("max_error") else f"{r.cycles} cycles, {r.points} points"
    b.text(result, "description", f"{r.clause}; worst run {r.run} ({where})")
    data = b.el(result, "data")
    quantity = b.el(data, "quantity", id=r.ident, refType="basic_measuredValue")
    b.text(quantity, "name", r.label)
    b.real(quantity, r.value, r.unit, label=r.key, expanded_u=r.expanded_u)
    if r.conformity:
        meta = b.el(b.el(quantity, "measurementMetaData"), "metaData", refType="basic_conformity")
        b.text(meta, "declaration", f"{r.decision} ({rule} rule)")
        b.el(meta, "conformity", r.conformity)
        b.quantity(b.el(meta, "data"), "upper acceptance limit", r.limit, r.unit,
                   refType="basic_acceptanceLimitUpper")
    if not r.key.startswith("max_error"):
        b.quantity(data, "cycles n", str(r.cycles), "1", refType="metro_cycles")


def _measurement_results(b: _Builder, root: Any, record: DccRecord) -> None:
    results = b.el(root, "measurementResults")
    for group in dict.fromkeys(r.group for r in record.results):
        mine = [r for r in record.results if r.group == group]
        mr = b.el(results, "measurementResult", refType="metro_robotState")
        b.text(mr, "name", f"ISO 9283 characteristics, robot {group}")
        b.text(mr, "description", "the worst run of the robot state gives each value; measured values only")
        _methods(b, mr, mine)
        b.software(b.el(mr, "usedSoftware"), record)
        _equipment(b, mr, record)
        if record.conditions:
            conditions = b.el(mr, "influenceConditions")
            for c in record.conditions:
                _condition(b, conditions, c)
        listed = b.el(mr, "results")
        for r in mine:
            _result(b, listed, r, record.rule)


def dcc_xml(record: DccRecord, pdf: bytes, pdf_name: str = "report.pdf") -> Any:
    """Build the DCC of a report as an lxml element (not yet validated).

    Parameters
    ----------
    record : DccRecord
        ``Report.dcc``; must be complete.
    pdf : bytes
        The PDF report, embedded as the DCC's document.
    pdf_name : str
        Its file name.

    Returns
    -------
    lxml.etree._Element
    """
    if record.missing:
        raise DccMissing(record.missing)
    b = _Builder(record.language)
    root = b.etree.Element(_d("digitalCalibrationCertificate"), {"schemaVersion": SCHEMA_VERSION},
                           nsmap={"dcc": DCC_NS, "si": SI_NS})
    _administrative(b, root, record)
    _measurement_results(b, root, record)
    document = b.el(root, "document")
    b.text(document, "name", "the test report (PDF) this DCC was written with")
    b.el(document, "fileName", pdf_name)
    b.el(document, "mimeType", "application/pdf")
    b.el(document, "dataBase64", base64.b64encode(pdf).decode("ascii"))
    return root


def _read_pem(path: str | Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise DccError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None


def check_signing(key: str | Path, cert: str | Path) -> tuple[bytes, bytes]:
    """Read a PEM private key and X.509 certificate for signing, each checked on its own.

    Returns
    -------
    tuple of bytes
        The key and the certificate, PEM.

    Raises
    ------
    DccError
        A file that cannot be read, is no PEM key / certificate, or a key that is not the
        certificate's.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    key_pem, cert_pem = _read_pem(key, "private key"), _read_pem(cert, "certificate")
    try:
        private = serialization.load_pem_private_key(key_pem, password=None)
    except (ValueError, TypeError) as exc:
        raise DccError(f"{key}: not an unencrypted PEM private key ({str(exc).splitlines()[0]})") from None
    try:
        public = x509.load_pem_x509_certificate(cert_pem).public_key()
    except ValueError as exc:
        raise DccError(f"{cert}: not a PEM X.509 certificate ({str(exc).splitlines()[0]})") from None
    pem = serialization.PublicFormat.SubjectPublicKeyInfo
    if private.public_key().public_bytes(serialization.Encoding.PEM, pem) != public.public_bytes(
            serialization.Encoding.PEM, pem):
        raise DccError(f"{key}: this private key is not the one of the certificate {cert}")
    return key_pem, cert_pem


def sign(root: Any, key: str | Path, cert: str | Path) -> Any:
    """Return ``root`` with an enveloped XML signature (RSA or EC key, SHA-256; signxml).

    Parameters
    ----------
    root : lxml.etree._Element
    key : str or Path
        Private key, PEM.
    cert : str or Path
        The signer's X.509 certificate, PEM (embedded in the signature).

    Returns
    -------
    lxml.etree._Element
        The signed tree (``ds:Signature`` the root's last child).
    """
    from signxml import XMLSigner
    from signxml.exceptions import SignXMLException

    key_pem, cert_pem = check_signing(key, cert)
    try:
        return XMLSigner(c14n_algorithm="http://www.w3.org/2001/10/xml-exc-c14n#").sign(
            root, key=key_pem, cert=cert_pem)
    except (SignXMLException, ValueError, TypeError) as exc:
        raise DccError(f"{key}: cannot sign with this key and certificate ({exc})") from None


def dcc_bytes(report: Report, pdf_path: str | Path, key: str | Path | None = None,
              cert: str | Path | None = None) -> bytes:
    """Return the report's DCC, schema-valid, as UTF-8 XML bytes.

    Parameters
    ----------
    report : Report
    pdf_path : str or Path
        The report's PDF, embedded byte for byte.
    key, cert : str or Path, optional
        Sign with this private key and certificate (both PEM).

    Returns
    -------
    bytes

    Raises
    ------
    DccMissing
        The campaign does not state a field the schema requires.
    DccError
        The XML does not validate (a bug), or signing failed.
    """
    from lxml import etree

    if report.dcc is None:
        raise DccError("DCC: the report was built without its DCC record (a bug: report it)")
    if (key is None) != (cert is None):
        raise DccError("DCC signature: give both the private key and the certificate")
    pdf_path = Path(pdf_path)
    root = dcc_xml(report.dcc, pdf_path.read_bytes(), pdf_path.name)
    if key is not None:
        root = sign(root, key, cert)
    errors = schema_errors(root)
    if errors:
        raise DccError(f"DCC not valid against the DCC {SCHEMA_VERSION} schema (a bug: report it): "
                       f"{errors[0]}" + (f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def write_dcc(report: Report, path: str | Path, pdf_path: str | Path, key: str | Path | None = None,
              cert: str | Path | None = None) -> Path:
    """Validate the report's DCC and write it atomically to ``path``.

    Parameters
    ----------
    report : Report
    path : str or Path
        The DCC file (``OUT.dcc.xml``).
    pdf_path : str or Path
        The report's PDF (embedded).
    key, cert : str or Path, optional
        Sign with this private key and certificate (both PEM).

    Returns
    -------
    Path

    Raises
    ------
    DccMissing, DccError
        See :func:`dcc_bytes`; nothing is written then.
    """
    data = dcc_bytes(report, pdf_path, key, cert)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path
