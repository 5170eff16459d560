"""The report settings: one frozen dataclass whose defaults every entry point takes.

``metro report``, a campaign manifest's ``[plan.report]`` and :func:`build_report` /
:func:`write_report` read their defaults from :class:`ReportSettings`, so a report
written from the CLI and one written by ``metro campaign run`` without settings have
the same title and formats.
"""

from __future__ import annotations

from dataclasses import dataclass

FORMATS: tuple[str, ...] = ("html", "pdf")
"""The formats a report can be written in."""


@dataclass(frozen=True)
class ReportSettings:
    """How a report is titled and which files it is written as.

    Attributes
    ----------
    title : str or None
        Report title; ``None``: ``"Test report: <campaign>"`` (:meth:`title_for`).
    formats : tuple of str
        Files to write, a subset of :data:`FORMATS` (``OUT.html``, ``OUT.pdf``; the PDF
        brings its DCC ``OUT.dcc.xml``).

    Examples
    --------
    >>> ReportSettings().title_for("lab-2026")
    'Test report: lab-2026'
    >>> ReportSettings(title="Acceptance").title_for("lab-2026")
    'Acceptance'
    """

    title: str | None = None
    formats: tuple[str, ...] = FORMATS

    def title_for(self, campaign: str) -> str:
        """Return the title printed on the report of ``campaign`` (its name, may be empty)."""
        if self.title:
            return self.title
        return f"Test report: {campaign}" if campaign else "Test report"
