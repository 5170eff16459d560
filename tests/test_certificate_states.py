"""The certificate states only what it knows (issue 20, point 5), checked as a user would.

A campaign made by ``metro simulate`` -> ``ingest`` -> ``pose`` with nothing annotated,
then ``metro annotate`` and ``metro report``; page 1 read back with pdftotext.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro import metrology, reports
from metro.cli.main import metro
from metro.reports import format_measurement

needs_poppler = pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils not installed")
REPO = Path(__file__).resolve().parent.parent
# a raw characteristic key (AT_p_mm, RP_a_deg, max_error_z_mm) or a bare max_error_ name
RAW_KEY = re.compile(r"\b(A|R)(P|T)_[a-z]_(mm|deg)\b|max_error")


def _invoke(args: list[str], expect: int = 0) -> CliRunner:
    result = CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == expect, result.output
    return result


def _pages(pdf: Path) -> list[str]:
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True, text=True,
                          check=True).stdout
    return text.split("\f")[:-1]


def _flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    """One simulated sine run (3 cycles), ingested with its commands and posed; nothing annotated."""
    root = tmp_path_factory.mktemp("bare")
    out = root / "sim"
    _invoke(["simulate", "--errors", REPO / "sample_data" / "errors" / "paper_table1.toml", "--trajectory",
             "sine", "--amplitude-mm", "20", "--frequency-hz", "0.5", "--cycles", "3", "--samples-per-cycle",
             "24", "--formats", "points", "--seed", "3", "-o", out])
    path = root / "bare.h5"
    _invoke(["ingest", out / "targets_points.csv", "-o", path, "--run", "sine20", "--commands",
             out / "commands.csv", "--layout", out / "layout.toml", "--robot",
             REPO / "sample_data" / "robots" / "lab_hexapod.toml"])
    _invoke(["pose", path, "--run", "sine20"])
    return path


def _copy(campaign: Path, tmp_path: Path) -> Path:
    target = tmp_path / "c.h5"
    metrology.Campaign(campaign).copy_to(target)  # the index and its run files
    return target


def _spec(tmp_path: Path, limits: dict[str, float]) -> Path:
    path = tmp_path / "spec.toml"
    lines = "".join(f"{k} = {v}\n" for k, v in limits.items())
    path.write_text(f"[specification]\n{lines}", encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- GUM 7.2.6 rounding
@pytest.mark.parametrize(("value", "u", "expected"), [
    (1.97443, 0.0951, ("1.974", "0.095")),     # U to two significant digits, the value to its place
    (1.97443, 0.0996, ("1.97", "0.10")),       # rounding U carries into the next digit: 0.10, not 0.100
    (0.5, 0.0955, ("0.500", "0.096")),         # half up, trailing zeros of the value kept
    (0.20067, 0.11267, ("0.20", "0.11")),
    (0.0004, 0.000123, ("0.00040", "0.00012")),
    (-0.00001, 0.0003, ("-0.00001", "0.00030")),
    (3.14159, 1.0, ("3.1", "1.0")),
    (0.2, 0.995, ("0.2", "1.0")),
    (1234.5, 153.0, ("1230", "150")),          # U of three digits: tens
])
def test_values_are_rounded_to_two_significant_digits_of_u(value, u, expected):
    assert format_measurement(value, u, "mm") == expected


def test_an_unknown_u_leaves_the_value_at_the_unit_precision():
    assert format_measurement(0.123456, float("nan"), "mm") == ("0.12346", "n/a")
    assert format_measurement(0.123456, 0.0, "mm") == ("0.12346", "n/a")
    assert format_measurement(None, 0.05, "mm") == ("n/a", "0.050")


# ---------------------------------------------------------------------------- nothing annotated
@needs_poppler
def test_a_campaign_with_nothing_annotated_says_not_stated_and_draft(campaign, tmp_path):
    import h5py

    path = _copy(campaign, tmp_path)
    with h5py.File(path, "r") as handle:
        created = str(handle.attrs.get("created_utc", ""))
    report = _invoke(["report", path, "-o", tmp_path / "r"])
    pages = _pages(tmp_path / "r.pdf")
    page1 = _flat(pages[0])
    assert "Test certificate (number not stated)" in page1
    assert "Date of measurement not stated" in page1           # never the file's creation time
    for label in ("Test load", "Velocity", "Warm-up", "Customer", "Serial number", "Calibration certificate"):
        assert f"{label} not stated" in page1, label
    assert "Cycles not stated (3 per run evaluated)" in page1
    assert "Accuracy statement not stated (poses derived with 5 µm + 10 µm/m" in page1
    assert "Reviewer not stated" in page1
    # the campaign file was made today: today's date appears only where the report says it was issued
    today = __import__("datetime").datetime.now(__import__("datetime").timezone.utc).date().isoformat()
    assert created.startswith(today)
    assert today not in re.sub(rf"[Ii]ssued {today}T\d\d:\d\dZ", "", page1)
    # DRAFT on every page of the PDF and in the HTML, as long as no reviewer is named
    assert [i for i, page in enumerate(pages) if "DRAFT — not reviewed" not in page] == []
    html = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert 'class="draft-mark"' in html
    assert "DRAFT — not reviewed" in html
    # file paths only in the provenance appendix
    for page in pages[:-1]:
        assert str(tmp_path) not in page
        assert "lab_hexapod.toml" not in page
        assert ".h5" not in page
    assert "No specification was given" in report.stdout


# ---------------------------------------------------------------------------- annotate, printed
@needs_poppler
def test_annotated_fields_and_iso_9283_test_conditions_are_printed(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    _invoke(["annotate", path, "--certificate-number", "C-2026-17", "--measurement-date", "2026-03-02",
             "--lab", "Metrology lab Nord", "--robot-serial", "HX-0042", "--instrument", "Leica AT960",
             "--instrument-serial", "LT-7", "--instrument-certificate", "DAkkS D-K-1",
             "--instrument-certificate-date", "2026-01-15", "--instrument-accuracy", "15 um + 6 um/m (MPE)",
             "--payload-kg", "12.5",
             "--velocity", "50 % of rated", "--cycles", "3", "--warm-up", "30 min at 50 % velocity",
             "--reviewer", "B. Reviewer"])
    _invoke(["report", path, "-o", tmp_path / "r", "--format", "pdf"])
    pages = _pages(tmp_path / "r.pdf")
    page1 = _flat(pages[0])
    for text in ("Test certificate C-2026-17", "Date of measurement 2026-03-02",
                 "Laboratory Metrology lab Nord", "HX-0042", "Leica AT960", "LT-7", "DAkkS D-K-1, dated",
                 "2026-01-15",
                 "15 µm + 6 µm/m (MPE)", "Test load 12.5 kg", "Velocity 50 % of rated",
                 "Cycles 3 programmed; 3 per run evaluated", "Warm-up 30 min at 50 % velocity",
                 "B. Reviewer"):
        assert text in page1, text
    assert not any("DRAFT" in page for page in pages)          # a reviewer is named
    assert "Certificate C-2026-17" in pages[2]                 # on every later page


def test_the_old_option_names_still_work_and_say_the_new_ones(campaign, tmp_path):
    from metro import metrology

    path = _copy(campaign, tmp_path)
    result = _invoke(["annotate", path, "--certificate", "DAkkS-9", "--certificate-date", "2026-02-01",
                      "--report-number", "R-1"])
    assert "--certificate is now --instrument-certificate" in result.stderr
    assert "--report-number is now --certificate-number" in result.stderr
    meta = metrology.Campaign(path).metadata()
    stored = (meta["instrument_certificate"], meta["instrument_certificate_date"], meta["certificate_number"])
    assert stored == ("DAkkS-9", "2026-02-01", "R-1")
    both = _invoke(["annotate", path, "--certificate", "A", "--instrument-certificate", "B"], expect=2)
    assert "--certificate is the old name of --instrument-certificate" in both.output
    assert "--certificate" not in _invoke(["annotate", "--help"]).output.replace("--certificate-number", "")\
        .replace("--instrument-certificate", "")
    bad = _invoke(["annotate", path, "--cycles", "0"], expect=1)
    assert "cycles: '0' is not a whole number of at least 1" in bad.output


def test_a_campaign_annotated_under_the_old_field_names_still_prints_them():
    inputs = reports.example_inputs(n_runs=1, seed=4, with_model=False)
    meta = {**inputs.metadata, "certificate": "DAkkS-OLD", "certificate_date": "2026-03-01",
            "report_number": "OLD-7"}
    report = reports.build_report_from_inputs(dataclasses.replace(inputs, metadata=meta),
                                              created_utc="2026-12-14 00:00 UTC")
    assert report.certificate_number == "OLD-7"
    assert report.fields["instrument_certificate"] == "DAkkS-OLD"
    items = dict(report.section("certificate").key_values)
    assert items["Calibration certificate"] == "DAkkS-OLD, dated 2026-03-01"


# ---------------------------------------------------------------------------- every limit on page 1
@needs_poppler
def test_a_limit_the_runs_cannot_assess_is_on_page_1_with_its_reason(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    spec = _spec(tmp_path, {"AP_p_mm": 0.1, "RP_l_mm": 0.05, "AT_p_mm": 5.0, "max_error_z_mm": 5.0})
    result = _invoke(["report", path, "-o", tmp_path / "r", "--format", "pdf", "--spec", spec])
    page1 = _flat(_pages(tmp_path / "r.pdf")[0])
    assert "Pose accuracy (AP_p) mm 0.1 — — — not assessed¹" in page1
    assert "Pose repeatability (RP_l) mm 0.05 — — — not assessed¹" in page1
    reason = ("¹ no pose run: ISO 9283, 7.2 needs repeated visits to commanded poses; the runs are "
              "trajectories")
    assert reason in page1
    assert "Limits from spec.toml." in page1
    assert str(tmp_path) not in page1
    assert re.search(r"Path accuracy \(AT_p\) mm 5 3 \d+\.\d+ \d\.\d+ pass", page1)
    assert re.search(r"Largest absolute error in z mm 5 — \d+\.\d+ \d\.\d+ pass", page1)
    # what metro report prints: the files written (and why no DCC), then the verdict
    verdict = next(line for line in result.stdout.splitlines() if line.startswith("As found:"))
    assert verdict.startswith("As found: conformity with the whole specification not established")
    assert "not assessed: Pose accuracy (AP_p), Pose repeatability (RP_l)" in verdict
    assert verdict in page1
    # names in words, never keys, in what the CLI prints and on page 1
    assert not RAW_KEY.search(result.stdout)
    assert not RAW_KEY.search(page1)


@needs_poppler
@pytest.mark.parametrize("n_limits", [9, 14])
def test_page_1_holds_12_limits_and_more_continue_on_a_marked_page_2(campaign, tmp_path, n_limits):
    path = _copy(campaign, tmp_path)
    keys = list(reports.CHARACTERISTICS)[:n_limits]
    _invoke(["annotate", path, "--spec", _spec(tmp_path, dict.fromkeys(keys, 0.5))])
    _invoke(["report", path, "-o", tmp_path / "r", "--format", "pdf"])
    pages = [_flat(p) for p in _pages(tmp_path / "r.pdf")]
    rows = [(reports.CHARACTERISTICS[k].label, reports.CHARACTERISTICS[k].unit) for k in keys]
    labels = [label for label, _ in rows]
    on_one = [label for label, unit in rows if f"{label} {unit}" in pages[0]]
    assert on_one == labels[:12]
    assert "Sign-off" in pages[0]
    assert "Operator" in pages[0]
    if n_limits <= 12:
        assert "continued" not in pages[0]
        assert "continued" not in pages[1]
        assert "Contents" in pages[1][:120]
    else:
        assert f"Limits 13–{n_limits} of {n_limits} continue on page 2" in pages[0]
        assert pages[1].startswith("DRAFT — not reviewed")
        assert "Test certificate (number not stated), continued" in pages[1][:200]
        assert f"Results (as found), continued from page 1: limits 13–{n_limits} of {n_limits}" in pages[1]
        assert all(label in pages[1] for label in labels[12:])
        assert pages[2].startswith("DRAFT")
        assert "Contents" in pages[2][:120]


# ---------------------------------------------------------------------------- compensation, calibration
def _two_states(n_limits: int, calibration: reports.CalibrationInput | None = None) -> reports.Report:
    """An as-found run and a measured rerun of its dual-loop compensated command, ``n_limits`` limits."""
    rng = np.random.default_rng(5)
    before = reports.example_run("sine_20", "sine", 20.0, rng)
    after = reports.example_run("sine_20_dl", "sine", 20.0, rng, error_scale=0.1)
    after = dataclasses.replace(after, attrs={**after.attrs, "compensated_from": "sine_20",
                                              "compensation_method": "dual-loop"})
    inputs = reports.ReportInputs("x.h5", metadata={"campaign": "two states"}, runs=(before, after),
                                  compensation=(reports.CompensationPair("sine_20", "sine_20", "sine_20_dl",
                                                                         "dual-loop"),),
                                  calibration=calibration)
    keys = list(reports.CHARACTERISTICS)[:n_limits]
    spec = reports.Specification(dict.fromkeys(keys, 0.5), "guarded", "s")
    return reports.build_report_from_inputs(inputs, created_utc="2026-12-14 00:00 UTC", spec=spec)


def _calibration(converged: bool, condition: float) -> reports.CalibrationInput:
    return reports.CalibrationInput.from_summary({
        "parameters": {"dl_1": {"value_mm": 0.01, "standard_uncertainty_mm": 0.002, "identifiable": True}},
        "n_poses": 40, "converged": converged, "reason": "" if converged else "step limit reached",
        "identifiability": {"rank": 18, "condition_number": condition}})


@needs_poppler
def test_after_compensation_names_its_method_and_measured_run_and_12_limits_fit(tmp_path):
    report = _two_states(12, _calibration(False, 6451.0))
    (pdf,) = reports.write_report(report, tmp_path / "r", formats=("pdf",))
    page1 = _flat(_pages(pdf)[0])
    after = [a for a in report.assessments if a.group == "after compensation" and a.assessed]
    assert after
    assert all(a.run == "sine_20_dl" and a.source == "dual-loop compensation of run sine_20"
                         for a in after)
    assert "After compensation (dual-loop compensation, worst of 1 measured run)" in report.verdict
    assert "measured again (dual-loop compensation, 1 measured run). Values after compensation: AT_p, RT_p" \
        in page1
    assert "from run sine_20_dl" in page1
    for a in report.assessments:                               # all 12 limits, both robot states
        assert f"{a.characteristic} {a.unit} {a.limit_text} " in page1, a.characteristic
    # the calibration warnings reach page 1
    assert "Warning: the kinematic calibration did not converge (step limit reached)" in page1
    assert "Warning: the kinematic calibration is ill-conditioned (condition number 6.45 × 10³" in page1
    assert report.warnings
    assert "continued" not in page1
    assert "Sign-off" in page1


def test_a_calibration_through_metro_report_warns_on_page_1(campaign, tmp_path):
    path = _copy(campaign, tmp_path)
    summary = tmp_path / "cal.json"
    summary.write_text(json.dumps({
        "parameters": {"dl_1": {"value_mm": 0.01, "standard_uncertainty_mm": None, "identifiable": False}},
        "n_poses": 72, "converged": True, "identifiability": {"rank": 18, "condition_number": 1.2e5}}),
        encoding="utf-8")
    result = _invoke(["report", path, "-o", tmp_path / "r", "--format", "html", "--calibration", summary])
    warning = "Warning: the kinematic calibration is ill-conditioned (condition number 1.20 × 10⁵"
    assert warning in result.stdout
    html = (tmp_path / "r.html").read_text(encoding="utf-8")
    certificate = html[html.index('<section id="certificate"'):html.index('<section id="summary"')]
    assert "the kinematic calibration is ill-conditioned" in certificate
