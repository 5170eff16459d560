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


Block = Paragraph | KeyValues | Table | Figure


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
    """

    title: str
    subtitle: str
    sections: tuple[Section, ...]
    numbers: Mapping[str, str] = field(default_factory=dict)
    created_utc: str = ""
    certificate_number: str = ""
    dcc: Any = None

    def heading(self, section: Section) -> str:
        """Return the numbered heading of a section: ``2. Summary``, ``Appendix A. Details per run``.

        The certificate (the first section) has no number.
        """
        index = self.sections.index(section)
        if index == 0 and section.key == "certificate":
            return section.title
        if section.appendix:
            letter = "ABCDEFGHIJ"[sum(s.appendix for s in self.sections[:index])]
            return f"Appendix {letter}. {section.title}"
        number = sum(not s.appendix and s.key != "certificate" for s in self.sections[:index]) + 1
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
