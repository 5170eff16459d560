"""Build a report from a campaign and write it as HTML and/or PDF."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from ._build import build_report_from_inputs
from ._campaign import inputs_from_campaign
from ._dcc import write_dcc
from ._exceptions import ReportError
from ._html import write_html
from ._model import Report
from ._pdf import render_pdf
from ._settings import FORMATS, ReportSettings
from ._spec import Specification


def build_report(campaign_path: str | Path, runs: Sequence[str] | None = None,
                 model: str | Path | None = None, title: str | None = ReportSettings.title,
                 calibration: str | Path | None = None, spec: str | Path | None = None) -> Report:
    """Build the report model of a campaign (all runs, or the named ones).

    Parameters
    ----------
    campaign_path : str or Path
        Campaign HDF5 file (metrology.Campaign).
    runs : sequence of str, optional
        Runs to report; one run gives a single-run report.
    model : str or Path, optional
        Model checkpoint whose predictions and training curves are added.
    title : str, optional
    calibration : str or Path, optional
        Calibration summary JSON, used when the campaign stores no calibration.
    spec : str or Path, optional
        Specification TOML to decide against (default: the one stored with
        ``metro annotate --spec``, else the robot TOML's ``[specification]``).

    Returns
    -------
    Report
    """
    specification = None if spec is None else Specification.from_toml(spec)
    inputs = inputs_from_campaign(campaign_path, runs=runs, model=model, calibration=calibration)
    return build_report_from_inputs(inputs, title=title, spec=specification)


def write_report(report: Report, out: str | Path, formats: Sequence[str] = ReportSettings.formats,
                 parallel: bool | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 sign_key: str | Path | None = None, sign_cert: str | Path | None = None) -> list[Path]:
    """Write ``OUT.html`` and/or ``OUT.pdf`` atomically, and ``OUT.dcc.xml`` beside the PDF.

    The DCC (:func:`reports.write_dcc`, the PDF embedded) is written when the PDF is and
    the campaign states every field the DCC schema requires (``report.dcc.missing`` is
    empty); otherwise none is written, and an ``OUT.dcc.xml`` left by an earlier run is
    removed (it would not match the new PDF).

    Parameters
    ----------
    report : Report
    out : str or Path
        Output stem; a ``.html`` or ``.pdf`` suffix is dropped.
    formats : sequence of {"html", "pdf"}
    parallel : bool, optional
        Draw the PDF's later pages in a second process (default: when a second
        CPU is idle; see :func:`render_pdf`).  The content is the same either way.
    progress : callable, optional
        Called as ``progress(done, total)`` while the PDF pages are drawn.
    sign_key, sign_cert : str or Path, optional
        Sign the DCC with this private key and X.509 certificate (PEM).

    Returns
    -------
    list of Path
        The files written, HTML first, the DCC last.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ReportError(f"report format: unknown format {unknown[0] if unknown else '(none)'!r} "
                          f"(known: html, pdf, both)")
    stem = Path(out)
    if stem.suffix.lower() in (".html", ".pdf"):
        stem = stem.with_suffix("")
    html_path, pdf_path = stem.with_suffix(".html"), stem.with_suffix(".pdf")
    both = "html" in formats and "pdf" in formats
    if both:
        # each figure is built once, drawn on its PDF page and cut from it as the HTML's SVG
        svgs: dict[str, str] = {}
        pdf_written = render_pdf(report, pdf_path, svgs=svgs, progress=progress, parallel=parallel)
        written = [write_html(report, html_path, svgs=svgs), pdf_written]
    elif "html" in formats:
        return [write_html(report, html_path)]
    else:
        written = [render_pdf(report, pdf_path, progress=progress, parallel=parallel)]
    return written + _dcc_beside(report, stem, written[-1], sign_key, sign_cert)


def _dcc_beside(report: Report, stem: Path, pdf_path: Path, key: str | Path | None,
                cert: str | Path | None) -> list[Path]:
    """Write ``STEM.dcc.xml`` when the report's DCC is complete, else remove a stale one."""
    path = stem.with_name(stem.name + ".dcc.xml")
    if report.dcc is None or report.dcc.missing:
        path.unlink(missing_ok=True)
        return []
    return [write_dcc(report, path, pdf_path, key, cert)]
