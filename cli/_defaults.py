"""Options whose defaults are the library's: one source for the CLI, manifests and the API.

``metro pose --gate-k`` defaults to ``metrology.PoseOptions.gate_k``, the value the Python
API and a campaign manifest without the setting also use. The library is imported only
when the default is needed (parsing, or that command's ``--help``), so ``metro --help``
imports click alone.
"""

from __future__ import annotations

import importlib
from typing import Any

import click


class LibraryDefault(click.Option):
    """A click option whose default is a field of a library config dataclass.

    Parameters
    ----------
    *param_decls
        As for :class:`click.Option`.
    default_from : str
        ``"module:Class.field"``, e.g. ``"metro.metrology:PoseOptions.gate_k"``.
    **attrs
        As for :class:`click.Option` (``show_default`` is on unless given).
    """

    def __init__(self, *param_decls: Any, default_from: str, **attrs: Any) -> None:
        module, _, attribute = default_from.partition(":")
        self._module, self._class, self._field = module, *attribute.split(".")
        attrs.setdefault("show_default", True)
        super().__init__(*param_decls, **attrs)

    def get_default(self, ctx: click.Context, call: bool = True) -> Any:  # noqa: ARG002 - a value, never a callable
        """Return the library's default (the config class's field default)."""
        return getattr(getattr(importlib.import_module(self._module), self._class), self._field)
