"""The one function that turns a reported number into text.

Every number a report shows (HTML tables, PDF tables, summary lines) goes through
:func:`format_value`, so the two renderings print identical strings; a measured value
with its expanded uncertainty goes through :func:`format_measurement` (GUM 7.2.6).
"""

from __future__ import annotations

import math
import re
from decimal import ROUND_HALF_UP, Decimal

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


def _decimals_of_u(expanded_u: float) -> int:
    """Decimal places that leave U with two significant digits (negative: tens, hundreds...)."""
    return 1 - math.floor(math.log10(abs(expanded_u)))


def _rounded(number: float, decimals: int) -> str:
    """Round ``number`` half up to ``decimals`` places (negative: to tens...); never "-0"."""
    quantum = Decimal(1).scaleb(-decimals)
    text = format(Decimal(repr(float(number))).quantize(quantum, rounding=ROUND_HALF_UP), "f")
    if decimals < 0:
        text = format(Decimal(text).to_integral_value(), "f")
    if float(text) == 0.0:
        text = text.lstrip("-")
    return text


def format_measurement(value: float | None, expanded_u: float | None, unit: str = "1") -> tuple[str, str]:
    """Format a measured value and its expanded uncertainty U after GUM (JCGM 100:2008) 7.2.6.

    U is given with at most two significant digits and the value to the same
    decimal place, both rounded half up (U = 0.0951 -> ``0.095``, 0.0996 ->
    ``0.10``).  The one rounding of value ± U for every rendering (PDF, HTML,
    DCC): a report never prints more digits than its uncertainty supports.

    Parameters
    ----------
    value : float or None
        The measured value.
    expanded_u : float or None
        Its expanded uncertainty U, same unit.  Without a finite, positive U the
        value is printed by :func:`format_value` and U as ``"n/a"``.
    unit : str
        Unit, for the fallback of :func:`format_value`.

    Returns
    -------
    tuple of str
        (value, U), without units; ``"n/a"`` for what is unknown.

    Examples
    --------
    >>> format_measurement(1.97443, 0.09613, "mm")
    ('1.974', '0.096')
    >>> format_measurement(1.97443, 0.0996, "mm")
    ('1.97', '0.10')
    >>> format_measurement(1234.5, 153.0, "mm")
    ('1230', '150')
    """
    u = float("nan") if expanded_u is None else float(expanded_u)
    known = value is not None and math.isfinite(float(value))
    if not (math.isfinite(u) and u > 0.0):
        return (format_value(value, unit) if known else "n/a"), "n/a"
    decimals = _decimals_of_u(u)
    u_text = _rounded(u, decimals)
    if _decimals_of_u(float(u_text)) != decimals:      # 0.0996 -> 0.100: two digits are 0.10
        decimals = _decimals_of_u(float(u_text))
        u_text = _rounded(u, decimals)
    return (_rounded(float(value), decimals) if known else "n/a"), u_text
