"""The report's closed-loop refinement section: measured iteration history per loop."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import pytest

from metro import metrology, reports
from metro.reports import build_report_from_inputs, example_inputs

CREATED = "2026-12-14 00:00 UTC"


def _step(iteration: int, rms_mm: float, mean_mm: float, status: str, diverging: bool = False):
    return metrology.RefinementStep(
        desired="circle_r20", measured_iteration=iteration,
        run="circle_r20" if iteration == 0 else f"circle_r20_ilc{iteration}", next_iteration=iteration + 1,
        rms_position_mm=rms_mm, mean_position_mm=mean_mm, max_position_mm=2 * rms_mm, noise_floor_mm=0.0125,
        status=status, diverging=diverging, ratio=None, gain=0.5, command_sha256="0" * 64)


def _report(steps):
    inputs = dataclasses.replace(example_inputs(n_runs=2, seed=3), refinement={"circle_r20": tuple(steps)})
    return build_report_from_inputs(inputs, created_utc=CREATED)


def _section(report, key):
    return next((s for s in report.sections if s.key == key), None)


CONVERGING = [_step(0, 0.8125, 0.75, "first"), _step(1, 0.2375, 0.2125, "converging"),
              _step(2, 0.0375, 0.0313, "at noise floor")]


def test_a_loop_gets_one_table_of_measured_iterations():
    report = _report(CONVERGING)
    section = _section(report, "refinement")
    assert section is not None
    assert section.title == "Closed-loop refinement (measured)"
    (table,) = [b for b in section.blocks if isinstance(b, reports.Table)]
    assert [row[:2] for row in table.rows] == [("0", "circle_r20"), ("1", "circle_r20_ilc1"),
                                               ("2", "circle_r20_ilc2")]
    mm = [(reports.format_value(s.mean_position_mm, "mm"), reports.format_value(s.rms_position_mm, "mm"))
          for s in CONVERGING]
    assert [row[2:4] for row in table.rows] == mm
    assert mm[1] == ("0.21250", "0.23750")
    assert [row[4] for row in table.rows] == ["first measurement", "converging", "at noise floor"]
    assert f"noise of the position): {reports.format_value(0.0125, 'mm')} mm" in table.notes
    assert "predict" not in (table.caption + table.notes).lower()
    summary = _section(report, "summary")
    assert not [b for b in summary.blocks if getattr(b, "style", "") == "warning" and "refinement" in b.text]


def test_a_diverging_loop_is_a_warning_in_the_summary():
    steps = [_step(0, 0.5, 0.45, "first"), _step(1, 0.9, 0.8, "diverging", diverging=True)]
    report = _report(steps)
    summary = _section(report, "summary")
    (warning,) = [b for b in summary.blocks
                  if getattr(b, "style", "") == "warning" and "refinement" in b.text]
    assert "diverged" in warning.text
    assert "iteration 1 (run circle_r20_ilc1)" in warning.text
    statuses = [r[4] for r in _section(report, "refinement").blocks[-1].rows]
    assert statuses == ["first measurement", "diverging"]


def test_no_loop_no_section():
    report = build_report_from_inputs(example_inputs(n_runs=2, seed=3), created_utc=CREATED)
    assert _section(report, "refinement") is None


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils not installed")
def test_the_section_reaches_pdf_and_html(tmp_path):
    report = _report(CONVERGING)
    html, pdf = reports.write_report(report, tmp_path / "r")
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True, text=True,
                          check=True).stdout
    page = html.read_text(encoding="utf-8")
    for needle in ("Closed-loop refinement (measured)", "circle_r20_ilc2", "0.23750", "at noise floor"):
        assert needle in text
        assert needle in page


def test_refinement_iterations_are_not_scored_as_found_on_the_certificate():
    """An iteration k >= 1 stores its error against its learnt command, not the desired path."""
    from metro.reports import Context, Specification, characteristics

    def characteristics_of(inputs):
        return characteristics(Context(inputs, Specification(limits={})))

    inputs = example_inputs(n_runs=2, seed=3)
    runs = list(inputs.runs)
    plain = build_report_from_inputs(inputs, created_utc=CREATED)
    last = runs[-1]
    # ten times the error of the worst run: scored as found, it would decide every characteristic
    refined = dataclasses.replace(last, name="circle_r20_ilc1",
                                  measured=last.commanded + 10.0 * (last.measured - last.commanded),
                                  attrs={**{k: v for k, v in last.attrs.items()
                                            if not k.startswith("compensat")},   # a plain run's loop
                                         "refinement_of": "circle_r20", "refinement_iteration": 1})
    with_loop = dataclasses.replace(inputs, runs=(*runs, refined))
    scored = {r.run for r in characteristics_of(with_loop)}
    assert "circle_r20_ilc1" not in scored
    assert scored == {r.run for r in characteristics_of(inputs)}
    report = build_report_from_inputs(with_loop, created_utc=CREATED)
    details = " ".join(b.text for s in report.sections for b in s.blocks if isinstance(b, reports.Paragraph))
    assert "refinement iteration 1 of loop circle_r20: the errors below are against the command it executed" \
        in details
    assert plain.sections[0].title == report.sections[0].title
