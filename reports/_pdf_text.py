"""The PDF's page text: font metrics, the DejaVu faces, and the reportlab text layer.

The layout measures text with the metrics of the fonts the text layer draws with
(reportlab's, no kerning), so right and centred alignment are exact. The text layer is a
PDF of its own, drawn over the figure layer as a form XObject (:func:`overlay_text`).
reportlab, pypdf and matplotlib's font files are imported where they are used: importing
:mod:`metro.reports` costs none of them (docs/architecture.md, "Start-up").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ._figures import STYLE
from ._pdf_style import BODY_PT, PAGE_H_IN, PAGE_W_IN


class Measure:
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
            cached = self._string_width(text, font_name(family, weight, "normal"), size) / 72.0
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


def font_name(family: str | None, weight: str, style: str) -> str:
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


class PageText:
    """Every line of a page's own text (not the figures'), for the text layer.

    Each string is placed as top-aligned text: its baseline one font ascender
    below the top, right and centred alignment from the same widths the layout
    measured.
    """

    def __init__(self, measure: Measure) -> None:
        self.measure = measure
        self.items: list[tuple[float, float, str, str, float, str]] = []

    def add(self, op: dict[str, Any]) -> None:
        weight, size = op.get("weight", "normal"), op["size"]
        font = font_name(op.get("family"), weight, op.get("style", "normal"))
        x_in = op["x"]
        ha = op.get("ha", "left")
        if ha != "left":
            width = self.measure.width(op["s"], size, weight, op.get("family"))
            x_in -= width if ha == "right" else width / 2.0
        baseline_in = op["y"] + _ascent_em(font) * size / 72.0
        self.items.append((x_in, baseline_in, op["s"], font, size, op.get("color") or "#1a1a1a"))


def write_text_layer(pages: list[list[tuple[float, float, str, str, float, str]]], path: str) -> None:
    """Write the text of ``pages`` (one list of placed strings per page) as a PDF of A4 pages."""
    from reportlab.pdfgen.canvas import Canvas as TextCanvas

    body = font_name(None, "normal", "normal")          # not reportlab's default, Helvetica (not embedded)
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


def text_layer_path(part: str | Path) -> Path:
    return Path(str(part) + ".text.pdf")


def overlay_text(writer, page, text_page, name: str) -> None:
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
