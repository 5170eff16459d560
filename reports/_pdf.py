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

import contextlib
import io
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from metro.core import atomic_path, software_version

from ._figures import RASTER_DPI, STYLE, Canvas, compact_svg, draw, svg_of
from ._format import iso_datetime
from ._model import DRAFT_MARK, Figure, Report
from ._pdf_layout import Layout, Page
from ._pdf_style import DRAFT, MARGIN_BOTTOM_IN, MARGIN_TOP_IN, MARGIN_X_IN, MUTED, PAGE_H_IN, PAGE_W_IN, RULE
from ._pdf_text import Measure, PageText, overlay_text, text_layer_path, write_text_layer


def _draw_page(fig, page: Page, number: int, total: int, report: Report,
               layouts: dict[str, dict[str, float]], measure: Measure) -> tuple[list, PageText]:
    """Draw a page's figures, rules and shading on ``fig``; return them and the page's text."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    def fx(x: float) -> float:
        return x / PAGE_W_IN

    def fy(y: float) -> float:
        return 1.0 - y / PAGE_H_IN

    page_text = PageText(measure)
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


def _page_cost(page: Page) -> float:
    """Relative drawing time of a page: its text ~0.3, each figure ~1.5 (measured on the demo report)."""
    return 0.3 + 1.5 * sum(1 for kind, _ in page.ops if kind == "figure")


def _split_at(pages: list[Page]) -> int:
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


def _render_pages(report: Report, pages: list[Page], first: int, total: int,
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

    measure = Measure()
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
    write_text_layer(texts, str(text_layer_path(path)))
    return svgs


def _two_processes() -> bool:
    """Whether a second process would get a CPU of its own to draw the later pages.

    Two CPUs, one of them idle by the 1-minute load average (on a 2-CPU machine
    loaded by other work the second process made the report slower: it pays its
    start-up and the fonts are subset twice), and not inside a daemonic worker (a
    process pool's), which may not start children.
    """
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
            layout = Layout(report)
            pages = layout.run()
        total = len(pages)
        tmp = stack.enter_context(atomic_path(path))
        stack.enter_context(_removed_after(text_layer_path(tmp)))
        if pool is None or total < 4:
            _render_pages(report, pages, 1, total, layouts or {}, str(tmp), svgs, progress)
            _add_outline(tmp, [tmp], layout.starts)
            return Path(path)
        split = _split_at(pages)
        tail = stack.enter_context(_removed_after(Path(str(tmp) + ".tail.pdf")))
        stack.enter_context(_removed_after(text_layer_path(tail)))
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
    text_pages = [page for part in parts for page in pypdf.PdfReader(text_layer_path(part)).pages]
    # strict: a figure page without its text page (or the reverse) is an error, never a shift
    for number, (page, text_page) in enumerate(zip(writer.pages, text_pages, strict=True), start=1):
        overlay_text(writer, page, text_page, f"/MetroText{number}")
    for text, page in starts:
        writer.add_outline_item(title=text, page_number=page)
    writer.page_mode = "/UseOutlines"
    with open(path, "wb") as handle:
        writer.write(handle)
