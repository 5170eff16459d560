"""The report as data: sections of blocks (paragraphs, key-value lists, tables, figures).

A :class:`Report` is built once (:func:`reports.build_report`) and rendered by
:func:`reports.render_html` and :func:`reports.render_pdf`; both print the same
strings, which come from :func:`reports.format_value`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text.

    ``style``: ``"body"``, ``"verdict"`` (the statement of conformity), ``"warning"``,
    ``"missing"`` (what the campaign lacks) or ``"subheading"`` (starts a run's details).
    """

    text: str
    style: str = "body"


@dataclass(frozen=True)
class KeyValues:
    """A two-column list of labelled values (header fields, assumptions)."""

    items: tuple[tuple[str, str], ...]
    caption: str = ""


@dataclass(frozen=True)
class Columns:
    """Key-value lists set side by side (page 1: item tested beside the instrument)."""

    blocks: tuple[KeyValues, ...]


@dataclass(frozen=True)
class HeaderCell:
    """A table header cell spanning ``span`` columns."""

    text: str
    span: int = 1


@dataclass(frozen=True)
class Table:
    """A table of formatted strings.

    Attributes
    ----------
    key : str
        Stable identifier (``"errors-sine_20"``), used as the HTML id.
    caption : str
    header : tuple of tuple of HeaderCell
        One or more header rows (spans allow the paper's grouped layouts).
    rows : tuple of tuple of str
        Body rows, already formatted.
    notes : str
        A line under the table (units, definitions).
    """

    key: str
    caption: str
    header: tuple[tuple[HeaderCell, ...], ...]
    rows: tuple[tuple[str, ...], ...]
    notes: str = ""

    @property
    def n_columns(self) -> int:
        """Number of columns."""
        return sum(cell.span for cell in self.header[-1]) if self.header else len(self.rows[0])

    @classmethod
    def simple(cls, key: str, caption: str, columns: tuple[str, ...],
               rows: list[tuple[str, ...]], notes: str = "") -> Table:
        """Build a table with one header row.

        Parameters
        ----------
        key, caption : str
        columns : tuple of str
        rows : list of tuple of str
        notes : str

        Returns
        -------
        Table
        """
        return cls(key, caption, (tuple(HeaderCell(c) for c in columns),), tuple(rows), notes)


@dataclass(frozen=True, eq=False)
class Figure:
    """A figure described by its kind and plot data; drawn by :mod:`reports._figures`.

    Attributes
    ----------
    key : str
        Stable identifier (``"errors-sine_20"``), used as the HTML id.
    caption : str
    kind : str
        Name of the drawing function in ``reports._figures.DRAWERS``.
    data : Mapping
        Arrays and labels the drawing function needs.
    size_in : tuple of float
        Width and height in inches at print size.
    """

    key: str
    caption: str
    kind: str
    data: Mapping[str, Any]
    size_in: tuple[float, float] = (7.0, 4.2)


@dataclass(frozen=True)
class Assessment:
    """One specification limit on the certificate: assessed, or not assessed and why.

    The certificate's results table, its verdict and a DCC are made from these.

    Attributes
    ----------
    key : str
        Characteristic key (``AT_p_mm``; see ``reports.CHARACTERISTICS``).
    characteristic : str
        Its name in words with the ISO 9283 symbol: ``Path accuracy (AT_p)``.
    group : str
        Robot state: ``as found`` or ``after compensation``.
    unit : str
        ``mm`` or ``deg``.
    limit : float or None
        Upper limit; ``None`` for a headline value shown without a specification.
    value, expanded_u : float
        Measured value and its U (k = 2); NaN when not assessed (or U unknown).
    value_text, u_text, limit_text : str
        As printed (:func:`reports.format_measurement`), without the unit.
    decision : str
        ``pass``, ``fail``, ``not proven``, ``no limit`` or ``not assessed``.
    reason : str
        Why it was not assessed (empty when assessed).
    run : str
        The measured run that gave the value (the worst of the group).
    cycles : int
        Cycles n of that run (0 when not assessed).
    source : str
        For ``after compensation``: which compensation and of which run the measured
        run executed (``dual-loop compensation of run sine_x_20``); else empty.
    """

    key: str
    characteristic: str
    group: str
    unit: str
    limit: float | None
    value: float
    expanded_u: float
    value_text: str
    u_text: str
    limit_text: str
    decision: str
    reason: str = ""
    run: str = ""
    cycles: int = 0
    source: str = ""

    @property
    def assessed(self) -> bool:
        """True when a value was measured for it."""
        return self.decision != NOT_ASSESSED


NOT_ASSESSED = "not assessed"
NOT_STATED = "not stated"
# printed at the top of every page (PDF, HTML) until a reviewer is named
DRAFT_MARK = "DRAFT — not reviewed: not valid as a certificate"

Block = Paragraph | KeyValues | Columns | Table | Figure


@dataclass(frozen=True)
class Section:
    """A titled section; ``missing`` lists what the campaign lacks for it.

    ``appendix`` sections are lettered (A, B, ...) instead of numbered and start
    on a new page.
    """

    key: str
    title: str
    blocks: tuple[Block, ...] = ()
    missing: tuple[str, ...] = ()
    appendix: bool = False

    @property
    def key_values(self) -> tuple[tuple[str, str], ...]:
        """Every (label, value) of the section's key-value lists, those set side by side included."""
        lists = [kv for b in self.blocks for kv in (b.blocks if isinstance(b, Columns) else (b,))
                 if isinstance(kv, KeyValues)]
        return tuple(item for kv in lists for item in kv.items)

    @property
    def available(self) -> bool:
        """True when the section holds any content beyond its missing notes."""
        return any(not (isinstance(b, Paragraph) and b.style == "missing") for b in self.blocks)


@dataclass(frozen=True, eq=False)
class Report:
    """A complete report.

    Attributes
    ----------
    title : str
    subtitle : str
    sections : tuple of Section
    numbers : Mapping[str, str]
        Every key number by a stable name (``"run/sine_20/mae/x_mm"``), formatted as
        printed; the tests compare them with the rendered HTML and PDF text.
    created_utc : str
    certificate_number : str
    dcc : reports._dcc_model.DccRecord or None
        What the report's Digital Calibration Certificate states (``write_report`` writes
        it beside the PDF when it lists no missing field).
        As stated (``metro annotate --certificate-number``); empty when not stated.
    draft : bool
        True until a reviewer is set: every page says DRAFT.
    assessments : tuple of Assessment
        Page 1's results: every specification limit (or, without one, the headline
        characteristics), in the order printed.
    fields : Mapping[str, str]
        The certificate's fields by annotation name (``operator``, ``lab``,
        ``instrument_serial``, ``payload_kg``, ``measurement_date`` ...) as printed:
        ``"not stated"`` where nobody gave one.
    warnings : tuple of str
        Warnings page 1 repeats from the summary (calibration not converged or
        ill-conditioned, a diverging refinement loop).
    """

    title: str
    subtitle: str
    sections: tuple[Section, ...]
    numbers: Mapping[str, str] = field(default_factory=dict)
    created_utc: str = ""
    certificate_number: str = ""
    dcc: Any = None
    draft: bool = True
    assessments: tuple[Assessment, ...] = ()
    fields: Mapping[str, str] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def heading(self, section: Section) -> str:
        """Return the numbered heading of a section: ``2. Summary``, ``Appendix A. Details per run``.

        The certificate (the first section) has no number.
        """
        index = self.sections.index(section)
        if section.key in ("certificate", "certificate-continued"):
            return section.title
        if section.appendix:
            letter = "ABCDEFGHIJ"[sum(s.appendix for s in self.sections[:index])]
            return f"Appendix {letter}. {section.title}"
        number = sum(not s.appendix and not s.key.startswith("certificate")
                     for s in self.sections[:index]) + 1
        return f"{number}. {section.title}"

    def section(self, key: str) -> Section:
        """Return the section called ``key``."""
        for section in self.sections:
            if section.key == key:
                return section
        raise KeyError(key)

    @property
    def verdict(self) -> str:
        """The statement of conformity (the certificate's verdict line)."""
        for section in self.sections:
            for block in section.blocks:
                if isinstance(block, Paragraph) and block.style == "verdict":
                    return block.text
        return ""

    @property
    def figures(self) -> tuple[Figure, ...]:
        """Every figure, in order."""
        return tuple(b for s in self.sections for b in s.blocks if isinstance(b, Figure))

    @property
    def tables(self) -> tuple[Table, ...]:
        """Every table, in order."""
        return tuple(b for s in self.sections for b in s.blocks if isinstance(b, Table))
