"""Specification limits and the conformity decision (ISO 14253-1, ILAC-G8:2019).

A specification is a set of upper limits on ISO 9283 characteristics, named after
the characteristic with its unit (``AP_p_mm = 0.10``, ``RT_p_mm = 0.05``,
``AP_a_deg = 0.01``, ``max_error_z_mm = 0.2``; any subset).  It is read from the
``[specification]`` table of a robot TOML, from a TOML file of its own (the table
or the keys at top level), or from the campaign metadata (``metro annotate``).

The decision compares the measured value y, its expanded uncertainty U (k = 2)
and the limit T:

- ``guarded`` (ISO 14253-1 default, ILAC-G8 guard band w = U): pass when
  y + U <= T, fail when y - U > T, otherwise "not proven";
- ``simple`` (ILAC-G8 simple acceptance, shared risk): pass when y <= T, else
  fail; used only when chosen, and then stated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomllib

from ._exceptions import ReportError

PASS, FAIL, NOT_PROVEN = "pass", "fail", "not proven"
RULES: dict[str, str] = {
    "guarded": ("guarded acceptance after ISO 14253-1 and ILAC-G8:2019 (guard band w = U): "
                "pass when value + U ≤ limit, fail when value − U > limit, otherwise not proven"),
    "simple": ("simple acceptance after ILAC-G8:2019 (shared risk, chosen by the customer): "
               "pass when value ≤ limit, otherwise fail; U is reported but not used in the decision"),
}


@dataclass(frozen=True)
class CharacteristicInfo:
    """What a characteristic key means: its name in words, ISO 9283 symbol, unit and clause.

    ``label`` is what a report prints: the name in words with the symbol,
    ``Path accuracy (AT_p)``; never the key (``AT_p_mm``).
    """

    key: str
    name: str
    symbol: str
    unit: str
    clause: str

    @property
    def label(self) -> str:
        """``Path accuracy (AT_p)``, ``Largest absolute error in z`` (no ISO symbol)."""
        return f"{self.name} ({self.symbol})" if self.symbol else self.name


def _catalogue() -> dict[str, CharacteristicInfo]:
    out: dict[str, CharacteristicInfo] = {}

    def add(key: str, name: str, symbol: str, unit: str, clause: str) -> None:
        out[key] = CharacteristicInfo(key, name, symbol, unit, clause)

    add("AP_p_mm", "Pose accuracy", "AP_p", "mm", "ISO 9283:1998, 7.2.1")
    add("RP_l_mm", "Pose repeatability", "RP_l", "mm", "ISO 9283:1998, 7.2.2")
    for axis, angle in zip("abc", "αβγ", strict=True):
        add(f"AP_{axis}_deg", f"Pose accuracy, orientation {angle}", f"AP_{axis}", "deg",
            "ISO 9283:1998, 7.2.1")
        add(f"RP_{axis}_deg", f"Pose repeatability, orientation {angle}", f"RP_{axis}", "deg",
            "ISO 9283:1998, 7.2.2")
    add("AT_p_mm", "Path accuracy", "AT_p", "mm", "ISO 9283:1998, 8.2")
    add("RT_p_mm", "Path repeatability", "RT_p", "mm", "ISO 9283:1998, 8.3")
    for axis, angle in zip("abc", "αβγ", strict=True):
        add(f"AT_{axis}_deg", f"Path accuracy, orientation {angle}", f"AT_{axis}", "deg",
            "ISO 9283:1998, 8.2")
        add(f"RT_{axis}_deg", f"Path repeatability, orientation {angle}", f"RT_{axis}", "deg",
            "ISO 9283:1998, 8.3")
    for dof, unit in (("x", "mm"), ("y", "mm"), ("z", "mm"), ("alpha", "deg"), ("beta", "deg"),
                      ("gamma", "deg")):
        symbol = {"alpha": "α", "beta": "β", "gamma": "γ"}.get(dof, dof)
        add(f"max_error_{dof}_{unit}", f"Largest absolute error in {symbol}", "", unit,
            "metro: largest absolute error over the usable frames")
    return out


CHARACTERISTICS: dict[str, CharacteristicInfo] = _catalogue()


@dataclass(frozen=True)
class Decision:
    """The outcome of comparing one value with its limit."""

    outcome: str          # PASS, FAIL, NOT_PROVEN, or "" without a limit
    margin: float         # limit - value (NaN without a limit)


def decide(value: float, expanded_u: float, limit: float | None, rule: str = "guarded") -> Decision:
    """Decide conformity of ``value`` ± ``expanded_u`` with an upper ``limit``.

    Parameters
    ----------
    value : float
        Measured value y (same unit as the limit).
    expanded_u : float
        Expanded uncertainty U (k = 2); NaN counts as unknown (guarded: never pass).
    limit : float or None
        Upper limit T; ``None`` gives no decision.
    rule : {"guarded", "simple"}

    Returns
    -------
    Decision

    Examples
    --------
    >>> decide(0.08, 0.01, 0.10).outcome, decide(0.12, 0.01, 0.10).outcome
    ('pass', 'fail')
    >>> decide(0.095, 0.01, 0.10).outcome, decide(0.095, 0.01, 0.10, "simple").outcome
    ('not proven', 'pass')
    """
    if rule not in RULES:
        raise ReportError(f"decision rule {rule!r} unknown (known: {', '.join(RULES)})")
    if limit is None or not math.isfinite(value):
        return Decision("", float("nan"))
    margin = float(limit) - float(value)
    if rule == "simple":
        return Decision(PASS if value <= limit else FAIL, margin)
    u = float(expanded_u) if math.isfinite(expanded_u) else float("inf")
    if value + u <= limit:
        return Decision(PASS, margin)
    if value - u > limit:
        return Decision(FAIL, margin)
    return Decision(NOT_PROVEN, margin)


@dataclass(frozen=True)
class Specification:
    """Upper limits per characteristic key, the decision rule and where they came from.

    Attributes
    ----------
    limits : Mapping[str, float]
        Characteristic key (``AP_p_mm``...) -> upper limit in the key's unit.
    rule : str
        ``"guarded"`` or ``"simple"``.
    source : str
        Where the limits were read ("robot TOML [specification]", a file name...).
    """

    limits: Mapping[str, float]
    rule: str = "guarded"
    source: str = ""

    @property
    def empty(self) -> bool:
        """True when no limit is given."""
        return not self.limits

    @classmethod
    def none(cls) -> Specification:
        """No specification."""
        return cls({}, "guarded", "")

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], source: str) -> Specification:
        """Read ``{key: limit, ..., "decision_rule": "guarded"}``.

        Parameters
        ----------
        table : Mapping
        source : str
            Named in error messages and on the certificate.

        Returns
        -------
        Specification

        Raises
        ------
        ReportError
            An unknown key, a limit that is not a positive number, an unknown rule.
        """
        limits: dict[str, float] = {}
        rule = "guarded"
        for key, value in table.items():
            if key == "decision_rule":
                rule = str(value)
                if rule not in RULES:
                    raise ReportError(f"{source}: decision_rule = {rule!r} unknown "
                                      f"(known: {', '.join(RULES)})")
                continue
            if key not in CHARACTERISTICS:
                raise ReportError(f"{source}: specification key {key!r} unknown (known: "
                                  f"{', '.join(sorted(CHARACTERISTICS))}, decision_rule)")
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ReportError(f"{source}: specification {key} = {value!r} is not a positive number")
            limits[key] = float(value)
        return cls(limits, rule, source)

    @classmethod
    def from_toml(cls, path: str | Path) -> Specification:
        """Read a specification TOML: a ``[specification]`` table, or the keys at top level.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Specification
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ReportError(f"{path}: no such specification file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ReportError(f"{path}: not valid TOML ({exc})") from None
        table = data.get("specification", data)
        if not isinstance(table, Mapping):
            raise ReportError(f"{path}: [specification] is not a table")
        return cls.from_mapping(table, str(path))

    @classmethod
    def from_robot_toml(cls, text: str | None, source: str = "robot TOML") -> Specification:
        """Return the ``[specification]`` table of a robot TOML text, if any."""
        if not text:
            return cls.none()
        try:
            data = tomllib.loads(str(text))
        except tomllib.TOMLDecodeError:
            return cls.none()
        table = data.get("specification")
        if not isinstance(table, Mapping):
            return cls.none()
        return cls.from_mapping(table, f"{source} [specification]")
