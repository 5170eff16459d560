"""The one function that turns a reported number into text.

Every number a report shows (HTML tables, PDF tables, summary lines) goes through
:func:`format_value`, so the two renderings print identical strings.
"""

from __future__ import annotations

import math

# decimals per unit: 10 nm and 1e-5 deg, as `metro evaluate` prints its scores, so that a
# report's numbers equal the ones printed there.
_DECIMALS: dict[str, int] = {
    "mm": 5,
    "µm": 2,
    "deg": 5,
    "s": 3,
    "Hz": 3,
    "%": 1,
    "mm/s": 3,
    "1": 4,
}


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _significant(number: float, digits: int = 3) -> str:
    """``digits`` significant digits; ``6.45 × 10³`` from 1000 up and below 0.001."""
    if number == 0.0:
        return "0"
    exponent = math.floor(math.log10(abs(number)))
    mantissa = round(number / 10.0 ** exponent, digits - 1)
    if abs(mantissa) >= 10.0:  # rounding carried into the next power of ten
        mantissa, exponent = mantissa / 10.0, exponent + 1
    if 0 > exponent >= -3 or 0 <= exponent < 3:
        return f"{number:.{max(digits - 1 - exponent, 0)}f}"
    return f"{mantissa:.{digits - 1}f} × 10{str(exponent).translate(_SUPERSCRIPT)}"


def iso_datetime(text: str) -> str:
    """Return a UTC time stamp as ISO 8601 to the minute, ``2026-12-16T23:54Z``.

    Accepts ``2026-12-16 23:54 UTC``, ``2026-12-16T23:54:37Z`` and the like; text that
    is no time stamp (``not stated``) is returned unchanged.

    Examples
    --------
    >>> iso_datetime("2026-12-16 23:54 UTC"), iso_datetime("2026-12-16T23:23:37Z")
    ('2026-12-16T23:54Z', '2026-12-16T23:23Z')
    """
    import re

    match = re.fullmatch(r"\s*(\d{4}-\d{2}-\d{2})[T ](\d{2}:\d{2})(:\d{2}(\.\d+)?)?\s*(Z|UTC|\+00:?00)?\s*",
                         str(text))
    return f"{match.group(1)}T{match.group(2)}Z" if match else str(text)


def units_text(text: str) -> str:
    """Return free text (an instrument's name, an accuracy statement) with µm spelt one way.

    Examples
    --------
    >>> units_text("MoveInspect XR (5 um + 10 um/m)")
    'MoveInspect XR (5 µm + 10 µm/m)'
    """
    import re

    return re.sub(r"(?<![A-Za-z])um(?=/|\b)", "µm", str(text))


def format_value(value: float | int | None, unit: str = "1") -> str:
    """Format one reported number for display, without its unit.

    Parameters
    ----------
    value : float, int or None
        The number. ``None`` and NaN print as ``"n/a"``.
    unit : str
        ``"mm"`` (5 decimals), ``"deg"`` (5), ``"s"`` (3), ``"Hz"`` (3), ``"%"`` (1),
        ``"µm"`` (2), ``"count"`` (integer), ``"1"`` (4 decimals), ``"significant"`` (3
        significant digits, ``6.45 × 10³`` from 1000 up: condition numbers, ratios) and
        anything else (4 decimals).

    Returns
    -------
    str

    Examples
    --------
    >>> format_value(0.688712, "mm")
    '0.68871'
    >>> format_value(float("nan"), "deg")
    'n/a'
    >>> format_value(30, "count")
    '30'
    >>> format_value(6451.1843, "significant"), format_value(57.5, "significant")
    ('6.45 × 10³', '57.5')
    """
    if value is None:
        return "n/a"
    if unit == "count":
        return str(int(value))
    number = float(value)
    if not math.isfinite(number):
        return "n/a"
    if unit == "significant":
        return _significant(number)
    text = f"{number:.{_DECIMALS.get(unit, 4)}f}"
    # "-0.0000" reads as a sign error in a signed-off table.
    if float(text) == 0.0:
        text = text.lstrip("-")
    return text
