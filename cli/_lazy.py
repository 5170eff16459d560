"""A click group whose subcommands are imported only when listed or invoked."""

from __future__ import annotations

import importlib

import click


class LazyGroup(click.Group):
    """Click group loading each subcommand from a ``"module:attribute"`` spec.

    Subclasses set :attr:`lazy_commands`. A subcommand whose module does not exist
    is left out of the listing rather than failing the whole CLI.
    """

    lazy_commands: dict[str, str] = {}

    def _load(self, name: str) -> click.Command | None:
        module_name, attr = self.lazy_commands[name].split(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                return None
            raise
        return getattr(module, attr)

    def list_commands(self, ctx: click.Context) -> list[str]:  # noqa: ARG002
        return [name for name in sorted(self.lazy_commands) if self._load(name) is not None]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:  # noqa: ARG002
        return self._load(cmd_name) if cmd_name in self.lazy_commands else None
