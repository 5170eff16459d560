"""The PDF page's geometry, colours and type sizes (inches and points), shared by layout and drawing."""

PAGE_W_IN, PAGE_H_IN = 8.27, 11.69          # A4
MARGIN_X_IN, MARGIN_TOP_IN, MARGIN_BOTTOM_IN = 0.7, 0.75, 0.8
TEXT_W_IN = PAGE_W_IN - 2 * MARGIN_X_IN
ACCENT, MUTED, WARN, RULE = "#1f4e79", "#555555", "#8a4b00", "#b0b0b0"
DRAFT = "#b3261e"                           # the DRAFT mark of a certificate nobody reviewed
BODY_PT, TABLE_PT, CAPTION_PT = 9.0, 7.5, 8.0
CELL_PAD_IN = 0.06
KEEP_WHOLE_TABLE_IN = 4.5
MONO = "DejaVu Sans Mono"                   # checksums


def line_height_in(size: float) -> float:
    """Height of one line of ``size``-point text, inches."""
    return size * 1.38 / 72.0
