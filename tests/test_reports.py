"""Reports: ISO 9283 metrics, the report model, HTML and PDF renderings, metro report."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro import reports
from metro.cli.main import metro
from metro.reports import (
    ErrorStatistics,
    ReportError,
    build_report_from_inputs,
    example_inputs,
    example_run,
    format_value,
    path_performance,
)

needs_poppler = pytest.mark.skipif(shutil.which("pdftotext") is None or shutil.which("pdftoppm") is None,
                                   reason="poppler-utils (pdftotext, pdftoppm) not installed")
CREATED = "2026-12-14 00:00 UTC"


# ---------------------------------------------------------------------------- helpers
class _Collector(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[tuple[str, str, str]] = []     # (tag, attribute, value)
        self.ids: set[str] = set()
        self.svg_in_figure: dict[str, int] = {}
        self.text: list[str] = []
        self._figure: str | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for name in ("src", "href", "xlink:href", "action", "poster"):
            if name in attrs:
                self.links.append((tag, name, attrs[name]))
        if "id" in attrs:
            self.ids.add(attrs["id"])
        if tag == "figure":
            self._figure = attrs.get("id")
            self.svg_in_figure[self._figure] = 0
        if tag == "svg" and self._figure is not None:
            self.svg_in_figure[self._figure] += 1
        if tag in ("link", "script") or (tag == "style" and attrs.get("src")):
            self.links.append((tag, "tag", str(attrs)))

    def handle_endtag(self, tag):
        if tag == "figure":
            self._figure = None

    def handle_data(self, data):
        self.text.append(data)


def _pdf_text(path: Path) -> str:
    return subprocess.run(["pdftotext", "-layout", str(path), "-"], capture_output=True, text=True,
                          check=True).stdout


def _pdf_pages_rendered(path: Path, folder: Path) -> int:
    folder.mkdir(exist_ok=True)
    subprocess.run(["pdftoppm", "-r", "20", "-png", str(path), str(folder / "page")], check=True,
                   capture_output=True)
    return len(list(folder.glob("page-*.png")))


def _check_html(html: str, report: reports.Report) -> str:
    parser = _Collector()
    parser.feed(html)
    external = [link for link in parser.links
                if link[1] == "tag" or not (link[2].startswith("#") or link[2].startswith("data:"))]
    assert external == [], external
    assert not re.search(r"url\((?!#)", html), "a url() that is not a local reference"
    style = html[html.index("<style>"):html.index("</style>")]
    assert '"DejaVu Sans"' in style, "the inline style sheet was HTML-escaped"
    for figure in report.figures:
        key = f"figure-{figure.key}"
        assert key in parser.ids, f"figure {figure.key} missing from the HTML"
        assert parser.svg_in_figure[key] == 1, f"figure {figure.key} has no inline SVG"
    for table in report.tables:
        assert f"table-{table.key}" in parser.ids
    return " ".join(parser.text)


def _tokens(text: str) -> set[str]:
    return set(re.findall(r"-?\d+(?:\.\d+)?|n/a", text))


# ---------------------------------------------------------------------------- ISO 9283
def test_path_accuracy_and_repeatability_match_their_definition(rng):
    period, cycles, rate = 2.0, 6, 50.0
    t = np.arange(int(period * cycles * rate)) / rate
    commanded = np.zeros((t.size, 6))
    commanded[:, 0] = 20 * np.cos(2 * np.pi * t / period)
    commanded[:, 1] = 20 * np.sin(2 * np.pi * t / period)
    offset = np.array([0.3, -0.4, 0.0])                    # |offset| = 0.5 mm
    per_cycle = rng.normal(0.0, 0.02, size=(cycles, 3))    # a rigid shift per cycle
    cycle_of = (t // period).astype(int)
    measured = commanded.copy()
    measured[:, :3] += offset + per_cycle[cycle_of]
    measured[:, 3] += 0.01 * (cycle_of - cycle_of.mean())  # alpha differs per cycle
    perf = path_performance(t, measured, commanded, attrs={"period_s": period})
    assert perf.cycles == cycles
    shift = per_cycle - per_cycle.mean(axis=0)
    assert perf.at_p_mm == pytest.approx(np.linalg.norm(offset + per_cycle.mean(axis=0)), abs=1e-9)
    distance = np.linalg.norm(shift, axis=1)
    assert perf.rt_p_mm == pytest.approx(distance.mean() + 3 * distance.std(ddof=1), abs=1e-9)
    alpha = 0.01 * (np.arange(cycles) - (cycle_of.mean()))
    assert perf.rt_orientation_deg[0] == pytest.approx(3 * np.std(alpha, ddof=1), abs=1e-9)
    assert perf.at_orientation_deg[1] == pytest.approx(0.0, abs=1e-12)
    # the period estimated from the commands gives the same figures
    estimated = path_performance(t, measured, commanded)
    assert estimated.period_s == pytest.approx(period, rel=2e-3)
    assert estimated.at_p_mm == pytest.approx(perf.at_p_mm, rel=0.05)
    # without commands only RT is defined
    no_cmd = path_performance(t, measured, None, attrs={"period_s": period})
    assert np.isnan(no_cmd.at_p_mm)
    assert no_cmd.rt_p_mm == pytest.approx(perf.rt_p_mm)


def test_normal_plane_pairing_discounts_lag_along_the_path():
    period, rate, lag_s = 2.0, 100.0, 0.05
    t = np.arange(int(5 * period * rate)) / rate
    omega = 2 * np.pi / period

    def circle(time_s):
        poses = np.zeros((time_s.size, 6))
        poses[:, 0], poses[:, 1] = 20 * np.cos(omega * time_s), 20 * np.sin(omega * time_s)
        return poses

    commanded, lagging = circle(t), circle(t - lag_s)
    perf = path_performance(t, lagging, commanded, attrs={"period_s": period})
    assert perf.at_p_mm == pytest.approx(2 * 20 * np.sin(omega * lag_s / 2), rel=1e-9)   # chord of the lag
    assert perf.at_p_normal_mm == pytest.approx(0.0, abs=1e-9)                         # still on the circle
    assert perf.normal_points == perf.points
    ellipse = lagging.copy()
    ellipse[:, 0] *= 1.01                                                              # 0.2 mm along x
    assert path_performance(t, ellipse, commanded, attrs={"period_s": period}).at_p_normal_mm == (
        pytest.approx(0.2, rel=1e-3))
    sine = np.zeros((t.size, 6))
    sine[:, 0] = 20 * np.sin(omega * t)
    off_path = sine.copy()
    off_path[:, 0] = 20 * np.sin(omega * (t - lag_s))
    off_path[:, 1] += 0.1
    perf = path_performance(t, off_path, sine, attrs={"period_s": period})
    assert perf.at_p_normal_mm == pytest.approx(0.1, abs=1e-9)
    assert perf.points - 4 <= perf.normal_points < perf.points                         # turning points


def test_path_accuracy_skips_unusable_frames_and_needs_two_cycles():
    t = np.arange(0, 4.0, 0.02)
    commanded = np.zeros((t.size, 6))
    commanded[:, 0] = 10 * np.sin(np.pi * t)
    measured = commanded + np.array([0.1, 0, 0, 0, 0, 0])
    usable = np.ones(t.size, bool)
    measured[7] += 50.0                                     # an outlier on a flagged frame
    usable[7] = False
    perf = path_performance(t, measured, commanded, usable, {"period_s": 2.0})
    assert perf.at_p_mm == pytest.approx(0.1, abs=1e-9)
    with pytest.raises(ReportError, match="at least 2 complete cycles"):
        path_performance(t[:120], measured[:120], commanded[:120], attrs={"period_s": 2.0})


def test_error_statistics_exclude_unusable_frames(rng):
    error = rng.normal(size=(50, 6))
    usable = rng.random(50) > 0.2
    stats = ErrorStatistics.from_errors(error, usable)
    kept = error[usable]
    np.testing.assert_allclose(stats.rmse, np.sqrt((kept**2).mean(axis=0)))
    np.testing.assert_allclose(stats.max_ae, np.abs(kept).max(axis=0))
    assert stats.n_frames == usable.sum()
    assert stats.position_mae_mm == pytest.approx(np.linalg.norm(kept[:, :3], axis=1).mean())


def test_format_value_is_the_one_formatter():
    assert format_value(0.000004, "mm") == "0.00000"        # no "-0.00000"
    assert format_value(-0.000004, "mm") == "0.00000"
    assert format_value(1.234567, "deg") == "1.23457"
    assert format_value(None, "mm") == "n/a"
    assert format_value(12.0, "count") == "12"


# ---------------------------------------------------------------------------- report model
def test_report_sections_say_what_is_missing():
    rng = np.random.default_rng(3)
    inputs = reports.ReportInputs(
        campaign_path="partial.h5", metadata={},
        runs=(example_run("sine_20", "sine", 20.0, rng),
              example_run("nocmd", "circle", 20.0, rng, with_commands=False)))
    report = build_report_from_inputs(inputs, created_utc=CREATED)
    keys = [s.key for s in report.sections]
    assert keys == ["certificate", "summary", "method", "uncertainty", "models", "compensation",
                    "calibration", "runs", "provenance"]
    assert [s.key for s in report.sections if s.appendix] == ["runs", "provenance"]
    certificate = dict(report.section("certificate").key_values)
    assert certificate["Serial number"] == "not stated"
    assert certificate["Instrument"] == "not stated"
    assert any("nocmd" in m and "no commanded trajectory" in m for m in report.section("runs").missing)
    assert "no model predictions" in report.section("models").missing[0]
    assert "no compensation results" in report.section("compensation").missing[0]
    assert "no kinematic calibration" in report.section("calibration").missing[0]
    # the run without commands still gets RT (paired by time); AT needs the commands
    assert "iso9283/nocmd/rt_p_mm" in report.numbers
    assert report.numbers["iso9283/nocmd/at_p_mm"] == "n/a"
    assert report.verdict.startswith("No specification was given")


def test_flagged_frames_are_excluded_from_every_statistic():
    rng = np.random.default_rng(5)
    run = example_run("sine_20", "sine", 20.0, rng, flagged_fraction=0.05)
    assert run.flags is not None
    assert (run.flags != 0).sum() == 50
    report = build_report_from_inputs(reports.ReportInputs("f.h5", runs=(run,)), created_utc=CREATED)
    kept = run.error[run.flags == 0]
    assert report.numbers["errors/sine_20/x_mm/max_ae"] == format_value(np.abs(kept[:, 0]).max(), "mm")
    assert report.numbers["errors/sine_20/x_mm/rmse"] == format_value(np.sqrt((kept[:, 0]**2).mean()), "mm")
    text = " ".join(b.text for b in report.section("runs").blocks if isinstance(b, reports.Paragraph))
    assert "950 of 1000 frames used" in text
    assert "target occluded: 25" in text


def test_measured_and_predicted_compensation_are_never_in_one_table():
    inputs = example_inputs(n_runs=1, seed=2, with_model=False)
    before = inputs.run("sine_20")
    predicted = reports.PredictedCompensation("sine_20", "dual-loop", before.time_s, 0.1 * before.error)
    inputs = dataclasses.replace(inputs, predicted_compensation=(predicted,))
    report = build_report_from_inputs(inputs, created_utc=CREATED)
    measured = next(t for t in report.tables if t.key == "compensation")
    assert len(measured.rows) == 1                                    # the measured rerun only
    assert "predicted" not in " ".join(" ".join(r) for r in measured.rows)
    prediction = next(t for t in report.tables if t.key == "predicted-compensation")
    assert prediction in report.section("models").blocks              # labelled predictions
    assert prediction.caption.startswith("Predicted by the model")
    assert "predictions/compensation/sine_20/dual-loop/predicted_mae_mm" in report.numbers
    table = next(t for t in report.tables if t.key == "summary-results")
    assert {row[2] for row in table.rows} <= {"as found", "after compensation"}
    assert {a.group for a in report.assessments} <= {"as found", "after compensation"}
    keys = [f.key for f in report.figures]
    assert len(keys) == len(set(keys))


def test_compensation_table_holds_measured_before_and_after():
    report = build_report_from_inputs(example_inputs(n_runs=1, seed=2, with_model=False),
                                      created_utc=CREATED)
    table = next(t for t in report.tables if t.key == "compensation")
    assert [c.text for c in table.header[0]] == ["trajectory", "method", "measured runs", "mean |e_p| (mm)",
                                                 "max |e_p| (mm)", "reduction of"]
    assert [c.text for c in table.header[1]][3:7] == ["before", "after", "before", "after"]
    row = table.rows[0]
    assert row[0] == "sine in x, amplitude 20 mm"
    assert row[2] == "sine_20 → sine_20_compensated"         # the measured run each value comes from
    assert float(row[4]) < 0.2 * float(row[3])              # the compensated rerun is far better


# ---------------------------------------------------------------------------- renderings
@needs_poppler
def test_html_and_pdf_hold_the_same_numbers(tmp_path):
    # the model section's rendering is covered on a real campaign below
    report = build_report_from_inputs(example_inputs(n_runs=1, seed=1, with_model=False),
                                      created_utc=CREATED)
    html_path, pdf_path = reports.write_report(report, tmp_path / "out", parallel=False)
    assert (html_path.name, pdf_path.name) == ("out.html", "out.pdf")
    html_text = _check_html(html_path.read_text(encoding="utf-8"), report)
    pdf_text = _pdf_text(pdf_path)
    html_tokens, pdf_tokens = _tokens(html_text), _tokens(pdf_text)
    for key, value in report.numbers.items():
        assert value in html_tokens, f"{key} = {value} not in the HTML"
        assert value in pdf_tokens, f"{key} = {value} not in the PDF text layer"
    for table in report.tables:
        for row in table.rows:
            for cell in row:
                if re.fullmatch(r"-?\d+\.\d+", cell):
                    assert cell in pdf_tokens
                    assert cell in html_tokens
    # private on purpose: the layout's page count, compared with the pages the PDF really has
    from metro.reports._pdf_layout import Layout

    expected_pages = len(Layout(report).run())
    assert _pdf_pages_rendered(pdf_path, tmp_path / "png") == expected_pages
    assert f"page {expected_pages} of {expected_pages}" in pdf_text
    for section in report.sections:
        assert report.heading(section) in pdf_text
        assert report.heading(section) in html_text
    # the certificate number on every page, a contents page, an outline
    assert pdf_text.count(f"Certificate {report.certificate_number}") >= expected_pages - 1
    assert "Contents" in pdf_text.split("\f")[1]
    import pypdf

    outline = [item.title for item in pypdf.PdfReader(pdf_path).outline]
    assert outline == ["Contents" if i == 1 else report.heading(s) for i, s in enumerate(
        [report.sections[0], None, *report.sections[1:]])]


def test_failed_render_leaves_nothing(tmp_path, monkeypatch):
    report = build_report_from_inputs(example_inputs(n_runs=1, seed=1, with_model=False),
                                      created_utc=CREATED)
    from metro.reports import _pdf

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(_pdf, "_draw_page", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        reports.render_pdf(report, tmp_path / "r.pdf")
    assert list(tmp_path.iterdir()) == []


def test_write_report_rejects_unknown_format(tmp_path):
    report = build_report_from_inputs(example_inputs(n_runs=1, with_model=False), created_utc=CREATED)
    with pytest.raises(ReportError, match="unknown format 'docx'"):
        reports.write_report(report, tmp_path / "x", formats=("docx",))


# ---------------------------------------------------------------------------- real campaign
def _invoke(args: list[str]) -> str:
    result = CliRunner().invoke(metro, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def simulated_campaign(tmp_path_factory):
    """A campaign made by metro simulate → ingest → pose, a trained GRU and its stored predictions."""
    root = tmp_path_factory.mktemp("campaign")
    campaign = root / "campaign.h5"
    repo = Path(__file__).resolve().parent.parent
    errors = repo / "sample_data" / "errors" / "paper_table1.toml"
    robot = repo / "sample_data" / "robots" / "lab_hexapod.toml"
    runs = {"sine20": ["--trajectory", "sine", "--amplitude-mm", "20"],
            "circle20": ["--trajectory", "circle", "--radius-mm", "20"]}
    for seed, (name, trajectory) in enumerate(runs.items()):
        out = root / name
        _invoke(["simulate", "--errors", str(errors), *trajectory, "--frequency-hz", "0.5",
                 "--cycles", "3", "--samples-per-cycle", "24", "--effects", "typical", "--seed", str(seed),
                 "--formats", "points", "-o", str(out)])
        if name == "circle20":
            # occlude the first platform target in epochs 10-13: those frames get flagged
            export = out / "targets_points.csv"
            lines = export.read_text(encoding="utf-8").splitlines(keepends=True)
            export.write_text("".join(line for line in lines if not re.match(r"1[0-3];[^;]*;P1;", line)),
                              encoding="utf-8")
        _invoke(["ingest", str(out / "targets_points.csv"), "-o", str(campaign), "--run", name,
                 "--commands", str(out / "commands.csv"), "--truth", str(out / "truth.csv"),
                 "--layout", str(out / "layout.toml"), "--robot", str(robot)])
        _invoke(["pose", str(campaign), "--run", name])
    # a run ingested without its commands: no errors can be computed
    _invoke(["ingest", str(root / "sine20" / "targets_points.csv"), "-o", str(campaign), "--run", "nocmd",
             "--layout", str(root / "sine20" / "layout.toml"), "--robot", str(robot)])
    _invoke(["pose", str(campaign), "--run", "nocmd"])
    model = root / "gru.pt"
    _invoke(["train", str(campaign), "--runs", "sine20", "--model", "gru", "--epochs", "3", "-o", str(model)])
    evaluation = _invoke(["evaluate", str(model), str(campaign), "--runs", "circle20"])
    return campaign, model, evaluation


@needs_poppler
def test_report_of_a_simulated_campaign_matches_metro_evaluate(simulated_campaign, tmp_path):
    campaign, model, evaluation = simulated_campaign
    out = tmp_path / "campaign_report"
    printed = _invoke(["report", str(campaign), "--runs", "circle20,nocmd", "--model", str(model),
                       "--title", "Acceptance campaign", "-o", str(out)])
    assert f"wrote {out}.html" in printed
    assert f"wrote {out}.pdf" in printed
    report = reports.build_report(campaign, runs=["circle20", "nocmd"], model=model,
                                  title="Acceptance campaign")
    pdf_text = _pdf_text(out.with_suffix(".pdf"))
    html_text = _check_html(out.with_suffix(".html").read_text(encoding="utf-8"), report)
    # metro evaluate prints rmse / mae / max_ae rows per run and DOF: the report's model table equals them
    rows = {}
    current = None
    for line in evaluation.splitlines():           # f"{run:<16} {score:<14}" + six values
        name, label, values = line[:16].strip(), line[17:31].strip(), line[31:].split()
        current = name or current
        if current == "circle20" and label in ("rmse", "mae") and len(values) == 6:
            rows[(current, label)] = values
    assert set(rows) == {("circle20", "rmse"), ("circle20", "mae")}
    dofs = ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg")
    pdf_tokens, html_tokens = _tokens(pdf_text), _tokens(html_text)
    for (run, score), values in rows.items():
        for dof, value in zip(dofs, values, strict=True):
            # the stored predictions and --model's are one model: one column (equal coverage: the stored)
            assert report.numbers[f"models/{run}/gru/{dof}/{score}"] == value, (run, score, dof)
            assert f"models/{run}/gru ({model.name})/{dof}/{score}" not in report.numbers
            assert value in pdf_tokens
            assert value in html_tokens
    # the occluded frames are flagged, counted and excluded
    blocks = report.section("runs").blocks
    errors_text = " ".join(b.text for b in blocks if isinstance(b, reports.Paragraph))
    assert ("68 of 72 frames used; 4 flagged frame(s) excluded from every statistic (flags: first listed "
            "platform target missing") in errors_text
    assert "68 of 72 frames used" in pdf_text
    # the frame counts equal the ones metro info prints
    import json

    info = json.loads(_invoke(["info", str(campaign), "--json"]))["runs"]["circle20"]
    assert f"{info['error_frames_valid']} of {info['frames']} frames used" in errors_text
    # sections with data, and the missing pieces named
    assert report.section("models").available
    assert report.section("method").available
    everything = reports.build_report(campaign, model=model)
    trained = next(t for t in everything.tables if t.key == "models")
    assert "sine20 (training run)" in {row[0] for row in trained.rows}
    errors_missing = " ".join(report.section("runs").missing)
    assert "nocmd" in errors_missing
    assert "no compensation results" in " ".join(report.section("compensation").missing)
    assert report.numbers["iso9283/circle20/cycles"] == "3"
    # the certificate's AT_p is the method table's ISO 9283 value of the worst run, rounded to the
    # decimal place of its U (GUM 7.2.6: U to two significant digits)
    shown = report.numbers["certificate-results/as found/AT_p_mm/value"]
    u_shown = report.numbers["certificate-results/as found/AT_p_mm/U"]
    decimals = len(u_shown.split(".")[1]) if "." in u_shown else 0
    assert len(u_shown.replace(".", "").lstrip("0")) <= 2
    assert shown == f"{float(report.numbers['iso9283/circle20/at_p_normal_mm']):.{decimals}f}"
    # provenance (last) names every input file with its SHA-256; page 1 holds no hash
    assert report.sections[-1].key == "provenance"
    assert not re.search(r"[0-9a-f]{64}", pdf_text.split("\f")[0])
    header = next(t for t in report.tables if t.key == "input-files")
    root = re.search(r"relative to (.+)\.$", header.notes)
    files = {str(Path(root.group(1)) / shown) if root and not Path(shown).is_absolute() else shown: digest
             for shown, digest, _ in header.rows}
    assert str(campaign) in files
    assert str(model) in files
    assert all(re.fullmatch(r"[0-9a-f]{64}", h) for h in files.values())
    for digest in files.values():
        assert digest in pdf_text.replace("\n", " ")
        assert digest in html_text


def test_single_run_report_and_cli_errors(simulated_campaign, tmp_path):
    campaign, _, _ = simulated_campaign
    out = tmp_path / "single.html"
    printed = _invoke(["report", str(campaign), "--runs", "circle20", "--format", "html", "-o", str(out)])
    assert printed.startswith(f"wrote {out}\n")
    assert not out.with_suffix(".pdf").exists()
    text = out.read_text(encoding="utf-8")
    assert "single-run report" in text
    assert "figure-xy-circle20" in text
    assert "sine20" not in text
    result = CliRunner().invoke(metro, ["report", str(campaign), "--runs", "nope", "-o", str(tmp_path / "x")])
    assert result.exit_code != 0
    assert result.output.strip().splitlines() == [
        f"Error: {campaign}: no run 'nope' (runs: circle20, nocmd, sine20)"]
    assert list(tmp_path.glob("x*")) == []


def _calibration_summary() -> dict:
    """A summary in the shape of kinematics.CalibrationResult.summary()."""
    from metro import kinematics

    names = kinematics.PARAMETER_NAMES
    identifiable = [not name.startswith("l") for name in names]       # say the Δl are not
    parameters = {name: {"value_mm": 0.01 * (i + 1), "standard_uncertainty_mm": 0.001 if ok else None,
                         "identifiable": ok}
                  for i, (name, ok) in enumerate(zip(names, identifiable, strict=True))}
    return {"n_poses": 60, "weighted": True, "converged": True, "iterations": 7, "reason": "gradient small",
            "rms_residual_before_mm": 1.23456, "rms_residual_after_mm": 0.00789, "chi2_reduced": 1.02,
            "parameters": parameters,
            "identifiability": {"rank": 36, "condition_number": 57.5, "condition_number_full": None,
                                "noise_amplification": 0.0123, "singular_values": [1.0] * 42,
                                "null_combinations": ["leg 1: l1_mm - 0.98*a1_z_mm"],
                                "gauge": "minimum norm"}}


def test_stored_compensation_and_calibration_are_reported(simulated_campaign, tmp_path):
    from metro import metrology

    campaign, _, _ = simulated_campaign
    copy = tmp_path / "with_results.h5"
    store = metrology.Campaign(campaign).copy_to(copy)  # the index and its run files
    errors = store.read_run("circle20", parts=("errors",)).errors
    residual = 0.05 * errors.error                                   # what the model says remains
    pose_unit = "mm,mm,mm,deg,deg,deg"
    store.write_group("/compensation/circle20/dual-loop",
                      {"time_s": (errors.time_s, "s"), "commanded": (errors.commanded, pose_unit),
                       "predicted_error": (errors.error, pose_unit), "residual": (residual, pose_unit)},
                      attrs={"summary": {"method": "dual-loop"}})
    summary = _calibration_summary()
    store.write_group("/calibration/main", {"parameters_mm": (np.zeros(42), "mm")},
                      attrs={"summary": summary})
    report = reports.build_report(copy, runs=["circle20"])
    assert not any(t.key == "compensation" for t in report.tables)      # nothing measured after
    table = next(t for t in report.tables if t.key == "predicted-compensation")
    label, method, *_ = table.rows[0]
    assert label == "circle in xy, radius 20 mm"
    assert method == "dual-loop"
    usable = errors.valid
    before = np.linalg.norm(errors.error[usable, :3], axis=1)
    key = "predictions/compensation/circle20/dual-loop"
    assert report.numbers[f"{key}/before_mae_mm"] == format_value(before.mean(), "mm")
    after = np.linalg.norm(residual[:, :3], axis=1)
    assert report.numbers[f"{key}/predicted_max_mm"] == format_value(np.nanmax(after), "mm")
    assert any("predicted residuals" in m for m in report.section("compensation").missing)
    cal = report.section("calibration")
    assert cal.available
    assert report.numbers["calibration/condition_number"] == "57.5"
    assert report.numbers["calibration/a1_x_mm/U_mm"] == "0.0020"          # two significant digits
    assert report.numbers["calibration/l1_mm/U_mm"] == "n/a"
    only_calibration = dataclasses.replace(report, sections=(cal,))
    out = reports.write_report(only_calibration, tmp_path / "r", formats=("pdf",))[0]
    text = _pdf_text(out)
    assert "Kinematic calibration" in text
    assert "36 of 42 parameters are identifiable" in " ".join(text.split())
    assert "0.98*a1_z_mm" not in text                       # no raw null vectors
    # a calibration above the condition-number guidance is a warning in the summary
    summary["identifiability"]["condition_number"] = 5000.0
    store.write_group("/calibration/main", {"parameters_mm": (np.zeros(42), "mm")},
                      attrs={"summary": summary})
    ill = reports.build_report(copy, runs=["circle20"])
    warnings = [b.text for b in ill.section("summary").blocks
                if isinstance(b, reports.Paragraph) and b.style == "warning"]
    assert warnings
    assert "ill-conditioned" in warnings[0]
    # ... and on page 1, in the same words
    page1 = [b.text for b in ill.section("certificate").blocks
             if isinstance(b, reports.Paragraph) and b.style == "warning"]
    assert page1 == warnings
    assert ill.warnings == tuple(w.removeprefix("Warning: ").rstrip(".") for w in warnings)


@needs_poppler
def test_degenerate_runs_give_a_report(tmp_path):
    rng = np.random.default_rng(0)
    base = example_run("allbad", "sine", 20.0, rng)
    all_bad = dataclasses.replace(base, valid=np.zeros(base.n_frames, bool))
    t = np.arange(3) * 0.1
    poses = np.zeros((3, 6))
    tiny = reports.RunInput(name="tiny", time_s=t, measured=poses + 0.1, commanded=poses)
    inputs = reports.ReportInputs("edge.h5", runs=(all_bad, reports.RunInput(name="empty"), tiny))
    report = build_report_from_inputs(inputs, created_utc=CREATED)
    missing = " | ".join(report.section("method").missing)
    assert "run allbad: only 0 usable frame(s)" in missing
    assert "run empty: no poses" in missing
    assert "run tiny: only 3 usable frame(s)" in missing
    assert report.numbers["errors/allbad/x_mm/rmse"] == "n/a"
    assert report.numbers["errors/tiny/x_mm/mae"] == "0.10000"
    (pdf_path,) = reports.write_report(report, tmp_path / "edge", formats=("pdf",))
    assert "run tiny: only 3 usable frame(s)" in _pdf_text(pdf_path)


@needs_poppler
def test_pdf_text_layer_is_embedded_text_over_the_figures(tmp_path):
    """The page text is real text in embedded font subsets, drawn over the figure layer, one file."""
    import pypdf

    report = build_report_from_inputs(example_inputs(n_runs=2, seed=3), created_utc=CREATED)
    pdf_path = reports.render_pdf(report, tmp_path / "r.pdf")
    assert [p.name for p in tmp_path.iterdir()] == ["r.pdf"]          # no layer file left beside it
    fonts = subprocess.run(["pdffonts", str(pdf_path)], capture_output=True, text=True, check=True).stdout
    font_rows = [line.split() for line in fonts.splitlines()[2:] if line.strip()]
    assert font_rows
    assert all(row[-5] == "yes" for row in font_rows), fonts                       # every font embedded
    assert any("DejaVuSans" in row[0] for row in font_rows)
    reader = pypdf.PdfReader(pdf_path)
    first = reader.pages[0]
    xobjects = first["/Resources"]["/XObject"]
    assert "/MetroText1" in xobjects
    assert xobjects["/MetroText1"]["/Subtype"] == "/Form"
    # the figure layer comes first, the text layer is drawn last, from a clean graphics state
    contents = first["/Contents"]
    assert contents[0].get_object().get_data().strip() == b"q"
    assert contents[-1].get_object().get_data().split() == [b"Q", b"q", b"/MetroText1", b"Do", b"Q"]
    text = _pdf_text(pdf_path)
    assert f"Certificate {report.certificate_number}" in text
    assert f"page {len(reader.pages)} of {len(reader.pages)}" in text


@needs_poppler
def test_parallel_rendering_writes_the_same_numbers(tmp_path):
    run = example_run("sine_20", "sine", 20.0, np.random.default_rng(4), cycles=2)
    report = build_report_from_inputs(reports.ReportInputs("p.h5", runs=(run,)), created_utc=CREATED)
    html_path, pdf_path = reports.write_report(report, tmp_path / "p", parallel=True)
    pdf_tokens = _tokens(_pdf_text(pdf_path))
    html_tokens = _tokens(_check_html(html_path.read_text(encoding="utf-8"), report))
    for value in report.numbers.values():
        assert value in pdf_tokens
        assert value in html_tokens


@needs_poppler
def test_the_later_pages_drawn_in_a_second_process_make_the_same_document(tmp_path):
    import pypdf

    report = build_report_from_inputs(example_inputs(n_runs=4, seed=3), created_utc=CREATED)
    svgs_one: dict[str, str] = {}
    svgs_two: dict[str, str] = {}
    one = reports.render_pdf(report, tmp_path / "one.pdf", svgs=svgs_one, parallel=False)
    two = reports.render_pdf(report, tmp_path / "two.pdf", svgs=svgs_two, parallel=True)
    read_one, read_two = pypdf.PdfReader(one), pypdf.PdfReader(two)
    assert len(read_one.pages) >= 4
    assert len(read_two.pages) == len(read_one.pages)
    assert _pdf_text(two) == _pdf_text(one)

    def outline(reader):
        return [(item.title, reader.get_destination_page_number(item)) for item in reader.outline]

    assert outline(read_two) == outline(read_one)
    assert svgs_two.keys() == svgs_one.keys() == {f.key for f in report.figures}
    assert not list(tmp_path.glob("*.tail.pdf"))
    assert not list(tmp_path.glob("*.text.pdf"))


def test_cli_bad_campaign_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5", encoding="utf-8")
    result = CliRunner().invoke(metro, ["report", str(bad), "-o", str(tmp_path / "out")])
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"Error: {bad}: not an HDF5 campaign file")
    assert not list(tmp_path.glob("out*"))


# ---------------------------------------------------------------------------- speed and size
def test_both_formats_draw_each_figure_once(tmp_path, monkeypatch):
    from metro.reports import _figures

    report = build_report_from_inputs(example_inputs(n_runs=2, seed=3), created_utc=CREATED)
    calls: dict[str, int] = {}
    for kind, drawer in list(_figures.DRAWERS.items()):
        def counted(canvas, data, _drawer=drawer, _kind=kind):
            calls[_kind] = calls.get(_kind, 0) + 1
            return _drawer(canvas, data)
        monkeypatch.setitem(_figures.DRAWERS, kind, counted)
    html_path, _ = reports.write_report(report, tmp_path / "once", parallel=False)   # drawers counted here
    kinds: dict[str, int] = {}
    for figure in report.figures:
        kinds[figure.kind] = kinds.get(figure.kind, 0) + 1
    assert calls == kinds
    _check_html(html_path.read_text(encoding="utf-8"), report)


def test_one_error_figure_per_run_in_the_appendix():
    report = build_report_from_inputs(example_inputs(n_runs=2, seed=3), created_utc=CREATED)
    runs = report.section("runs")
    figures = [b for b in runs.blocks if isinstance(b, reports.Figure) and b.key.startswith("error-")]
    assert len(figures) == len({f.key for f in figures}) == sum(r.error is not None for r in
                                                                 example_inputs(n_runs=2, seed=3).runs)
    for figure in figures:
        assert figure.kind == "group_series"
        assert [label for label, _ in figure.data["series"]] == ["measured error"]


def _text_boxes(fig):
    """Window extents of every visible tick label, axis label and legend of ``fig`` (Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = []
    for ax in fig.axes:
        # labels of ticks outside the view exist but are not drawn
        (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
        texts = [ax.xaxis.label, ax.yaxis.label,
                 *(t for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1),
                 *(t for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1)]
        boxes += [(ax, t.get_text(), t.get_window_extent(renderer)) for t in texts
                  if t.get_visible() and t.get_text()]
    return boxes, renderer


@pytest.mark.parametrize("kind", ["group_series", "error_band", "scatter", "xy_path"])
def test_measured_layout_keeps_every_label_inside_and_off_the_other_axes(kind):
    from matplotlib.figure import Figure as MplFigure

    from metro.reports import _figures

    report = build_report_from_inputs(example_inputs(n_runs=2, seed=5), created_utc=CREATED)
    spec = next(f for f in report.figures if f.kind == kind)
    fig = _figures.make_figure(spec)
    assert isinstance(fig, MplFigure)
    boxes, renderer = _text_boxes(fig)
    width, height = fig.bbox.width, fig.bbox.height
    assert boxes
    for ax, text, box in boxes:
        assert min(box.x0, box.y0) >= -0.5, f"{kind}: {text!r} cut at the left or bottom"
        assert box.x1 <= width + 0.5, f"{kind}: {text!r} cut at the right"
        assert box.y1 <= height + 0.5, f"{kind}: {text!r} cut at the top"
        for other in fig.axes:
            if other is not ax:
                assert not box.overlaps(other.get_window_extent(renderer)), (
                    f"{kind}: {text!r} overlaps another panel")
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
    _check_figure_legends(fig, renderer, kind)
    assert legends


def _check_figure_legends(fig, renderer, kind: str) -> None:
    for legend in fig.legends:
        box = legend.get_window_extent(renderer)
        assert box.x0 >= -0.5, f"{kind}: the legend is cut at the left"
        assert box.x1 <= fig.bbox.width + 0.5, f"{kind}: the legend is cut at the right"
        assert box.y1 <= fig.bbox.height + 0.5, f"{kind}: the legend is cut at the top"
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), f"{kind}: the legend covers a panel"


def test_a_long_figure_legend_wraps_onto_rows_inside_the_figure():
    from metro.reports import _figures

    time_s = np.linspace(0.0, 100.0, 400)
    error = np.random.default_rng(0).normal(size=(400, 6))
    flagged = np.zeros(400, dtype=bool)
    flagged[100:120] = True
    spec = reports.Figure("g", "c", "group_series", {
        "time_s": time_s, "flagged": flagged,
        "series": [("before (measured)", error), ("after (predicted by the model, a long method name)",
                                                  error / 5)]}, (6.8, 2.6))
    fig = _figures.make_figure(spec)
    _, renderer = _text_boxes(fig)
    (legend,) = fig.legends
    assert legend._ncols < 6          # six entries do not fit on one row of 6.8 in
    _check_figure_legends(fig, renderer, "group_series")


def test_compact_svg_rounds_geometry_and_keeps_text():
    # private on purpose: the SVG compaction rule, seen publicly only inside whole HTML files
    from metro.reports._figures import compact_svg

    svg = ('<svg><metadata><rdf:RDF>x</rdf:RDF></metadata><path d="M 38.254999 170.951234 L 1 2"/>'
           '<use x="44.909822" y="170.95"/><text x="1.23456" transform="rotate(-0 44.909822 1.5)">'
           '0.000153</text></svg>')
    assert compact_svg(svg) == ('<svg><path d="M 38.25 170.95 L 1 2"/><use x="44.90" y="170.95"/>'
                                '<text x="1.23" transform="rotate(-0 44.90 1.5)">0.000153</text></svg>')


def test_input_files_are_listed_once_with_the_runs_that_read_them(tmp_path, monkeypatch):
    from metro.reports import SourceFile

    monkeypatch.chdir(tmp_path)                              # the campaign is named relative to here
    lab = tmp_path / "lab"
    inputs = example_inputs(n_runs=3, seed=2, with_model=False)
    shared = SourceFile(str(lab / "robots" / "hexapod.toml"), "a" * 64)
    runs = tuple(
        dataclasses.replace(run, sources=(shared,
                                          SourceFile(str(lab / "runs" / f"{run.name}.tsv"), f"{i}" * 64)))
        for i, run in enumerate(inputs.runs)
    )
    two_of_three = SourceFile(str(lab / "runs" / "commands.csv"), "c" * 64)
    runs = (dataclasses.replace(runs[0], sources=runs[0].sources + (two_of_three,)),
            dataclasses.replace(runs[1], sources=runs[1].sources + (two_of_three,)), runs[2])
    inputs = dataclasses.replace(inputs, runs=runs, sources=(SourceFile("campaign.h5", "f" * 64),))
    report = build_report_from_inputs(inputs, created_utc=CREATED)
    table = next(t for t in report.tables if t.key == "input-files")
    rows = {row[0]: row for row in table.rows}
    assert len(table.rows) == 1 + 1 + 3 + 1                 # campaign, shared, one per run, commands
    assert f"relative to {tmp_path}." in table.notes
    assert rows["campaign.h5"][1:] == ("f" * 64, "campaign")
    assert rows["lab/robots/hexapod.toml"][1:] == ("a" * 64, "all 3 runs")
    assert rows["lab/runs/commands.csv"][2] == f"{runs[0].name}, {runs[1].name}"
    assert rows[f"lab/runs/{runs[2].name}.tsv"][2] == runs[2].name
