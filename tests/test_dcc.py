"""The Digital Calibration Certificate (PTB DCC 3.2.0): written beside the PDF, schema-valid, read back.

Checked as a user would: `metro report`, `metro dcc` and `metro dcc-check` on a campaign
made by `metro simulate`/`ingest`/`pose`; the DCC's values against page 1 of the PDF
(pdftotext, parsed here); the PTB example DCC; signatures made with a key generated here.
"""

from __future__ import annotations

import base64
import dataclasses
import re
import shutil
import socket
import subprocess
from pathlib import Path

import pytest
import tomllib
from click.testing import CliRunner
from lxml import etree

from metro import metrology, reports
from metro.cli.main import metro
from metro.reports import Specification, build_report_from_inputs, example_inputs

REPO = Path(__file__).resolve().parent.parent
PTB_EXAMPLE = REPO / "tests" / "data" / "dcc" / "ptb_dcc_gp_temperature_typical_v12.xml"
needs_poppler = pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils not installed")
CREATED = "2026-12-20 10:00 UTC"
NS = {"dcc": "https://ptb.de/dcc", "si": "https://ptb.de/si"}
ANNOTATIONS = ["--operator", "A. Tester", "--reviewer", "B. Reviewer", "--lab", "Robot lab",
               "--lab-address", "Musterstr. 1, 12345 Musterstadt", "--lab-country", "DE",
               "--customer", "ACME Robots", "--customer-address", "Road 2, 54321 Town",
               "--measured-at", "laboratory", "--robot-manufacturer", "Hexa GmbH", "--robot-serial", "HX-1",
               "--controller", "C-887 fw 2.1", "--instrument", "Leica AT960", "--instrument-serial", "LT-7",
               "--instrument-certificate", "D-K-15000-01-00",
               "--instrument-certificate-date", "2026-03-01", "--certificate-number", "CERT-2026-7",
               "--measurement-date", "2026-12-20",
               "--temperature-c", "20.1", "--humidity-pct", "45"]


def _invoke(args: list[str], code: int = 0) -> str:
    result = CliRunner().invoke(metro, [str(a) for a in args])
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    return result.output


def _demo_metadata() -> dict:
    """The demo campaign's certificate metadata, as its manifest states it."""
    manifest = tomllib.loads((REPO / "sample_data" / "campaign" / "campaign.toml").read_text("utf-8"))
    return {"operator": manifest["campaign"]["operator"], "lab": manifest["campaign"]["lab"],
            **manifest["certificate"]}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A one-run circle campaign (metro simulate -> ingest -> pose) and a specification file."""
    root = tmp_path_factory.mktemp("dcc")
    out, path = root / "sim", root / "campaign.h5"
    _invoke(["simulate", "--errors", REPO / "sample_data" / "errors" / "paper_table1.toml", "--trajectory",
             "circle", "--radius-mm", "20", "--frequency-hz", "0.5", "--cycles", "3", "--samples-per-cycle",
             "24", "--effects", "typical", "--seed", "1", "--formats", "points", "-o", out])
    _invoke(["ingest", out / "targets_points.csv", "-o", path, "--run", "circle20", "--commands",
             out / "commands.csv", "--truth", out / "truth.csv", "--layout", out / "layout.toml",
             "--robot", REPO / "sample_data" / "robots" / "lab_hexapod.toml"])
    _invoke(["pose", path, "--run", "circle20"])
    spec = root / "spec.toml"
    spec.write_text("[specification]\nAT_p_mm = 0.3\nRT_p_mm = 0.05\n", encoding="utf-8")
    return path, spec


def _copy(campaign, tmp_path, annotations=ANNOTATIONS):
    path, spec = campaign
    mine = tmp_path / "campaign.h5"
    metrology.Campaign(path).copy_to(mine)  # the index and its run files
    _invoke(["annotate", mine, *annotations, "--spec", spec])
    return mine


def _page_one_rows(pdf: Path) -> dict[tuple[str, str], tuple[str, str, str, str]]:
    """(label, robot state) -> (value, U, limit, decision) as page 1 of the PDF prints them.

    Page 1's results table of a campaign with one robot state: caption "Results (as found)",
    columns characteristic, unit, limit, n, value, U (k = 2), decision.
    """
    text = subprocess.run(["pdftotext", "-f", "1", "-l", "1", "-layout", str(pdf), "-"],
                          capture_output=True, text=True, check=True).stdout
    state = re.search(r"Results \((as found|after compensation)\)", text)
    assert state, text
    rows = {}
    for line in text.splitlines():
        match = re.match(r"\s*(?P<label>\S.*?\))\s{2,}(?P<unit>mm|deg)\s+(?P<limit>\S+)\s+(?P<n>\S+)\s+"
                         r"(?P<value>-?\d+(?:\.\d+)?)\s+(?P<u>not known|\d+(?:\.\d+)?)\s+"
                         r"(?P<decision>pass|fail|not proven)\s*$", line)
        if match:
            u = "" if match["u"] == "not known" else match["u"]
            rows[(match["label"], state[1])] = (match["value"], u, match["limit"], match["decision"])
    return rows


# ---------------------------------------------------------------------------- writing
@needs_poppler
def test_report_writes_a_valid_dcc_with_the_numbers_of_page_one_and_the_pdf_inside(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    printed = _invoke(["report", path, "-o", tmp_path / "report", "--format", "pdf"])
    dcc_path, pdf_path = tmp_path / "report.dcc.xml", tmp_path / "report.pdf"
    assert f"wrote {dcc_path}" in printed
    assert "no DCC" not in printed
    reading = reports.read_dcc(dcc_path)
    assert reading.schema_version == "3.2.0"
    assert reading.errors == ()
    assert reading.valid
    assert reading.identifier == "CERT-2026-7"
    assert reading.document_name == "report.pdf"
    assert reading.document == pdf_path.read_bytes()  # byte for byte
    # page 1 of the PDF, parsed from its text: every row it prints is in the DCC with the same strings
    page = _page_one_rows(pdf_path)
    assert len(page) >= 2
    in_dcc = {(r.name, r.section.rsplit("robot ", 1)[-1]): r for r in reading.rows
              if r.ref_type == "basic_measuredValue"}
    conformity = {"pass": ("pass",), "fail": ("fail",), "not proven": ("conditionalPass", "conditionalFail"),
                  "no limit": ("",)}
    for (label, group), (value, u, limit, decision) in page.items():
        row = in_dcc[(label, group)]
        assert (row.value, row.expanded_u, row.limit) == (value, u, limit), label
        assert row.unit in (r"\milli\metre", r"\degree")
        assert row.coverage_factor == ("2" if u else "")
        assert row.conformity in conformity[decision], label
    # what the administrative data says, read with lxml (not metro's reader)
    root = etree.parse(str(dcc_path)).getroot()
    core = root.find("dcc:administrativeData/dcc:coreData", NS)
    assert core.findtext("dcc:uniqueIdentifier", namespaces=NS) == "CERT-2026-7"
    assert core.findtext("dcc:countryCodeISO3166_1", namespaces=NS) == "DE"
    assert core.findtext("dcc:beginPerformanceDate", namespaces=NS) == "2026-12-20"
    assert core.findtext("dcc:endPerformanceDate", namespaces=NS) == "2026-12-20"
    assert core.findtext("dcc:performanceLocation", namespaces=NS) == "laboratory"
    roles = [r.text for r in root.iterfind(".//dcc:respPerson/dcc:role", NS)]
    assert len(roles) == 2
    assert roles[1].startswith("reviewer")
    assert root.find(".//dcc:item/dcc:manufacturer/dcc:name/dcc:content", NS).text == "Hexa GmbH"
    assert {e.text for e in root.iterfind(".//dcc:item//dcc:identification/dcc:value", NS)} == {
        "HX-1", "C-887 fw 2.1"}
    unc = root.find(".//si:real/si:expandedUnc", NS)
    assert (unc.findtext("si:coverageFactor", namespaces=NS),
            unc.findtext("si:coverageProbability", namespaces=NS)) == ("2", "0.95")
    embedded = root.findtext("dcc:document/dcc:dataBase64", namespaces=NS)
    assert base64.b64decode(embedded) == pdf_path.read_bytes()


def test_dcc_read_back_gives_the_campaigns_values(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    _invoke(["dcc", path, "-o", tmp_path / "alone.dcc.xml"])
    reading = reports.read_dcc(tmp_path / "alone.dcc.xml")
    assert reading.valid
    assert not (tmp_path / "alone.pdf").exists()  # the PDF is inside the DCC only
    assert reading.document[:5] == b"%PDF-"
    built = reports.build_report(path)
    results = {(r.key, r.group): r for r in reports.characteristics(_context(path))}
    read = {(r.label, r.section.rsplit("robot ", 1)[-1]): r for r in reading.rows
            if r.ref_type == "basic_measuredValue"}
    assert set(read) == set(results)
    for (key, group), result in results.items():
        row = read[(key, group)]
        assert row.value == built.numbers[f"summary-results/{group}/{key}/value"]
        # printed after GUM 7.2.6 (U to two significant digits, the value to the same place):
        # each within half a unit of its last printed digit of the campaign's value
        assert float(row.value) == pytest.approx(result.value, abs=_half_last_digit(row.value))
        assert float(row.expanded_u) == pytest.approx(result.expanded_u, abs=_half_last_digit(row.expanded_u))
    out = _invoke(["dcc-check", tmp_path / "alone.dcc.xml"])
    assert "DCC schema 3.2.0: valid" in out
    at_p = read[("AT_p_mm", "as found")]
    assert re.search(rf"AT_p_mm\s+{re.escape(at_p.value)}\s+mm\s+{re.escape(at_p.expanded_u)} \(k = 2\)", out)


def _half_last_digit(text: str) -> float:
    places = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** -places * (1 + 1e-9)


def _context(path):
    inputs = reports.inputs_from_campaign(path)
    return reports.Context(inputs, reports.specification_of(inputs))


# ---------------------------------------------------------------------------- what is not known
def test_a_campaign_without_a_measurement_date_gets_no_dcc_and_one_line(campaign, tmp_path):
    i = ANNOTATIONS.index("--measurement-date")
    path = _copy(campaign, tmp_path, ANNOTATIONS[:i] + ANNOTATIONS[i + 2:])
    (tmp_path / "report.dcc.xml").write_text("an earlier DCC", encoding="utf-8")
    printed = _invoke(["report", path, "-o", tmp_path / "report"])
    assert (tmp_path / "report.pdf").exists()
    assert (tmp_path / "report.html").exists()
    assert not (tmp_path / "report.dcc.xml").exists()  # the earlier one would not match the new PDF
    lines = [line for line in printed.splitlines() if "DCC" in line]
    assert len(lines) == 1
    assert lines[0].startswith("no DCC written: not stated: date of measurement (--measurement-date)")
    assert "--lab" not in lines[0]
    result = CliRunner().invoke(metro, ["dcc", str(path), "-o", str(tmp_path / "x.dcc.xml")])
    assert result.exit_code == 1
    assert "--measurement-date" in result.output
    assert not (tmp_path / "x.dcc.xml").exists()


def test_every_required_field_is_named_with_its_annotate_option():
    report = build_report_from_inputs(reports.ReportInputs("x.h5", runs=example_inputs(1).runs),
                                      created_utc=CREATED)
    assert set(report.dcc.missing) == {"certificate_number", "measurement_date", "lab", "lab_address",
                                       "lab_country", "measured_at", "customer", "customer_address",
                                       "operator", "robot_manufacturer", "robot_serial"}
    # private on purpose: the CLI's wording of missing DCC fields, shared by two commands; no library path
    # prints it
    from metro.cli._dcc_options import missing_line

    line = missing_line(report.dcc.missing)
    for option in ("--certificate-number", "--measurement-date", "--lab", "--lab-address", "--lab-country",
                   "--measured-at", "--customer", "--customer-address", "--operator", "--robot-manufacturer",
                   "--robot-serial"):
        assert f"({option})" in line
    assert "\n" not in line
    with pytest.raises(reports.DccMissing):
        reports.dcc_bytes(report, PTB_EXAMPLE)


def test_annotate_checks_the_dcc_fields(tmp_path):
    from metro import metrology

    path = tmp_path / "c.h5"
    metrology.Campaign.create(path, {"campaign": "c"})
    for args, message in ((["--lab-country", "Germany"], "lab_country: 'Germany' is not a two-letter"),
                          (["--measured-at", "garage"], "Invalid value for '--measured-at'"),
                          (["--measurement-end-date", "16.12.2026"], "is not a date YYYY-MM-DD")):
        result = CliRunner().invoke(metro, ["annotate", str(path), *args])
        assert result.exit_code != 0, result.output
        assert message in result.output, result.output
    assert "lab_country: DE" in _invoke(["annotate", path, "--lab-country", "de"])


# ---------------------------------------------------------------------------- conformity values
def _inputs_with(meta_extra=None):
    inputs = example_inputs(n_runs=1, seed=4, with_model=False)
    meta = {**inputs.metadata, **_demo_metadata(), **(meta_extra or {})}
    return dataclasses.replace(inputs, metadata=meta)


@pytest.mark.parametrize(("factor", "rule", "decision", "value"), [
    (1.5, "guarded", "pass", "pass"), (-1.5, "guarded", "fail", "fail"),
    (0.5, "guarded", "not proven", "conditionalPass"), (-0.5, "guarded", "not proven", "conditionalFail"),
    (0.5, "simple", "pass", "pass"), (-0.5, "simple", "fail", "fail")])
def test_decisions_map_to_the_schemas_conformity_values(factor, rule, decision, value):
    inputs = _inputs_with()
    base = build_report_from_inputs(inputs, created_utc=CREATED, spec=Specification.none())
    result = next(r for r in base.dcc.results if r.key == "AT_p_mm")
    limit = float(result.value) + factor * float(result.expanded_u)
    spec = Specification({"AT_p_mm": limit}, rule)
    report = build_report_from_inputs(inputs, created_utc=CREATED, spec=spec)
    assert report.dcc.missing == ()
    row = next(r for r in report.dcc.results if r.key == "AT_p_mm" and r.group == "as found")
    assert (row.decision, row.conformity) == (decision, value)
    root = etree.fromstring(_dcc_of(report))
    quantity = root.find(".//dcc:quantity[@id='as_found.AT_p_mm']", NS)
    assert quantity.findtext("dcc:measurementMetaData/dcc:metaData/dcc:conformity", namespaces=NS) == value
    statement = root.find(".//dcc:statements/dcc:statement[@refId='as_found.AT_p_mm']", NS)
    assert statement.findtext("dcc:conformity", namespaces=NS) == value
    limit_q = quantity.find(".//dcc:quantity[@refType='basic_acceptanceLimitUpper']/si:real/si:value", NS)
    assert limit_q.text == report.numbers["summary-results/as found/AT_p_mm/limit"]
    norms = [n.text for n in root.iterfind(".//dcc:statements/dcc:statement/dcc:norm", NS)]
    assert ("ISO 14253-1:2017" in norms) == (rule == "guarded")


def _dcc_of(report, tmp=None) -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        pdf = Path(folder) / "r.pdf"
        pdf.write_bytes(b"%PDF-1.4 stand-in for the report\n")
        return reports.dcc_bytes(report, pdf)


def test_the_demo_certificate_metadata_is_enough_for_a_dcc():
    report = build_report_from_inputs(_inputs_with(), created_utc=CREATED)
    assert report.dcc.missing == ()
    root = etree.fromstring(_dcc_of(report))
    assert root.findtext(".//dcc:coreData/dcc:beginPerformanceDate", namespaces=NS) == "2026-12-14"
    assert root.findtext(".//dcc:coreData/dcc:endPerformanceDate", namespaces=NS) == "2026-12-16"


# ---------------------------------------------------------------------------- schema, offline
def test_validation_never_reaches_the_network(monkeypatch):
    from metro.reports import _dcc_schema

    def refuse(*args, **kwargs):
        raise AssertionError(f"network access attempted: {args}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    _dcc_schema.dcc_schema.cache_clear()
    try:
        reading = reports.read_dcc(PTB_EXAMPLE)
    finally:
        _dcc_schema.dcc_schema.cache_clear()
    assert reading.schema_version == "3.1.1"


def test_an_invalid_dcc_is_an_error_and_never_a_file(tmp_path, monkeypatch):
    from metro.reports import _dcc

    report = build_report_from_inputs(_inputs_with(), created_utc=CREATED)
    build = _dcc.dcc_xml

    def broken(*args, **kwargs):
        root = build(*args, **kwargs)
        core = root.find("dcc:administrativeData/dcc:coreData", NS)
        core.remove(core.find("dcc:uniqueIdentifier", NS))
        return root

    monkeypatch.setattr(_dcc, "dcc_xml", broken)
    pdf = tmp_path / "r.pdf"
    pdf.write_bytes(b"%PDF-1.4\n")
    with pytest.raises(reports.DccError, match="not valid against the DCC 3.2.0 schema"):
        reports.write_dcc(report, tmp_path / "r.dcc.xml", pdf)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.pdf"]


def test_the_schemas_ship_with_metro():
    from importlib import resources

    folder = resources.files("metro.reports").joinpath("schemas", "dcc")
    for name in ("dcc_3_2_0.xsd", "dsi_2_1_0.xsd", "ds_0_1.xsd", "README.md", "LICENSE-pydcc.txt"):
        assert folder.joinpath(name).is_file(), name
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text("utf-8"))
    assert "schemas/dcc/*" in pyproject["tool"]["setuptools"]["package-data"]["metro.reports"]


# ---------------------------------------------------------------------------- other writers' DCCs
def test_the_ptb_example_is_read_and_reported():
    result = CliRunner().invoke(metro, ["dcc-check", str(PTB_EXAMPLE)])
    assert result.exit_code == 1  # not a valid 3.2.0 DCC
    assert "Traceback" not in result.output
    first = result.output.splitlines()[0]
    assert "DCC schema 3.1.1" in first
    assert "3.2.0 schema only" in first
    assert "schemaVersion='3.1.1'" in result.output
    assert "certificate: GP_DCC_temperature_typical_1.2" in result.output
    # the results as written in the file, read here with lxml
    root = etree.parse(str(PTB_EXAMPLE)).getroot()
    error = root.find(".//dcc:quantity[@refType='basic_measurementError']/si:realListXMLList", NS)
    values = " ".join(error.findtext("si:valueXMLList", namespaces=NS).split())
    line = next(x for x in result.output.splitlines() if "Measurement error" in x)
    assert values in line
    assert "0.061 (k = 2)" in line
    assert "pass" in line


def test_not_a_dcc_is_one_line(tmp_path):
    for text, message in (("<a>", "not XML"), ("<a/>", "not a DCC (root element 'a'")):
        bad = tmp_path / "bad.xml"
        bad.write_text(text, encoding="utf-8")
        result = CliRunner().invoke(metro, ["dcc-check", str(bad)])
        assert result.exit_code == 1, result.output
        assert message in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1


# ---------------------------------------------------------------------------- signature
def _key_and_cert(folder: Path, name: str) -> tuple[Path, Path]:
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import rsa
    from cryptography.x509.oid import NameOID

    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=30)).sign(key, hashes.SHA256()))
    key_path, cert_path = folder / f"{name}-key.pem", folder / f"{name}-cert.pem"
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return key_path, cert_path


def test_a_signed_dcc_verifies_and_a_tampered_value_fails(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    key, cert = _key_and_cert(tmp_path, "lab")
    _, other = _key_and_cert(tmp_path, "someone")
    printed = _invoke(["report", path, "-o", tmp_path / "report", "--format", "pdf",
                       "--sign", key, "--cert", cert])
    signed = tmp_path / "report.dcc.xml"
    assert f"wrote {signed}" in printed
    out = _invoke(["dcc-check", signed, "--cert", cert])
    assert "DCC schema 3.2.0: valid" in out
    assert "signature: valid (signer CN=lab)" in out
    assert "signature: valid" in _invoke(["dcc-check", signed])  # the certificate in the file
    assert "signature: invalid" in _invoke(["dcc-check", signed, "--cert", other], code=1)
    # one measured value changed, the file otherwise intact and still schema-valid
    text = signed.read_text(encoding="utf-8")
    value = re.search(r"<si:value>(\d+\.\d+)</si:value>", text)[1]
    tampered = tmp_path / "tampered.dcc.xml"
    halved = f"<si:value>{float(value) / 2:.5f}</si:value>"
    tampered.write_text(text.replace(f"<si:value>{value}</si:value>", halved, 1), encoding="utf-8")
    out = _invoke(["dcc-check", tampered, "--cert", cert], code=1)
    assert "DCC schema 3.2.0: valid" in out
    assert "signature: invalid" in out
    assert reports.read_dcc(tampered, cert=cert).signature.startswith("invalid")
    other_key = tmp_path / "someone-key.pem"
    result = CliRunner().invoke(metro, ["dcc", str(path), "-o", str(tmp_path / "x.xml"),
                                        "--sign", str(other_key), "--cert", str(cert)])
    assert result.exit_code == 1
    assert f"{other_key}: this private key is not the one of the certificate" in result.output
    assert not (tmp_path / "x.xml").exists()
    result = CliRunner().invoke(metro, ["dcc", str(path), "-o", str(tmp_path / "x.xml"), "--sign", str(key)])
    assert result.exit_code == 2
    assert "--sign and --cert go together" in result.output
