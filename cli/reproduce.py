"""``metro reproduce``: regenerate the paper's tables side by side with ours."""

from __future__ import annotations

import importlib

import click

_SUBCOMMANDS: dict[str, str] = {
    "prediction": "cli._reproduce_prediction:prediction",
    "compensation": "cli._reproduce_compensation:compensation",
}


class _LazyGroup(click.Group):
    def _load(self, name: str) -> click.Command | None:
        module_name, attr = _SUBCOMMANDS[name].split(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                return None
            raise
        return getattr(module, attr)

    def list_commands(self, ctx: click.Context) -> list[str]:  # noqa: ARG002
        return [n for n in sorted(_SUBCOMMANDS) if self._load(n) is not None]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:  # noqa: ARG002
        return self._load(cmd_name) if cmd_name in _SUBCOMMANDS else None


@click.group(cls=_LazyGroup)
def reproduce() -> None:
    """Regenerate the paper's simulation tables (Table 3, Tables 4/6) beside ours."""
