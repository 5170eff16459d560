"""Render a :class:`reports.Report` as a multi-page A4 PDF.

Each page is written in two layers joined into one: matplotlib draws the
figures (vector graphics, straight onto the page at their place) with the rules
and shading, and reportlab writes the page's own text (headings, paragraphs,
every table cell) as real PDF text in embedded TrueType subsets of the same
DejaVu fonts, so ``pdftotext`` and a reader's search find every number.  The
text layer is a form XObject drawn over the figure layer (pypdf joins them
without re-encoding either).  Text goes through reportlab because matplotlib's
PDF text path costs ~120 µs per character (shaping, glyph loading and
tracking per call: 6.5 s of the 13 s demo report), reportlab's ~1 µs.

A small flow layout places the blocks top to bottom, measures text with the
same font metrics the text layer draws with (reportlab's, no kerning, so right
and centred alignment are exact), wraps paragraphs and wide table cells, splits
long tables across pages (repeating the header) and keeps headings with what
follows.

Page 1 is the certificate, page 2 the table of contents (filled in once the
layout knows where each section starts); every page carries the certificate
number and "page x of y"; the sections become the PDF's bookmarks (outline,
written with pypdf).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from metro.core import atomic_path, software_version

from ._figures import RASTER_DPI, STYLE, Canvas, compact_svg, draw, svg_of
from ._format import iso_datetime
from ._model import DRAFT_MARK, Columns, Figure, KeyValues, Paragraph, Report, Table

PAGE_W_IN, PAGE_H_IN = 8.27, 11.69          # A4
MARGIN_X_IN, MARGIN_TOP_IN, MARGIN_BOTTOM_IN = 0.7, 0.75, 0.8
TEXT_W_IN = PAGE_W_IN - 2 * MARGIN_X_IN
ACCENT, MUTED, WARN, RULE = "#1f4e79", "#555555", "#8a4b00", "#b0b0b0"
DRAFT = "#b3261e"                           # the DRAFT mark of a certificate nobody reviewed
BODY_PT, TABLE_PT, CAPTION_PT = 9.0, 7.5, 8.0
CELL_PAD_IN = 0.06
KEEP_WHOLE_TABLE_IN = 4.5
MONO = "DejaVu Sans Mono"                   # checksums


def _family(cell: str) -> str | None:
    """Return the face a table cell is set in: checksums monospaced, everything else the body font."""
    from ._html import _classify

    return MONO if _classify(cell) == "hash" else None


class _Measure:
    """Text widths in inches, from the font metrics the text layer draws with."""

    def __init__(self) -> None:
        from reportlab.pdfbase.pdfmetrics import stringWidth

        self._string_width = stringWidth
        self._cache: dict[tuple, float] = {}

    def width(self, text: str, size: float, weight: str = "normal", family: str | None = None) -> float:
        """Width of ``text`` (body font unless ``family``; advances summed, the text layer does not kern)."""
        key = (text, size, weight, family)
        cached = self._cache.get(key)
        if cached is None:
            cached = self._string_width(text, _font_name(family, weight, "normal"), size) / 72.0
            self._cache[key] = cached
        return cached

    def line_width(self, text: str, size: float, weight: str = "normal", family: str | None = None) -> float:
        """Width of one line as the wrapper estimates it: words plus spaces (no kerning across)."""
        words = text.split(" ")
        return (sum(self.width(w, size, weight, family) for w in words)
                + (len(words) - 1) * self.width(" ", size, weight, family))

    def wrap(self, text: str, width_in: float, size: float, weight: str = "normal",
             family: str | None = None) -> list[str]:
        """Greedy word wrap; words longer than a line are broken, after a separator where one is near.

        A line's width is estimated as in :meth:`line_width` (cached per word, so
        wrapping stays linear in the text length).
        """
        width_in += 1e-6
        space = self.width(" ", size, weight, family)
        lines: list[str] = []
        for paragraph in text.split("\n"):
            current, current_w = "", 0.0
            for word in paragraph.split(" "):
                word_w = self.width(word, size, weight, family)
                if current and current_w + space + word_w <= width_in:
                    current, current_w = f"{current} {word}", current_w + space + word_w
                    continue
                if current:
                    lines.append(current)
                while word_w > width_in and len(word) > 1:
                    cut = len(word)
                    while cut > 1 and self.width(word[:cut], size, weight, family) > width_in:
                        cut -= 1
                    # a path or a name breaks after a separator when one is in the fitting part
                    for marks in ("/\\", "_-"):
                        seam = max(word.rfind(mark, 0, cut) for mark in marks)
                        if seam >= cut // 3:
                            cut = seam + 1
                            break
                    lines.append(word[:cut])
                    word = word[cut:]
                    word_w = self.width(word, size, weight, family)
                current, current_w = word, word_w
            lines.append(current)
        return lines


def _line_h(size: float) -> float:
    return size * 1.38 / 72.0


@dataclass
class _Page:
    ops: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


class _Flow:
    """Top-to-bottom placement of blocks on A4 pages (coordinates in inches from the top left)."""

    def __init__(self) -> None:
        self.pages: list[_Page] = [_Page()]
        self.y = MARGIN_TOP_IN

    @property
    def bottom(self) -> float:
        return PAGE_H_IN - MARGIN_BOTTOM_IN

    def room(self) -> float:
        return self.bottom - self.y

    def new_page(self) -> None:
        self.pages.append(_Page())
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


class _Layout:
    def __init__(self, report: Report) -> None:
        self.report = report
        self.measure = _Measure()
        self.flow = _Flow()
        self.figure_number = 0
        self.table_number = 0

    # -- primitives -----------------------------------------------------------------------
    def paragraph_lines(self, text: str, size: float, width: float = TEXT_W_IN,
                        weight: str = "normal") -> list[str]:
        return self.measure.wrap(text, width, size, weight)

    def put_lines(self, lines: list[str], size: float, x: float = MARGIN_X_IN, **kw: Any) -> None:
        flow = self.flow
        for line in lines:
            flow.ensure(_line_h(size))
            flow.text(x, flow.y, line, size, **kw)
            flow.y += _line_h(size)

    # -- blocks ---------------------------------------------------------------------------
    def title(self, text: str) -> None:
        flow = self.flow
        flow.text(MARGIN_X_IN, flow.y, text, 16, weight="bold", color=ACCENT)
        flow.y += _line_h(16) + 0.02
        flow.text(MARGIN_X_IN, flow.y, self.report.title, 9, color=MUTED)
        flow.y += _line_h(9) + 0.05
        flow.line(MARGIN_X_IN, PAGE_W_IN - MARGIN_X_IN, flow.y, 1.5, ACCENT)
        flow.y += 0.12

    def heading(self, text: str, next_height: float) -> None:
        flow = self.flow
        height = _line_h(13) + 0.25
        flow.ensure(height + min(next_height, 2.0))
        if flow.y > MARGIN_TOP_IN + 1e-6:
            flow.y += 0.12
        flow.text(MARGIN_X_IN, flow.y, text, 13, weight="bold", color=ACCENT)
        flow.y += _line_h(13)
        flow.line(MARGIN_X_IN, PAGE_W_IN - MARGIN_X_IN, flow.y, 0.6, RULE)
        flow.y += 0.1

    def subheading(self, block: Paragraph) -> None:
        lines = self.paragraph_lines(block.text, BODY_PT, weight="bold")
        self.flow.ensure(len(lines) * _line_h(BODY_PT) + 1.5)
        self.flow.y += 0.1
        self.put_lines(lines, BODY_PT, weight="bold", color=ACCENT)
        self.flow.y += 0.06

    def contents(self, page: _Page, starts: list[tuple[str, int]]) -> None:
        """Fill the reserved contents page: one line per section with its page number."""
        y = MARGIN_TOP_IN
        page.ops.append(("text", {"x": MARGIN_X_IN, "y": y, "s": "Contents", "size": 13, "weight": "bold",
                                  "color": ACCENT}))
        y += _line_h(13) + 0.15
        right = PAGE_W_IN - MARGIN_X_IN
        for text, number in starts:
            page.ops.append(("text", {"x": MARGIN_X_IN, "y": y, "s": text, "size": BODY_PT + 1}))
            page.ops.append(("text", {"x": right, "y": y, "s": str(number), "size": BODY_PT + 1,
                                      "ha": "right"}))
            page.ops.append(("line", {"x0": MARGIN_X_IN, "x1": right, "y": y + _line_h(BODY_PT + 1),
                                      "width": 0.3, "color": RULE}))
            y += _line_h(BODY_PT + 1) + 0.08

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
        height = len(lines) * _line_h(size)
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
            height = len(self.paragraph_lines(block.text, BODY_PT)) * _line_h(BODY_PT)
            return height if height <= 3.0 else 3 * _line_h(BODY_PT)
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
            out.append((label_lines, value_lines, lines * _line_h(size) + 0.025))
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
                self.flow.ensure(_line_h(size) * 3)
            self.flow.text(x0, self.flow.y, block.caption, size, weight="bold")
            self.flow.y += _line_h(size)
        for label_lines, value_lines, height in items:
            if breaks:
                self.flow.ensure(height)
            y0 = self.flow.y
            for i, line in enumerate(label_lines):
                self.flow.text(x0, y0 + i * _line_h(size), line, size, color=MUTED)
            for i, line in enumerate(value_lines):
                self.flow.text(x0 + label_w, y0 + i * _line_h(size), line, size)
            self.flow.y = y0 + height
            self.flow.line(x0, x0 + width, self.flow.y - 0.015, 0.3)
        self.flow.y += 0.1
        return self.flow.y

    def _column_height(self, kv: KeyValues, width: float) -> float:
        size = BODY_PT - 0.5
        return _line_h(size) * bool(kv.caption) + sum(h for *_, h in self._keyvalue_lines(kv, width)[1])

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
        from ._html import _classify

        self.table_number += 1
        size = TABLE_PT
        ncol = block.n_columns
        pad = CELL_PAD_IN
        natural = [0.0] * ncol
        for row in block.rows:
            for j, cell in enumerate(row):
                width = self.measure.line_width(cell, size, family=_family(cell))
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
        line_h = _line_h(size)

        def cell_lines(text: str, width: float, weight: str = "normal") -> list[str]:
            return self.measure.wrap(text, width - 2 * pad, size, weight, _family(text))

        header_rows = []
        for row in block.header:
            j, cells = 0, []
            for cell in row:
                w = sum(widths[j:j + cell.span])
                cells.append((j, cell.span, cell_lines(cell.text, w, "bold")))
                j += cell.span
            header_rows.append((cells, max(len(c[2]) for c in cells) * line_h + 2 * 0.03))
        body_rows = []
        for row in block.rows:
            lines = [cell_lines(c, widths[j]) for j, c in enumerate(row)]
            body_rows.append((row, lines, max(len(x) for x in lines) * line_h + 2 * 0.025))
        header_h = sum(h for _, h in header_rows)
        total_w = sum(widths)
        x0 = MARGIN_X_IN
        xs = [x0 + sum(widths[:j]) for j in range(ncol + 1)]
        caption = f"Table {self.table_number}. {block.caption}"
        caption_lines = self.paragraph_lines(caption, CAPTION_PT + 0.5, TEXT_W_IN, "bold")

        def start(continued: bool) -> None:
            flow = self.flow
            first = body_rows[0][2] if body_rows else 0.0
            flow.ensure(len(caption_lines) * _line_h(CAPTION_PT + 0.5) + header_h + first + 0.1)
            text = caption_lines if not continued else [f"Table {self.table_number} (continued)"]
            self.put_lines(text, CAPTION_PT + 0.5, weight="bold")
            flow.y += 0.03
            flow.rect(x0, flow.y, total_w, header_h, "#eef1f5")
            flow.line(x0, x0 + total_w, flow.y, 0.9, "#222222")
            for cells, h in header_rows:
                for j, span, lines in cells:
                    cx = (xs[j] + xs[j + span]) / 2.0
                    for i, line in enumerate(lines):
                        flow.text(cx, flow.y + 0.03 + i * line_h, line, size, weight="bold", ha="center")
                    if span > 1:
                        flow.line(xs[j] + 0.04, xs[j + span] - 0.04, flow.y + h - 0.01, 0.4, "#666666")
                flow.y += h
            flow.line(x0, x0 + total_w, flow.y, 0.9, "#222222")

        notes_lines = self.paragraph_lines(block.notes, CAPTION_PT - 0.5) if block.notes else []
        notes_h = len(notes_lines) * _line_h(CAPTION_PT - 0.5) + 0.06
        whole = (len(caption_lines) * _line_h(CAPTION_PT + 0.5) + header_h
                 + sum(h for _, _, h in body_rows) + notes_h + 0.2)
        if whole <= KEEP_WHOLE_TABLE_IN:
            self.flow.ensure(whole)        # a short table is never split across pages
        start(False)
        group = ""          # first-column value of the group a row belongs to (blank = as above)
        for index, (row, lines, h) in enumerate(body_rows):
            last = index == len(body_rows) - 1
            need = h + (notes_h if last else 0.0)
            if index == len(body_rows) - 2 and index > 1:
                need += body_rows[-1][2] + notes_h      # the last row never goes alone onto a page
            if need > self.flow.room() and index > 0:
                self.flow.line(x0, x0 + total_w, self.flow.y, 0.9, "#222222")
                self.flow.new_page()
                start(True)
                if row[0] == "" and group:
                    # a group continued on a new page gets its label again
                    row = (group, *row[1:])
                    lines = [cell_lines(group, widths[0]), *lines[1:]]
                    h = max(h, len(lines[0]) * line_h + 2 * 0.025)
            if row[0]:
                group = row[0]
            y = self.flow.y + 0.025
            for j, cell_text in enumerate(row):
                numeric = _classify(cell_text) == "num"
                for i, line in enumerate(lines[j]):
                    if numeric:
                        self.flow.text(xs[j + 1] - pad, y + i * line_h, line, size, ha="right")
                    else:
                        self.flow.text(xs[j] + pad, y + i * line_h, line, size, family=_family(cell_text))
            self.flow.y += h
            self.flow.line(x0, x0 + total_w, self.flow.y, 0.3)
        self.flow.line(x0, x0 + total_w, self.flow.y, 0.9, "#222222")
        self.flow.y += 0.06
        if notes_lines:
            self.put_lines(notes_lines, CAPTION_PT - 0.5, color=MUTED)
        self.flow.y += 0.14

    def _min_width(self, block: Table, column: int, size: float) -> float:
        """Narrowest a column may get: its longest header word, numbers unbroken, text words."""
        from ._html import _classify

        words = [w for row in block.header for cell in self._single_cells(row, column)
                 for w in cell.text.split()]
        need = max((self.measure.width(w, size, "bold") for w in words), default=0.0)
        for row in block.rows:
            text = row[column]
            if _classify(text) in ("num", "hash"):         # numbers and checksums never wrap
                need = max(need, self.measure.line_width(text, size, family=_family(text)))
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
        self.flow.ensure(h + len(lines) * _line_h(CAPTION_PT) + 0.1)
        x = MARGIN_X_IN + (TEXT_W_IN - w) / 2.0
        self.flow.figure(block, x, self.flow.y, w, h)
        self.flow.y += h + 0.04
        self.put_lines(lines, CAPTION_PT, color=MUTED)
        self.flow.y += 0.16

    def run(self) -> list[_Page]:
        """Lay every section out; ``self.starts`` gets (heading, page index) per section."""
        self.starts: list[tuple[str, int]] = []
        toc_page: _Page | None = None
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


_FONT_FILES: dict[tuple[str, bool, bool], str] = {
    ("DejaVu Sans", False, False): "DejaVuSans.ttf",
    ("DejaVu Sans", True, False): "DejaVuSans-Bold.ttf",
    ("DejaVu Sans", False, True): "DejaVuSans-Oblique.ttf",
    ("DejaVu Sans", True, True): "DejaVuSans-BoldOblique.ttf",
    ("DejaVu Sans Mono", False, False): "DejaVuSansMono.ttf",
    ("DejaVu Sans Mono", True, False): "DejaVuSansMono-Bold.ttf",
    ("DejaVu Sans Mono", False, True): "DejaVuSansMono-Oblique.ttf",
    ("DejaVu Sans Mono", True, True): "DejaVuSansMono-BoldOblique.ttf",
}
_REGISTERED: set[str] = set()


def _font_name(family: str | None, weight: str, style: str) -> str:
    """Return the reportlab name of a page-text font (registered on first use).

    The faces are the DejaVu TrueType files shipped with matplotlib: the figures'
    font, so page text and figure labels match.
    """
    key = (family or STYLE["font.family"], weight == "bold", style in ("italic", "oblique"))
    file_name = _FONT_FILES[key]
    name = file_name.removesuffix(".ttf")
    if name not in _REGISTERED:
        import matplotlib
        from reportlab.pdfbase import pdfmetrics
        from reportlab.pdfbase.ttfonts import TTFont

        path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / file_name
        pdfmetrics.registerFont(TTFont(name, str(path)))
        _REGISTERED.add(name)
    return name


def _ascent_em(font_name: str) -> float:
    """Font ascender in em: the baseline of one line of top-aligned text lies this far below its top."""
    from reportlab.pdfbase import pdfmetrics

    return pdfmetrics.getFont(font_name).face.ascent / 1000.0


class _PageText:
    """Every line of a page's own text (not the figures'), for the text layer.

    Each string is placed as top-aligned text: its baseline one font ascender
    below the top, right and centred alignment from the same widths the layout
    measured.
    """

    def __init__(self, measure: _Measure) -> None:
        self.measure = measure
        self.items: list[tuple[float, float, str, str, float, str]] = []

    def add(self, op: dict[str, Any]) -> None:
        weight, size = op.get("weight", "normal"), op["size"]
        font = _font_name(op.get("family"), weight, op.get("style", "normal"))
        x_in = op["x"]
        ha = op.get("ha", "left")
        if ha != "left":
            width = self.measure.width(op["s"], size, weight, op.get("family"))
            x_in -= width if ha == "right" else width / 2.0
        baseline_in = op["y"] + _ascent_em(font) * size / 72.0
        self.items.append((x_in, baseline_in, op["s"], font, size, op.get("color") or "#1a1a1a"))


def _write_text_layer(pages: list[list[tuple[float, float, str, str, float, str]]], path: str) -> None:
    """Write the text of ``pages`` (one list of placed strings per page) as a PDF of A4 pages."""
    from reportlab.pdfgen.canvas import Canvas as TextCanvas

    body = _font_name(None, "normal", "normal")          # not reportlab's default, Helvetica (not embedded)
    canvas = TextCanvas(path, pagesize=(PAGE_W_IN * 72.0, PAGE_H_IN * 72.0), pageCompression=1,
                        invariant=1, initialFontName=body, initialFontSize=BODY_PT)
    for items in pages:
        current: tuple[str, float] | None = None
        color = None
        for x_in, baseline_in, text, font, size, fill in items:
            if (font, size) != current:
                canvas.setFont(font, size)
                current = (font, size)
            if fill != color:
                canvas.setFillColor(fill)
                color = fill
            canvas.drawString(x_in * 72.0, (PAGE_H_IN - baseline_in) * 72.0, text)
        canvas.showPage()
    canvas.save()


def _text_layer_path(part: str | Path) -> Path:
    return Path(str(part) + ".text.pdf")


def _overlay_text(writer, page, text_page, name: str) -> None:
    """Draw ``text_page`` over ``page`` (a page of ``writer``) as the form XObject ``name``.

    The figure layer's content is kept as it is (wrapped in q/Q so the text starts
    from the default graphics state); nothing is parsed or re-encoded.
    """
    from pypdf.generic import (
        ArrayObject,
        DecodedStreamObject,
        NameObject,
        RectangleObject,
    )

    def stream(data: bytes):
        obj = DecodedStreamObject()
        obj.set_data(data)
        return obj

    contents = text_page["/Contents"].get_object()
    parts = contents if isinstance(contents, ArrayObject) else [contents]
    form = stream(b"\n".join(part.get_object().get_data() for part in parts))
    form.update({
        NameObject("/Type"): NameObject("/XObject"),
        NameObject("/Subtype"): NameObject("/Form"),
        NameObject("/BBox"): RectangleObject(text_page.mediabox),
        NameObject("/Resources"): text_page["/Resources"].get_object().clone(writer),
    })
    form_ref = writer._add_object(form.flate_encode())
    resources = page["/Resources"].get_object()
    xobjects = resources.get("/XObject")
    if xobjects is None:
        from pypdf.generic import DictionaryObject

        xobjects = DictionaryObject()
        resources[NameObject("/XObject")] = xobjects
    xobjects.get_object()[NameObject(name)] = form_ref
    figure_layer = page["/Contents"].get_object()
    figure_parts = (list(figure_layer) if isinstance(figure_layer, ArrayObject)
                    else [page.raw_get("/Contents")])
    page[NameObject("/Contents")] = ArrayObject([
        writer._add_object(stream(b"q\n")),
        *figure_parts,
        writer._add_object(stream(f"\nQ q {name} Do Q\n".encode("ascii"))),
    ])


def _draw_page(fig, page: _Page, number: int, total: int, report: Report,
               layouts: dict[str, dict[str, float]], measure: _Measure) -> tuple[list, _PageText]:
    """Draw a page's figures, rules and shading on ``fig``; return them and the page's text."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    def fx(x: float) -> float:
        return x / PAGE_W_IN

    def fy(y: float) -> float:
        return 1.0 - y / PAGE_H_IN

    page_text = _PageText(measure)
    drawn: list[tuple[Figure, dict[str, Any], list, bool]] = []
    for kind, op in page.ops:
        if kind == "text":
            page_text.add(op)
        elif kind == "line":
            fig.add_artist(Line2D([fx(op["x0"]), fx(op["x1"])], [fy(op["y"])] * 2,
                                  linewidth=op["width"], color=op["color"], transform=fig.transFigure))
        elif kind == "rect":
            fig.add_artist(Rectangle((fx(op["x"]), fy(op["y"] + op["h"])), op["w"] / PAGE_W_IN,
                                     op["h"] / PAGE_H_IN, facecolor=op["color"], edgecolor="none",
                                     transform=fig.transFigure, zorder=-1))
        else:
            rect = (fx(op["x"]), fy(op["y"] + op["h"]), fx(op["x"] + op["w"]), fy(op["y"]))
            spec = op["spec"]
            same_size = abs(op["w"] - spec.size_in[0]) < 1e-6
            before = {id(a) for a in fig.get_children()}
            draw(spec, Canvas(fig, rect, layouts.get(spec.key) if same_size else None))
            artists = [a for a in fig.get_children() if id(a) not in before]
            drawn.append((spec, op, artists, same_size))
    footer_y = PAGE_H_IN - MARGIN_BOTTOM_IN + 0.35
    fig.add_artist(Line2D([fx(MARGIN_X_IN), fx(PAGE_W_IN - MARGIN_X_IN)], [fy(footer_y - 0.08)] * 2,
                          linewidth=0.4, color=RULE, transform=fig.transFigure))
    issued = f" · issued {iso_datetime(report.created_utc)}" if report.created_utc else ""
    page_text.add({"x": MARGIN_X_IN, "y": footer_y,
                   "s": f"{report.title}{issued} by metro {software_version()}",
                   "size": 7, "color": MUTED})
    header_y = MARGIN_TOP_IN - 0.35
    if number > 1:
        page_text.add({"x": PAGE_W_IN - MARGIN_X_IN, "y": header_y,
                       "s": f"Certificate {report.certificate_number or 'number not stated'}", "size": 7,
                       "color": MUTED, "ha": "right"})
    if report.draft:
        page_text.add({"x": MARGIN_X_IN, "y": header_y - 0.06, "s": DRAFT_MARK, "size": 10,
                       "weight": "bold", "color": DRAFT})
        _draw_watermark(fig)
    if number > 1 or report.draft:
        fig.add_artist(Line2D([fx(MARGIN_X_IN), fx(PAGE_W_IN - MARGIN_X_IN)], [fy(header_y + 0.16)] * 2,
                              linewidth=0.4, color=RULE, transform=fig.transFigure))
    page_text.add({"x": PAGE_W_IN - MARGIN_X_IN, "y": footer_y, "s": f"page {number} of {total}",
                   "size": 7, "color": MUTED, "ha": "right"})
    return drawn, page_text


def _draw_watermark(fig) -> None:
    """Draw a large pale "DRAFT" across the page as outlines (the text layer keeps only the page text)."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.patches import PathPatch
    from matplotlib.textpath import TextPath
    from matplotlib.transforms import Affine2D

    face = FontProperties(family=STYLE["font.family"], weight="bold")
    path = TextPath((0, 0), "DRAFT", size=1.0, prop=face)
    box = path.get_extents()
    width_in = 6.5                                   # along the diagonal
    scale = width_in / box.width
    to_page = (Affine2D().translate(-box.x0 - box.width / 2, -box.y0 - box.height / 2).scale(scale)
               .rotate_deg(55).scale(1.0 / PAGE_W_IN, 1.0 / PAGE_H_IN).translate(0.5, 0.5))
    fig.add_artist(PathPatch(to_page.transform_path(path), facecolor=DRAFT, edgecolor="none", alpha=0.07,
                             transform=fig.transFigure, zorder=-2))


def _svg_of_slot(fig, op: dict[str, Any], artists: list) -> str:
    """SVG of one report figure drawn on a page: its slot, with the rest of the page hidden."""
    import io

    from matplotlib.transforms import Bbox

    mine = {id(a) for a in artists} | {id(fig.patch)}
    hidden = [a for a in fig.get_children() if id(a) not in mine and a.get_visible()]
    for artist in hidden:
        artist.set_visible(False)
    try:
        x0, y_top = op["x"], PAGE_H_IN - op["y"]
        slot = Bbox.from_extents(x0, y_top - op["h"], x0 + op["w"], y_top)       # inches from bottom left
        buffer = io.StringIO()
        fig.savefig(buffer, format="svg", metadata={"Date": None}, dpi=RASTER_DPI, bbox_inches=slot)
    finally:
        for artist in hidden:
            artist.set_visible(True)
    text = buffer.getvalue()
    return compact_svg(text[text.index("<svg"):])


def _page_cost(page: _Page) -> float:
    """Relative drawing time of a page: its text ~0.3, each figure ~1.5 (measured on the demo report)."""
    return 0.3 + 1.5 * sum(1 for kind, _ in page.ops if kind == "figure")


def _split_at(pages: list[_Page]) -> int:
    """Index of the first page the second process draws.

    This process takes somewhat less than half the drawing: it also reads the
    campaign, lays the pages out, receives the SVGs and joins the parts (the
    share measured on the demo report).
    """
    costs = [_page_cost(p) for p in pages]
    target, done = 0.44 * sum(costs), 0.0
    for index, cost in enumerate(costs):
        done += cost
        if done >= target:
            return min(index + 1, len(pages) - 1)
    return len(pages) - 1


def _render_pages(report: Report, pages: list[_Page], first: int, total: int,
                  layouts: dict[str, dict[str, float]], path: str, svgs: dict[str, str] | None,
                  progress: Callable[[int, int], None] | None = None) -> dict[str, str] | None:
    """Draw ``pages`` (numbered from ``first`` of ``total``) into the PDF file ``path``.

    The one page renderer, run for all pages in one process or for a contiguous
    share of them in each of two.  The figure layer goes to ``path``, the text
    layer beside it (``path`` + ``.text.pdf``), joined by :func:`_add_outline`.
    Returns ``svgs`` filled with the SVG of every figure drawn.
    """
    import matplotlib as mpl
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure as MplFigure

    measure = _Measure()
    metadata = {"Title": report.title, "Creator": f"metro {software_version()}",
                "Subject": report.subtitle}
    texts = []
    with mpl.rc_context(STYLE), PdfPages(path, metadata=metadata) as pdf:
        for number, page in enumerate(pages, start=first):
            fig = MplFigure(figsize=(PAGE_W_IN, PAGE_H_IN))
            drawn, page_text = _draw_page(fig, page, number, total, report, layouts, measure)
            texts.append(page_text.items)
            if svgs is not None:
                for spec, op, artists, same_size in drawn:
                    # a figure scaled down to the text width is drawn again at its own size
                    svgs[spec.key] = _svg_of_slot(fig, op, artists) if same_size else svg_of(spec)
            pdf.savefig(fig, dpi=RASTER_DPI)
            if progress is not None:
                progress(number, total)
    _write_text_layer(texts, str(_text_layer_path(path)))
    return svgs


def _two_processes() -> bool:
    """Whether a second process would get a CPU of its own to draw the later pages.

    Two CPUs, one of them idle by the 1-minute load average (on a 2-CPU machine
    loaded by other work the second process made the report slower: it pays its
    start-up and the fonts are subset twice), and not inside a daemonic worker (a
    process pool's), which may not start children.
    """
    import multiprocessing

    cpus = os.cpu_count() or 1
    if cpus < 2 or multiprocessing.current_process().daemon:
        return False
    try:
        return os.getloadavg()[0] <= cpus - 1
    except OSError:
        return True


def render_pdf(report: Report, path: str | Path,
               layouts: dict[str, dict[str, float]] | None = None,
               svgs: dict[str, str] | None = None,
               progress: Callable[[int, int], None] | None = None,
               parallel: bool | None = None) -> Path:
    """Write the report as an A4 PDF, atomically.

    The pages are laid out once; with two CPUs the second process draws the later
    pages while this one draws the first ones, and the parts are joined in order
    (the same page renderer either way).

    Parameters
    ----------
    report : Report
    path : str or Path
    layouts : dict, optional
        Figure layouts measured by :func:`render_html` (same figure sizes), which
        spare the PDF its own layout pass.
    svgs : dict, optional
        Filled with every figure's SVG (``Figure.key`` -> ``<svg>`` text) cut from
        the page it is drawn on, for :func:`render_html`: each figure is built
        once for both files.
    progress : callable, optional
        Called as ``progress(pages_done, pages)`` as pages are drawn.
    parallel : bool, optional
        Draw the later pages in a second process (default: when a second CPU is
        idle).

    Returns
    -------
    Path
    """
    import contextlib
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    import matplotlib as mpl

    if parallel is None:
        parallel = _two_processes()
    with contextlib.ExitStack() as stack:
        pool = None
        if parallel:
            # spawn: a forked child of a process that loaded torch's thread pools can hang;
            # the child imports matplotlib and reportlab while this process lays the pages out
            spawn = multiprocessing.get_context("spawn")
            pool = stack.enter_context(ProcessPoolExecutor(1, mp_context=spawn))
            pool.submit(_warm_up)
        with mpl.rc_context(STYLE):
            layout = _Layout(report)
            pages = layout.run()
        total = len(pages)
        tmp = stack.enter_context(atomic_path(path))
        stack.enter_context(_removed_after(_text_layer_path(tmp)))
        if pool is None or total < 4:
            _render_pages(report, pages, 1, total, layouts or {}, str(tmp), svgs, progress)
            _add_outline(tmp, [tmp], layout.starts)
            return Path(path)
        split = _split_at(pages)
        tail = stack.enter_context(_removed_after(Path(str(tmp) + ".tail.pdf")))
        stack.enter_context(_removed_after(_text_layer_path(tail)))
        # on an error here the second process may still be writing its part: wait for it
        # before the parts are removed (the stack unwinds in reverse order)
        stack.callback(pool.shutdown, wait=True, cancel_futures=True)
        pending = pool.submit(_render_pages, report, pages[split:], split + 1, total, layouts or {},
                              str(tail), {} if svgs is not None else None)
        _render_pages(report, pages[:split], 1, total, layouts or {}, str(tmp), svgs, progress)
        tail_svgs = pending.result()
        if svgs is not None and tail_svgs:
            svgs.update(tail_svgs)
        _add_outline(tmp, [tmp, tail], layout.starts)
        if progress is not None:
            progress(total, total)
    return Path(path)


def _warm_up() -> None:
    """Import what drawing a page needs (run in the second process ahead of its pages)."""
    import matplotlib.backends.backend_pdf  # noqa: F401
    import matplotlib.backends.backend_svg  # noqa: F401
    import reportlab.pdfgen.canvas  # noqa: F401


@contextmanager
def _removed_after(path: Path):
    """Yield ``path`` and remove the file there afterwards (a temporary part or layer of the PDF)."""
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


def _add_outline(path: Path, parts: list[Path], starts: list[tuple[str, int]]) -> None:
    """Join ``parts`` (figure layers, in order) and their text layers into ``path``, with bookmarks.

    One bookmark per section (heading, 0-based page); the file opens with them.
    """
    import pypdf

    writer = pypdf.PdfWriter(clone_from=str(parts[0]))
    for part in parts[1:]:
        writer.append(str(part))
    text_pages = [page for part in parts for page in pypdf.PdfReader(_text_layer_path(part)).pages]
    # strict: a figure page without its text page (or the reverse) is an error, never a shift
    for number, (page, text_page) in enumerate(zip(writer.pages, text_pages, strict=True), start=1):
        _overlay_text(writer, page, text_page, f"/MetroText{number}")
    for text, page in starts:
        writer.add_outline_item(title=text, page_number=page)
    writer.page_mode = "/UseOutlines"
    with open(path, "wb") as handle:
        writer.write(handle)
