"""Every command's --help shows examples, and every example uses only that command's own options."""

from __future__ import annotations

import re
import shlex

import click
import pytest
from click.testing import CliRunner

from metro.cli.main import metro


def _leaves(group: click.Group, path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], click.Command]]:
    ctx = click.Context(group)
    out = []
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)
        if isinstance(command, click.Group):
            out += _leaves(command, (*path, name))
        else:
            out.append(((*path, name), command))
    return out


LEAVES = _leaves(metro)


def _examples(help_text: str) -> list[str]:
    """The example command lines of a help text (continuation lines joined)."""
    block = re.split(r"^\s*Examples?:\s*$", help_text, flags=re.M)
    assert len(block) == 2, "no 'Examples:' section"
    joined = re.sub(r"\\\n\s*", " ", block[1])
    return [line.strip() for line in joined.splitlines() if line.strip().startswith("metro ")]


def test_the_cli_has_its_commands():
    names = {" ".join(path) for path, _ in LEAVES}
    assert {"ingest", "pose", "report", "train", "campaign run", "reproduce prediction", "demo"} <= names


@pytest.mark.parametrize(("path", "command"), LEAVES, ids=[" ".join(p) for p, _ in LEAVES])
def test_help_shows_examples_that_use_the_commands_own_options(path, command):
    result = CliRunner().invoke(metro, [*path, "--help"])
    assert result.exit_code == 0, result.output
    examples = _examples(result.output)
    assert examples, result.output
    known = {opt for param in command.params for opt in (*param.opts, *param.secondary_opts)}
    # a workflow example may show the command before it (refine: ingest, then refine)
    own = [shlex.split(line) for line in examples if shlex.split(line)[1:1 + len(path)] == list(path)]
    assert own, f"no example runs metro {' '.join(path)}"
    for words in own:
        line = " ".join(words)
        for word in words[1 + len(path):]:
            if word.startswith("-") and not re.fullmatch(r"-\d.*", word):
                assert word.split("=")[0] in known, f"{line}: {word} is not an option of this command"
