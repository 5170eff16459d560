"""Generate the CLI reference (docs/cli.md) from the commands' ``--help``."""

from __future__ import annotations

import click

from .main import metro


def _walk(command: click.Command, path: list[str], ctx: click.Context | None) -> list[str]:
    sub_ctx = command.make_context(path[-1], [], parent=ctx, resilient_parsing=True,
                                   terminal_width=88, max_content_width=88)
    out = [f"{'#' * min(len(path) + 1, 4)} `{' '.join(path)}`", "", "```text",
           command.get_help(sub_ctx).rstrip(), "```", ""]
    if isinstance(command, click.Group):
        for name in command.list_commands(sub_ctx):
            sub = command.get_command(sub_ctx, name)
            if sub is not None and not sub.hidden:
                out += _walk(sub, [*path, name], sub_ctx)
    return out


def cli_reference() -> str:
    """Return the Markdown CLI reference for every ``metro`` command.

    Returns
    -------
    str
        The text of docs/cli.md.
    """
    header = ["# metro command-line reference", "",
              "Generated from `--help` by `make docs` (tools/gen_cli_docs.py); a test fails "
              "when this file is stale.", ""]
    return "\n".join(header + _walk(metro, ["metro"], None))
