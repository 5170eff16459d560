"""The PDF's flow layout: blocks placed top to bottom on A4 pages, tables split across pages.

Paragraphs and wide table cells are wrapped with the text layer's metrics
(:class:`~._pdf_text.Measure`); long tables repeat their header on each page; headings are
kept with what follows; page 2's table of contents is filled in once every section has its
page. The result is a list of :class:`Page` (drawing operations), drawn by :mod:`._pdf`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ._html import classify_cell
from ._model import Columns, Figure, KeyValues, Paragraph, Report, Table
from ._pdf_style import (
    ACCENT,
    BODY_PT,
    CAPTION_PT,
    CELL_PAD_IN,
    KEEP_WHOLE_TABLE_IN,
    MARGIN_BOTTOM_IN,
    MARGIN_TOP_IN,
    MARGIN_X_IN,
    MONO,
    MUTED,
    PAGE_H_IN,
    PAGE_W_IN,
    RULE,
    TABLE_PT,
    TEXT_W_IN,
    WARN,
    line_height_in,
)
from ._pdf_text import Measure


def cell_family(cell: str) -> str | None:
    """Return the face a table cell is set in: checksums monospaced, everything else the body font."""
    return MONO if classify_cell(cell) == "hash" else None


@dataclass
class Page:
    ops: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


class Flow:
    """Top-to-bottom placement of blocks on A4 pages (coordinates in inches from the top left)."""

    def __init__(self) -> None:
        self.pages: list[Page] = [Page()]
        self.y = MARGIN_TOP_IN

    @property
    def bottom(self) -> float:
        return PAGE_H_IN - MARGIN_BOTTOM_IN

    def room(self) -> float:
        return self.bottom - self.y

    def new_page(self) -> None:
        self.pages.append(Page())
        self.y = MARGIN_TOP_IN

    def ensure(self, height: float) -> None:
        if height > self.room() and self.y > MARGIN_TOP_IN + 1e-6:
            self.new_page()

    def text(self, x: float, y: float, text: str, size: float, **kw: Any) -> None:
        self.pages[-1].ops.append(("text", {"x": x, "y": y, "s": text, "size": size, **kw}))

    def line(self, x0: float, x1: float, y: float, width: float = 0.5, color: str = RULE) -> None:
        self.pages[-1].ops.append(("line", {"x0": x0, "x1": x1, "y": y, "width": width, "color": color}))

    def rect(self, x: float, y: float, w: float, h: float, color: str) -> None:
        self.pages[-1].ops.append(("rect", {"x": x, "y": y, "w": w, "h": h, "color": color}))

    def figure(self, spec: Figure, x: float, y: float, w: float, h: float) -> None:
        self.pages[-1].ops.append(("figure", {"spec": spec, "x": x, "y": y, "w": w, "h": h}))


@dataclass
class _TableGrid:
    """A table measured for the page: column widths and positions, wrapped cells, caption, notes."""

    measure: Measure
    widths: list[float]
    xs: list[float]                           # column edges, inches from the left page edge
    line_h: float
    header_rows: list[tuple[list[tuple[int, int, list[str]]], float]] = field(default_factory=list)
    body_rows: list[tuple[tuple[str, ...], list[list[str]], float]] = field(default_factory=list)
    caption: str = ""
    caption_lines: list[str] = field(default_factory=list)
    notes_lines: list[str] = field(default_factory=list)
    notes_h: float = 0.0

    @property
    def x0(self) -> float:
        return self.xs[0]

    @property
    def total_w(self) -> float:
        return sum(self.widths)

    @property
    def header_h(self) -> float:
        return sum(h for _, h in self.header_rows)

    def cell_lines(self, text: str, width: float, weight: str = "normal") -> list[str]:
        """Wrap a cell's text into its column (less the padding)."""
        return self.measure.wrap(text, width - 2 * CELL_PAD_IN, TABLE_PT, weight, cell_family(text))


class Layout:
    def __init__(self, report: Report) -> None:
        self.report = report
        self.measure = Measure()
        self.flow = Flow()
        self.figure_number = 0
        self.table_number = 0

    # -- primitives -----------------------------------------------------------------------
    def paragraph_lines(self, text: str, size: float, width: float = TEXT_W_IN,
                        weight: str = "normal") -> list[str]:
        return self.measure.wrap(text, width, size, weight)

    def put_lines(self, lines: list[str], size: float, x: float = MARGIN_X_IN, **kw: Any) -> None:
        flow = self.flow
        for line in lines:
            flow.ensure(line_height_in(size))
            flow.text(x, flow.y, line, size, **kw)
            flow.y += line_height_in(size)

    # -- blocks ---------------------------------------------------------------------------
    def title(self, text: str) -> None:
        flow = self.flow
        flow.text(MARGIN_X_IN, flow.y, text, 16, weight="bold", color=ACCENT)
        flow.y += line_height_in(16) + 0.02
        flow.text(MARGIN_X_IN, flow.y, self.report.title, 9, color=MUTED)
        flow.y += line_height_in(9) + 0.05
        flow.line(MARGIN_X_IN, PAGE_W_IN - MARGIN_X_IN, flow.y, 1.5, ACCENT)
        flow.y += 0.12

    def heading(self, text: str, next_height: float) -> None:
        flow = self.flow
        height = line_height_in(13) + 0.25
        flow.ensure(height + min(next_height, 2.0))
        if flow.y > MARGIN_TOP_IN + 1e-6:
            flow.y += 0.12
        flow.text(MARGIN_X_IN, flow.y, text, 13, weight="bold", color=ACCENT)
        flow.y += line_height_in(13)
        flow.line(MARGIN_X_IN, PAGE_W_IN - MARGIN_X_IN, flow.y, 0.6, RULE)
        flow.y += 0.1

    def subheading(self, block: Paragraph) -> None:
        lines = self.paragraph_lines(block.text, BODY_PT, weight="bold")
        self.flow.ensure(len(lines) * line_height_in(BODY_PT) + 1.5)
        self.flow.y += 0.1
        self.put_lines(lines, BODY_PT, weight="bold", color=ACCENT)
        self.flow.y += 0.06

    def contents(self, page: Page, starts: list[tuple[str, int]]) -> None:
        """Fill the reserved contents page: one line per section with its page number."""
        y = MARGIN_TOP_IN
        page.ops.append(("text", {"x": MARGIN_X_IN, "y": y, "s": "Contents", "size": 13, "weight": "bold",
                                  "color": ACCENT}))
        y += line_height_in(13) + 0.15
        right = PAGE_W_IN - MARGIN_X_IN
        for text, number in starts:
            page.ops.append(("text", {"x": MARGIN_X_IN, "y": y, "s": text, "size": BODY_PT + 1}))
            page.ops.append(("text", {"x": right, "y": y, "s": str(number), "size": BODY_PT + 1,
                                      "ha": "right"}))
            page.ops.append(("line", {"x0": MARGIN_X_IN, "x1": right, "y": y + line_height_in(BODY_PT + 1),
                                      "width": 0.3, "color": RULE}))
            y += line_height_in(BODY_PT + 1) + 0.08

    def paragraph(self, block: Paragraph) -> None:
        size = BODY_PT
        if block.style == "subheading":
            self.subheading(block)
            return
        style = {"body": {}, "verdict": {"weight": "bold", "color": ACCENT},
                 "warning": {"weight": "bold", "color": WARN},
                 "missing": {"color": WARN, "style": "italic"}}[block.style]
        lines = self.paragraph_lines(block.text, size, TEXT_W_IN - (0.15 if block.style == "verdict" else 0),
                                     style.get("weight", "normal"))
        height = len(lines) * line_height_in(size)
        if height <= 3.0:
            self.flow.ensure(height)
        if block.style == "verdict":
            self.flow.rect(MARGIN_X_IN, self.flow.y - 0.03, 0.05, height + 0.04, ACCENT)
            self.put_lines(lines, size, MARGIN_X_IN + 0.15, **style)
        else:
            self.put_lines(lines, size, **style)
        self.flow.y += 0.08

    def estimate(self, block: Any) -> float:
        """Height of the first unbreakable part of a block (to keep headings with it)."""
        if isinstance(block, Figure):
            w = min(block.size_in[0], TEXT_W_IN)
            return block.size_in[1] * w / block.size_in[0] + 0.4
        if isinstance(block, Paragraph):
            # a paragraph up to 3 in high is kept whole (see paragraph), a longer one may break
            height = len(self.paragraph_lines(block.text, BODY_PT)) * line_height_in(BODY_PT)
            return height if height <= 3.0 else 3 * line_height_in(BODY_PT)
        if isinstance(block, Table | KeyValues | Columns):
            return 0.9
        return 0.3

    def _keyvalue_lines(self, block: KeyValues, width: float) -> tuple[float, list[tuple[list, list, float]]]:
        """Label width and, per item, its label lines, value lines and height, in a column ``width`` wide."""
        size = BODY_PT - 0.5
        label_w = min(2.3, 0.46 * width, max(self.measure.line_width(k, size) for k, _ in block.items) + 0.15)
        out = []
        for label, value in block.items:
            label_lines = self.paragraph_lines(label, size, label_w - 0.1)
            value_lines = self.paragraph_lines(value, size, width - label_w)
            lines = max(len(label_lines), len(value_lines))
            out.append((label_lines, value_lines, lines * line_height_in(size) + 0.025))
        return label_w, out

    def keyvalues(self, block: KeyValues, x0: float = MARGIN_X_IN, width: float = TEXT_W_IN,
                  breaks: bool = True) -> float:
        """Lay a key-value list out in the column from ``x0``; return the y below it.

        ``breaks``: the list may move to a new page item by item (a list beside another
        is placed whole, see :meth:`columns`).
        """
        size = BODY_PT - 0.5
        label_w, items = self._keyvalue_lines(block, width)
        if block.caption:
            if breaks:
                self.flow.ensure(line_height_in(size) * 3)
            self.flow.text(x0, self.flow.y, block.caption, size, weight="bold")
            self.flow.y += line_height_in(size)
        for label_lines, value_lines, height in items:
            if breaks:
                self.flow.ensure(height)
            y0 = self.flow.y
            for i, line in enumerate(label_lines):
                self.flow.text(x0, y0 + i * line_height_in(size), line, size, color=MUTED)
            for i, line in enumerate(value_lines):
                self.flow.text(x0 + label_w, y0 + i * line_height_in(size), line, size)
            self.flow.y = y0 + height
            self.flow.line(x0, x0 + width, self.flow.y - 0.015, 0.3)
        self.flow.y += 0.1
        return self.flow.y

    def _column_height(self, kv: KeyValues, width: float) -> float:
        size = BODY_PT - 0.5
        return (line_height_in(size) * bool(kv.caption)
                + sum(h for *_, h in self._keyvalue_lines(kv, width)[1]))

    def column_split(self, blocks: list[Columns]) -> float:
        """Share of the left column for the side-by-side pairs of a section, the same for all of them.

        The split (35-65 % of the width) that makes the pairs shortest in all: long
        values wrap less beside short ones, and the columns stay aligned down the page.
        """
        room = TEXT_W_IN - 0.25
        pairs = [b for b in blocks if len(b.blocks) == 2]

        def total(f: float) -> float:
            return sum(max(self._column_height(b.blocks[0], room * f),
                           self._column_height(b.blocks[1], room * (1.0 - f))) for b in pairs)

        return min((0.5, 0.45, 0.55, 0.4, 0.6, 0.35, 0.65), key=total) if pairs else 0.5

    def columns(self, block: Columns, split: float = 0.5) -> None:
        """Key-value lists side by side, kept on one page; two lists split ``split`` : 1 - ``split``."""
        gap = 0.25
        n = len(block.blocks)
        room = TEXT_W_IN - gap * (n - 1)
        widths = [room * split, room * (1.0 - split)] if n == 2 else [room / n] * n
        self.flow.ensure(max(self._column_height(kv, w) for kv, w in zip(block.blocks, widths, strict=True))
                         + 0.1)
        top, bottom, x = self.flow.y, self.flow.y, MARGIN_X_IN
        for kv, width in zip(block.blocks, widths, strict=True):
            self.flow.y = top
            bottom = max(bottom, self.keyvalues(kv, x, width, breaks=False))
            x += width + gap
        self.flow.y = bottom

    def table(self, block: Table) -> None:
        """Place a table: caption, header, rows (split across pages, header repeated), notes."""
        self.table_number += 1
        grid = self._table_grid(block)
        whole = (len(grid.caption_lines) * line_height_in(CAPTION_PT + 0.5) + grid.header_h
                 + sum(h for _, _, h in grid.body_rows) + grid.notes_h + 0.2)
        if whole <= KEEP_WHOLE_TABLE_IN:
            self.flow.ensure(whole)        # a short table is never split across pages
        self._table_header(grid, continued=False)
        body_rows = grid.body_rows
        group = ""          # first-column value of the group a row belongs to (blank = as above)
        for index, (row, lines, h) in enumerate(body_rows):
            last = index == len(body_rows) - 1
            need = h + (grid.notes_h if last else 0.0)
            if index == len(body_rows) - 2 and index > 1:
                need += body_rows[-1][2] + grid.notes_h      # the last row never goes alone onto a page
            if need > self.flow.room() and index > 0:
                self.flow.line(grid.x0, grid.x0 + grid.total_w, self.flow.y, 0.9, "#222222")
                self.flow.new_page()
                self._table_header(grid, continued=True)
                if row[0] == "" and group:
                    # a group continued on a new page gets its label again
                    row = (group, *row[1:])
                    lines = [grid.cell_lines(group, grid.widths[0]), *lines[1:]]
                    h = max(h, len(lines[0]) * grid.line_h + 2 * 0.025)
            if row[0]:
                group = row[0]
            self._table_row(grid, row, lines, h)
        self.flow.line(grid.x0, grid.x0 + grid.total_w, self.flow.y, 0.9, "#222222")
        self.flow.y += 0.06
        if grid.notes_lines:
            self.put_lines(grid.notes_lines, CAPTION_PT - 0.5, color=MUTED)
        self.flow.y += 0.14

    def _column_widths(self, block: Table, size: float) -> list[float]:
        """Column widths: each column's widest cell, squeezed in proportion to slack to fit the text width."""
        ncol = block.n_columns
        pad = CELL_PAD_IN
        natural = [0.0] * ncol
        for row in block.rows:
            for j, cell in enumerate(row):
                width = self.measure.line_width(cell, size, family=cell_family(cell))
                natural[j] = max(natural[j], width + 2 * pad)
        # single-span header cells set a minimum width; spanned ones widen their last column
        for row in block.header:
            j = 0
            for cell in row:
                need = self.measure.line_width(cell.text, size, "bold") + 2 * pad
                if cell.span == 1:
                    natural[j] = max(natural[j], need)
                else:
                    have = sum(natural[j:j + cell.span])
                    if need > have:
                        for k in range(j, j + cell.span):
                            natural[k] += (need - have) / cell.span
                j += cell.span
        widths = list(natural)
        if sum(widths) > TEXT_W_IN:
            minimum = [self._min_width(block, j, size) for j in range(ncol)]
            # every column gives up width in proportion to its slack above its minimum, so
            # no one column is squeezed into a tall stack of short lines
            slack = [max(0.0, widths[j] - minimum[j]) for j in range(ncol)]
            cut = min(sum(widths) - TEXT_W_IN, sum(slack))
            if cut > 0:
                widths = [widths[j] - cut * slack[j] / sum(slack) for j in range(ncol)]
        return widths

    def _table_grid(self, block: Table) -> _TableGrid:
        """Measure a table: column widths, wrapped header and body cells, caption and notes."""
        size = TABLE_PT
        widths = self._column_widths(block, size)
        grid = _TableGrid(measure=self.measure, widths=widths, line_h=line_height_in(size),
                          xs=[MARGIN_X_IN + sum(widths[:j]) for j in range(block.n_columns + 1)])
        for row in block.header:
            j, cells = 0, []
            for cell in row:
                w = sum(widths[j:j + cell.span])
                cells.append((j, cell.span, grid.cell_lines(cell.text, w, "bold")))
                j += cell.span
            grid.header_rows.append((cells, max(len(c[2]) for c in cells) * grid.line_h + 2 * 0.03))
        for row in block.rows:
            lines = [grid.cell_lines(c, widths[j]) for j, c in enumerate(row)]
            grid.body_rows.append((row, lines, max(len(x) for x in lines) * grid.line_h + 2 * 0.025))
        grid.caption = f"Table {self.table_number}. {block.caption}"
        grid.caption_lines = self.paragraph_lines(grid.caption, CAPTION_PT + 0.5, TEXT_W_IN, "bold")
        grid.notes_lines = self.paragraph_lines(block.notes, CAPTION_PT - 0.5) if block.notes else []
        grid.notes_h = len(grid.notes_lines) * line_height_in(CAPTION_PT - 0.5) + 0.06
        return grid

    def _table_header(self, grid: _TableGrid, continued: bool) -> None:
        """Place the caption (or "continued") and the shaded header rows of a table."""
        flow, x0, total_w, xs = self.flow, grid.x0, grid.total_w, grid.xs
        first = grid.body_rows[0][2] if grid.body_rows else 0.0
        flow.ensure(len(grid.caption_lines) * line_height_in(CAPTION_PT + 0.5) + grid.header_h + first + 0.1)
        text = grid.caption_lines if not continued else [f"Table {self.table_number} (continued)"]
        self.put_lines(text, CAPTION_PT + 0.5, weight="bold")
        flow.y += 0.03
        flow.rect(x0, flow.y, total_w, grid.header_h, "#eef1f5")
        flow.line(x0, x0 + total_w, flow.y, 0.9, "#222222")
        for cells, h in grid.header_rows:
            for j, span, lines in cells:
                cx = (xs[j] + xs[j + span]) / 2.0
                for i, line in enumerate(lines):
                    flow.text(cx, flow.y + 0.03 + i * grid.line_h, line, TABLE_PT, weight="bold", ha="center")
                if span > 1:
                    flow.line(xs[j] + 0.04, xs[j + span] - 0.04, flow.y + h - 0.01, 0.4, "#666666")
            flow.y += h
        flow.line(x0, x0 + total_w, flow.y, 0.9, "#222222")

    def _table_row(self, grid: _TableGrid, row: tuple[str, ...], lines: list[list[str]], h: float) -> None:
        """Place one body row: numbers right-aligned, text left; a thin rule below."""
        y = self.flow.y + 0.025
        for j, cell_text in enumerate(row):
            numeric = classify_cell(cell_text) == "num"
            for i, line in enumerate(lines[j]):
                line_y = y + i * grid.line_h
                if numeric:
                    self.flow.text(grid.xs[j + 1] - CELL_PAD_IN, line_y, line, TABLE_PT, ha="right")
                else:
                    self.flow.text(grid.xs[j] + CELL_PAD_IN, line_y, line, TABLE_PT,
                                   family=cell_family(cell_text))
        self.flow.y += h
        self.flow.line(grid.x0, grid.x0 + grid.total_w, self.flow.y, 0.3)

    def _min_width(self, block: Table, column: int, size: float) -> float:
        """Narrowest a column may get: its longest header word, numbers unbroken, text words."""
        words = [w for row in block.header for cell in self._single_cells(row, column)
                 for w in cell.text.split()]
        need = max((self.measure.width(w, size, "bold") for w in words), default=0.0)
        for row in block.rows:
            text = row[column]
            if classify_cell(text) in ("num", "hash"):         # numbers and checksums never wrap
                need = max(need, self.measure.line_width(text, size, family=cell_family(text)))
            else:
                need = max(need, min(1.2, max(self.measure.width(w, size) for w in text.split(" "))))
        return need + 2 * CELL_PAD_IN

    @staticmethod
    def _single_cells(row, column: int) -> list:
        out, j = [], 0
        for cell in row:
            if j == column and cell.span == 1:
                out.append(cell)
            j += cell.span
        return out

    def figure(self, block: Figure) -> None:
        self.figure_number += 1
        w = min(block.size_in[0], TEXT_W_IN)
        h = block.size_in[1] * w / block.size_in[0]
        caption = f"Figure {self.figure_number}. {block.caption}"
        lines = self.paragraph_lines(caption, CAPTION_PT)
        self.flow.ensure(h + len(lines) * line_height_in(CAPTION_PT) + 0.1)
        x = MARGIN_X_IN + (TEXT_W_IN - w) / 2.0
        self.flow.figure(block, x, self.flow.y, w, h)
        self.flow.y += h + 0.04
        self.put_lines(lines, CAPTION_PT, color=MUTED)
        self.flow.y += 0.16

    def run(self) -> list[Page]:
        """Lay every section out; ``self.starts`` gets (heading, page index) per section."""
        self.starts: list[tuple[str, int]] = []
        toc_page: Page | None = None
        for index, section in enumerate(self.report.sections):
            heading = self.report.heading(section)
            if index == 0 and section.key == "certificate":
                self.title(heading)
            elif section.key == "certificate-continued" and toc_page is None:
                # page 2: the certificate's limits beyond page 1, before the contents (page 1 says
                # so; a certificate that already ran onto page 2 continues there)
                if len(self.flow.pages) == 1:
                    self.flow.new_page()
                else:
                    self.flow.y += 0.2
                self.title(heading)
            else:
                if toc_page is None:
                    # page 2: the contents, filled in below once every section has its page
                    self.flow.new_page()
                    toc_page = self.flow.pages[-1]
                    self.starts.append(("Contents", len(self.flow.pages) - 1))
                    self.flow.new_page()
                elif section.appendix and self.flow.y > MARGIN_TOP_IN + 1e-6:
                    self.flow.new_page()
                first = self.estimate(section.blocks[0]) if section.blocks else 0.3
                self.heading(heading, first)
            self.starts.append((heading, len(self.flow.pages) - 1))
            split = self.column_split([b for b in section.blocks if isinstance(b, Columns)])
            for block in section.blocks:
                if isinstance(block, Paragraph):
                    self.paragraph(block)
                elif isinstance(block, KeyValues):
                    self.keyvalues(block)
                elif isinstance(block, Columns):
                    self.columns(block, split)
                elif isinstance(block, Table):
                    self.table(block)
                elif isinstance(block, Figure):
                    self.figure(block)
        if toc_page is not None:
            self.contents(toc_page, [(text, page + 1) for text, page in self.starts])
        return self.flow.pages

