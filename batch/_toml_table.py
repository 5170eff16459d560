"""A TOML table being validated: typed getters that name the key at fault, unknown keys refused.

The manifest reader (:mod:`._manifest`, :mod:`._run_spec`, :mod:`._plan`) reads every table
through one :class:`TomlTable`, so each error is one :class:`BatchError` line naming the file
and the key path (``runs[2].role``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ._exceptions import BatchError


class TomlTable:
    """A TOML table being validated: remembers its key path and rejects unknown keys."""

    def __init__(self, source: Path, key: str, value: object) -> None:
        self.source = source
        self.key = key
        if not isinstance(value, dict):
            self.fail(f"expected a table, got {type(value).__name__}")
        self.values: dict[str, Any] = dict(value)
        self.seen: set[str] = set()

    def where(self, name: str | None = None) -> str:
        if name is None:
            return self.key or "(top level)"
        return f"{self.key}.{name}" if self.key else name

    def fail(self, message: str, name: str | None = None) -> None:
        raise BatchError(f"{self.source}: {self.where(name)}: {message}")

    def get(self, name: str, kind: type | tuple[type, ...], default: object = None,
            required: bool = False) -> Any:
        self.seen.add(name)
        if name not in self.values:
            if required:
                self.fail("missing (required)", name)
            return default
        value = self.values[name]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and kind is not bool and bool not in (
                kind if isinstance(kind, tuple) else (kind,)):
            self.fail(f"expected {kind_name(kind)}, got a boolean", name)
        if not isinstance(value, kind):
            self.fail(f"expected {kind_name(kind)}, got {type(value).__name__}", name)
        return value

    def choice(self, name: str, choices: tuple[str, ...], default: str | None = None,
               required: bool = False) -> str | None:
        value = self.get(name, str, default, required)
        if value is not None and value not in choices:
            self.fail(f"expected one of {', '.join(choices)}, got {value!r}", name)
        return value

    def table(self, name: str, required: bool = False) -> TomlTable:
        value = self.get(name, dict, {}, required)
        return TomlTable(self.source, self.where(name), value)

    def path(self, name: str, base: Path, required: bool = False) -> Path | None:
        value = self.get(name, str, None, required)
        if value is None:
            return None
        if not value.strip():
            self.fail("empty path", name)
        return (base / value).resolve() if not Path(value).is_absolute() else Path(value)

    def finish(self) -> None:
        unknown = sorted(set(self.values) - self.seen)
        if unknown:
            self.fail(f"unknown key(s) {', '.join(unknown)}", unknown[0] if len(unknown) == 1 else None)


def kind_name(kind: type | tuple[type, ...]) -> str:
    """Return how a TOML type is named in messages (``an integer``, ``a table`` ...)."""
    names = {str: "a string", int: "an integer", float: "a number", bool: "true or false",
             dict: "a table", list: "an array"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def plain(value: object) -> object:
    """Make a TOML value JSON-serialisable (TOML dates become ISO strings)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)
