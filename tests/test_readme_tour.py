"""The README's CLI tour, checked without running it (CI runs it: tools/readme_tour.py, .ci/run).

Every ``metro`` command of the tour block (and the commented example commands in it) names a
command that exists and parses with that command's own options; every shipped file it names
exists.  The block is read from README.md by the same function CI uses.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import click
import pytest

from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent


def _tour_block() -> str:
    spec = importlib.util.spec_from_file_location("readme_tour", REPO / "tools" / "readme_tour.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.tour_block(REPO / "README.md")


def _logical_lines(block: str) -> list[str]:
    """The block's lines with backslash continuations joined (a commented line stays commented)."""
    lines, current = [], ""
    for raw in block.splitlines():
        text = raw.strip()
        if current and text.startswith("#"):  # a continued commented example: drop its '#'
            text = text.lstrip("#").strip()
        if text.endswith("\\"):
            current += text[:-1] + " "
            continue
        lines.append(current + text)
        current = ""
    return lines


def _variables(lines: list[str]) -> dict[str, str]:
    """Shell variables of the block: NAME=value assignments, and loop variables at their first value."""
    found = {}
    for line in lines:
        if match := re.fullmatch(r"([A-Za-z_]\w*)=(\S+)", line):
            found[match[1]] = match[2]
        if match := re.match(r"for (\w+) in (\S+)", line):
            found[match[1]] = match[2]
    return found


def _commands(block: str) -> list[list[str]]:
    """Each ``metro ...`` command as its words, variables expanded; commented examples included."""
    lines = _logical_lines(block)
    variables = _variables(lines)
    commands = []
    for line in lines:
        text = line.lstrip("#").strip() if line.startswith("#") else line
        if not text.startswith("metro "):
            continue
        for name, value in variables.items():
            text = re.sub(rf"\$(?:{name}\b|\{{{name}\}})", value, text)
        assert "$" not in text, f"unexpanded variable in: {line}"
        commands.append(shlex.split(text, comments=True))
    return commands


TOUR = _commands(_tour_block())


def test_the_tour_block_is_found_with_its_commands():
    names = {words[1] for words in TOUR}
    # the tour walks the technician's whole session
    assert {"simulate", "ingest", "pose", "export", "info", "train", "evaluate", "compensate", "calibrate",
            "annotate", "report", "refine", "reproduce", "campaign"} <= names, names


@pytest.mark.parametrize("words", TOUR, ids=[" ".join(words[:2]) + f" #{k}" for k, words in enumerate(TOUR)])
def test_each_tour_command_exists_and_parses(words):
    command, path = metro, ["metro"]
    arguments = words[1:]
    while isinstance(command, click.Group):
        assert arguments, f"{' '.join(path)}: no subcommand"
        sub = command.get_command(click.Context(command), arguments[0])
        assert sub is not None, f"{' '.join(path)} has no command {arguments[0]!r}"
        command, path, arguments = sub, [*path, arguments[0]], arguments[1:]
    known = {name for param in command.params for name in (*param.opts, *param.secondary_opts)}
    options = {word.split("=")[0] for word in arguments if re.match(r"-[-A-Za-z]", word)}
    assert options <= known | {"--help", "-h"}, f"{' '.join(path)}: no option {sorted(options - known)}"
    # resilient parsing: the files need not exist (their checks are skipped, so is any other check
    # of a value: the choices are checked below)
    context = command.make_context(" ".join(path), list(arguments), resilient_parsing=True)
    assert context.args == [], f"{' '.join(path)}: unexpected arguments {context.args}"
    for param in command.params:
        given = context.get_parameter_source(param.name) == click.core.ParameterSource.COMMANDLINE
        if given and isinstance(param.type, click.Choice):
            assert context.params[param.name] is not None, f"{' '.join(path)}: bad value of {param.opts[0]}"
        if param.required:
            assert given, f"{' '.join(path)}: required {param.human_readable_name} missing"


def test_the_shipped_files_the_tour_names_exist():
    named = {word for words in TOUR for word in words if word.startswith("sample_data/")}
    assert named, "the tour names no shipped file"
    missing = sorted(name for name in named if not (REPO / name).exists())
    assert missing == []
