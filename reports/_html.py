"""Render a :class:`reports.Report` as one self-contained HTML file.

Figures are inline SVG (text kept as text), the style sheet is inlined, and the
page references no external resource, so it reads offline and prints on A4.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from metro.core import atomic_path, software_version

from ._figures import svg_of
from ._format import iso_datetime
from ._model import DRAFT_MARK, Report

_NUMBER = re.compile(r"^([-+]?(\d+(\.\d*)?|n/a)|—)$")
_HASH = re.compile(r"^[0-9a-f]{64}$")


_DECISIONS = {"pass": "decision pass", "fail": "decision fail", "not proven": "decision unproven"}


def classify_cell(value: str) -> str:
    """Return how a table cell is set: ``hash``, a decision's class, ``num`` or ``text``."""
    if _HASH.match(value):
        return "hash"
    if value in _DECISIONS:
        return _DECISIONS[value]
    return "num" if _NUMBER.match(value) or _NUMBER.match(value.rsplit(" ", 1)[0]) and value.endswith(
        (" mm", " deg", " µm")) else "text"


def _environment():
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("metro.reports", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=False,
        lstrip_blocks=False,
    )


_SVG_ID_REF = re.compile(r'(id="|url\(#|href="#)([^")]+)')


def _svg_ids_unique(svg: str, prefix: str) -> str:
    """Make the ids inside one SVG unique in the page (matplotlib reuses clip-path ids)."""
    return _SVG_ID_REF.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", svg)


def render_html(report: Report, layouts: dict[str, dict[str, float]] | None = None,
                svgs: Mapping[str, str] | None = None) -> str:
    """Render the report as a self-contained HTML document.

    Parameters
    ----------
    report : Report
    layouts : dict, optional
        Filled with each figure's layout (for :func:`render_pdf` to reuse).
    svgs : mapping, optional
        Figures already drawn (``Figure.key`` -> SVG text, see :func:`render_pdf`);
        the others are drawn here.

    Returns
    -------
    str
        The HTML text.
    """
    css = resources.files("metro.reports").joinpath("templates/report.css").read_text(encoding="utf-8")
    figures = report.figures
    drawn = svgs or {}
    svgs = {f.key: _svg_ids_unique(drawn[f.key] if f.key in drawn else svg_of(f, layouts), f"f{i}")
            for i, f in enumerate(figures)}
    numbers = {f.key: i + 1 for i, f in enumerate(figures)}
    table_numbers = {t.key: i + 1 for i, t in enumerate(report.tables)}
    template = _environment().get_template("report.html.j2")
    return template.render(report=report, css=css, svgs=svgs, figure_numbers=numbers,
                           table_numbers=table_numbers,
                           classify=classify_cell, version=software_version(), draft_mark=DRAFT_MARK,
                           issued=iso_datetime(report.created_utc))


def write_html(report: Report, path: str | Path,
               layouts: dict[str, dict[str, float]] | None = None,
               svgs: Mapping[str, str] | None = None) -> Path:
    """Write the report's HTML atomically to ``path``.

    Parameters
    ----------
    report : Report
    path : str or Path
    layouts : dict, optional
        Filled with each figure's layout (see :func:`render_html`).
    svgs : mapping, optional
        Figures already drawn (see :func:`render_html`).

    Returns
    -------
    Path
    """
    text = render_html(report, layouts, svgs)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
