"""The certificate: specification, guarded decisions, ISO 9283 pose characteristics, metro annotate."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from metro import reports
from metro.cli.main import metro
from metro.reports import (
    FAIL,
    NOT_PROVEN,
    PASS,
    ReportError,
    Specification,
    build_report_from_inputs,
    decide,
    example_inputs,
    pose_performance,
)

needs_poppler = pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils not installed")
CREATED = "2026-12-14 00:00 UTC"


def _results(report: reports.Report) -> dict[tuple[str, str], reports.Assessment]:
    """Page 1's results by (key, robot state)."""
    return {(a.key, a.group): a for a in report.assessments}


def _summary_rows(report: reports.Report) -> dict[tuple[str, str], tuple]:
    table = next(t for t in report.tables if t.key == "summary-results")
    labels = {info.label: k for k, info in reports.CHARACTERISTICS.items()}
    return {(labels[row[0]], row[2]): row for row in table.rows}


# ---------------------------------------------------------------------------- decision rule
def test_guarded_and_simple_decisions():
    assert decide(0.08, 0.02, 0.10).outcome == PASS  # 0.08 + 0.02 <= 0.10
    assert decide(0.13, 0.02, 0.10).outcome == FAIL  # 0.13 - 0.02 > 0.10
    assert decide(0.09, 0.02, 0.10).outcome == NOT_PROVEN
    assert decide(0.11, 0.02, 0.10).outcome == NOT_PROVEN
    assert decide(0.09, float("nan"), 0.10).outcome == NOT_PROVEN  # unknown U proves nothing
    assert decide(0.09, 0.02, 0.10, "simple").outcome == PASS
    assert decide(0.11, 0.02, 0.10, "simple").outcome == FAIL
    assert decide(0.5, 0.1, None).outcome == ""


def test_specification_files_and_their_errors(tmp_path):
    good = tmp_path / "spec.toml"
    good.write_text(
        '[specification]\nAT_p_mm = 0.2\nRP_l_mm = 0.05\ndecision_rule = "simple"\n', encoding="utf-8"
    )
    spec = Specification.from_toml(good)
    assert spec.limits == {"AT_p_mm": 0.2, "RP_l_mm": 0.05}
    assert spec.rule == "simple"
    top = tmp_path / "top.toml"
    top.write_text("AP_a_deg = 0.01\n", encoding="utf-8")
    assert Specification.from_toml(top).limits == {"AP_a_deg": 0.01}
    for text, message in (
        ("AT_x_mm = 1\n", "specification key 'AT_x_mm' unknown"),
        ("AT_p_mm = -1\n", "is not a positive number"),
        ('decision_rule = "lenient"\n', "decision_rule = 'lenient' unknown"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(text, encoding="utf-8")
        with pytest.raises(ReportError, match=message):
            Specification.from_toml(bad)
    robot = '[robot]\nname = "h"\n[specification]\nRT_p_mm = 0.3\n'
    assert Specification.from_robot_toml(robot).limits == {"RT_p_mm": 0.3}


# ---------------------------------------------------------------------------- ISO 9283 poses
def test_pose_accuracy_and_repeatability_match_a_hand_computation():
    # two poses, three cycles P1 P2 P1 P2 P1 P2, each visit two frames (averaged)
    c1, c2 = np.zeros(6), np.array([10.0, 0, 0, 0, 0, 0])
    order = [c1, c1, c2, c2] * 3
    commanded = np.array(order)
    visit_offsets = {0: [0.10, 0.20, 0.30], 1: [0.0, 0.05, 0.40]}  # x offset of each visit
    measured = commanded.copy()
    for cycle in range(3):
        for pose in (0, 1):
            rows = slice(4 * cycle + 2 * pose, 4 * cycle + 2 * pose + 2)
            measured[rows, 0] += visit_offsets[pose][cycle]
            measured[rows, 3] += 0.01 * cycle  # alpha drifts by cycle
    perf = pose_performance(measured, commanded)
    assert perf.poses == 2
    assert list(perf.cycles) == [3, 3]
    for j, offsets in visit_offsets.items():
        x = np.array(offsets)
        ap = abs(x.mean())  # |barycentre - command|
        dist = np.abs(x - x.mean())
        rp = dist.mean() + 3 * dist.std(ddof=1)
        assert perf.ap_p_mm[j] == pytest.approx(ap, abs=1e-12)
        assert perf.rp_l_mm[j] == pytest.approx(rp, abs=1e-12)
    alpha = 0.01 * np.arange(3)
    assert perf.ap_orientation_deg[0, 0] == pytest.approx(alpha.mean(), abs=1e-12)
    assert perf.rp_orientation_deg[0, 0] == pytest.approx(3 * alpha.std(ddof=1), abs=1e-12)
    assert reports.is_pose_test(commanded)
    with pytest.raises(ReportError, match="visited at least twice"):
        pose_performance(measured[:4], commanded[:4] + np.arange(4)[:, None])


def test_a_pose_run_gets_ap_and_rp_on_the_certificate():
    rng = np.random.default_rng(7)
    poses = np.array([[0, 0, 0, 0, 0, 0], [20, 0, 0, 0, 0, 0], [0, 20, 0, 0, 0, 0]], dtype=float)
    commanded = np.tile(np.repeat(poses, 5, axis=0), (10, 1))  # 10 cycles, 5 frames per visit
    measured = commanded + [0.05, 0, 0, 0, 0, 0] + rng.normal(0, 0.01, commanded.shape)
    time_s = np.arange(len(commanded)) * 0.1
    run = reports.RunInput(
        "cube",
        attrs={"trajectory_kind": "poses"},
        time_s=time_s,
        measured=measured,
        commanded=commanded,
        covariance=np.tile(np.eye(6) * 1e-6, (len(time_s), 1, 1)),
    )
    report = build_report_from_inputs(
        reports.ReportInputs("p.h5", runs=(run,)),
        created_utc=CREATED,
        spec=Specification({"AP_p_mm": 0.2, "RP_l_mm": 0.001}),
    )
    rows = _results(report)
    assert rows[("AP_p_mm", "as found")].decision == PASS
    assert rows[("RP_l_mm", "as found")].decision == FAIL
    assert float(rows[("AP_p_mm", "as found")].value_text) == pytest.approx(0.05, abs=0.01)
    assert "iso9283/cube/P3/ap_p_mm" in report.numbers


# ---------------------------------------------------------------------------- decisions
def _with_limit(inputs, factor: float | None, key: str = "AT_p_mm"):
    base = build_report_from_inputs(inputs, created_utc=CREATED)
    result = next(r for r in reports.characteristics(_ctx(inputs)) if r.key == key and r.group == "as found")
    assert base.verdict.startswith("No specification was given")
    limit = result.value + factor * result.expanded_u
    return build_report_from_inputs(inputs, created_utc=CREATED, spec=Specification({key: limit})), result


def _ctx(inputs):
    return reports.Context(inputs, Specification.none())


@pytest.mark.parametrize(
    ("factor", "outcome"), [(1.5, PASS), (-1.5, FAIL), (0.5, NOT_PROVEN), (-0.5, NOT_PROVEN)]
)
def test_a_specification_met_failed_or_inside_the_guard_band(factor, outcome):
    inputs = example_inputs(n_runs=1, seed=4, with_model=False)
    report, result = _with_limit(inputs, factor)
    assert result.expanded_u > 0
    assert _results(report)[("AT_p_mm", "as found")].decision == outcome
    assert report.verdict.startswith("As found: ")
    if outcome == NOT_PROVEN:
        assert "conformity not proven" in report.verdict
        assert _summary_rows(report)[("AT_p_mm", "as found")][-1] == NOT_PROVEN


@needs_poppler
def test_page_one_is_a_certificate_with_a_decision_per_characteristic(tmp_path):
    inputs = example_inputs(n_runs=1, seed=4, with_model=False)
    meta = {
        **inputs.metadata,
        "robot_serial": "HX-0042",
        "controller": "C-887",
        "instrument": "Leica AT960",
        "instrument_serial": "LT-7",
        "instrument_certificate": "DAkkS D-K-1234-2026",
        "instrument_certificate_date": "2026-03-01",
        "temperature_c": 20.3,
        "pressure_hpa": 1011.0,
        "humidity_pct": 41.0,
        "reviewer": "B. Reviewer",
        "certificate_number": "CERT-2026-17",
    }
    inputs = dataclasses.replace(inputs, metadata=meta)
    spec = Specification({"AT_p_mm": 10.0, "RT_p_mm": 0.0001}, "guarded", "spec.toml")
    report = build_report_from_inputs(inputs, created_utc=CREATED, spec=spec)
    (pdf,) = reports.write_report(report, tmp_path / "c", formats=("pdf",))
    page1 = subprocess.run(
        ["pdftotext", "-f", "1", "-l", "1", "-layout", str(pdf), "-"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for text in (
        "Test certificate CERT-2026-17",
        "HX-0042",
        "C-887",
        "Leica AT960",
        "LT-7",
        "DAkkS D-K-1234-2026, dated",      # the date wraps onto the next line of its column
        "2026-03-01",
        "20.3 °C",
        "1011.0 hPa",
        "41.0 %",
        "A. Tester",
        "B. Reviewer",
        "ISO 9283:1998",
        "Decision rule: guarded acceptance",
        "metro ",
        "signature",
    ):
        assert text in page1, text
    rows = _results(report)
    for row in rows.values():
        assert row.decision in (PASS, FAIL, NOT_PROVEN, "no limit")
        assert f"{row.characteristic} {row.unit} {row.limit_text} " in " ".join(page1.split())
    assert rows[("AT_p_mm", "as found")].decision == PASS
    assert rows[("RT_p_mm", "as found")].decision == FAIL
    assert "SHA-256" not in page1
    assert "DRAFT" not in page1                              # a reviewer is named


def test_instrument_is_never_claimed_when_not_named():
    from metro import metrology

    assert metrology.InstrumentModel().name == "not stated"
    report = build_report_from_inputs(
        reports.ReportInputs("x.h5", runs=example_inputs(1).runs), created_utc=CREATED
    )
    assert "MoveInspect" not in " ".join(v for _, v in report.section("certificate").key_values)


# ---------------------------------------------------------------------------- metro annotate
def test_metro_annotate_writes_metadata_shown_by_info_and_the_certificate(tmp_path):
    from metro import metrology

    campaign = tmp_path / "c.h5"
    metrology.Campaign.create(campaign, {"campaign": "annotated"})
    spec = tmp_path / "spec.toml"
    spec.write_text("[specification]\nAT_p_mm = 0.3\n", encoding="utf-8")
    result = CliRunner().invoke(
        metro,
        [
            "annotate",
            str(campaign),
            "--operator",
            "A. Tester",
            "--instrument",
            "Leica AT960",
            "--instrument-certificate",
            "DAkkS-1",
            "--instrument-certificate-date",
            "2026-03-01",
            "--temperature-c",
            "20.5",
            "--spec",
            str(spec),
        ],
    )
    assert result.exit_code == 0, result.output
    meta = metrology.Campaign(campaign).metadata()
    assert meta["operator"] == "A. Tester"
    assert float(meta["temperature_c"]) == 20.5
    info = CliRunner().invoke(metro, ["info", str(campaign)]).output
    assert "instrument: Leica AT960" in info
    assert "temperature_c: 20.5" in info
    inputs = reports.ReportInputs(str(campaign), metadata=meta, runs=example_inputs(1).runs)
    report = build_report_from_inputs(inputs, created_utc=CREATED)
    items = dict(report.section("certificate").key_values)
    assert items["Instrument"] == "Leica AT960"
    assert items["Calibration certificate"] == "DAkkS-1, dated 2026-03-01"
    assert items["Air temperature"] == "20.5 °C"
    assert _results(report)[("AT_p_mm", "as found")].limit == 0.3  # the stored specification
    for args, message in (
        (["--humidity-pct", "140"], "humidity_pct: 140 % is outside 0..100 %"),
        (["--instrument-certificate-date", "1.3.2026"], "is not a date YYYY-MM-DD"),
    ):
        bad = CliRunner().invoke(metro, ["annotate", str(campaign), *args])
        assert bad.exit_code != 0
        assert message in bad.output
        assert len(bad.output.strip().splitlines()) == 1
