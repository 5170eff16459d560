"""Project foundation: the CLI group, its help texts, lazy imports, docs/cli.md."""

from __future__ import annotations

import json
import subprocess
import sys

from click.testing import CliRunner

# private on purpose: the generator of docs/cli.md (tools/gen_cli_docs.py); the test checks the file is
# current
from metro.cli._docs import cli_reference
from metro.cli.main import COMMANDS, metro


def test_version_and_help():
    runner = CliRunner()
    result = runner.invoke(metro, ["--version"])
    assert result.exit_code == 0
    assert result.output.startswith("metro, version ")
    result = runner.invoke(metro, ["--help"])
    assert result.exit_code == 0
    assert "Usage: metro" in result.output


def test_every_command_has_help():
    runner = CliRunner()
    listed = metro.list_commands(None)
    assert set(listed) <= set(COMMANDS)
    for name in listed:
        result = runner.invoke(metro, [name, "--help"])
        assert result.exit_code == 0, (name, result.output)
        assert f"Usage: metro {name}" in result.output
        command = metro.get_command(None, name)
        assert command.help, f"metro {name} has no help text"


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys, json\n"
        "from click.testing import CliRunner\n"
        "from metro.cli.main import metro\n"
        "r = CliRunner()\n"
        "r.invoke(metro, ['--help'])\n"
        "for n in metro.list_commands(None):\n"
        "    r.invoke(metro, [n, '--help'])\n"
        "print(json.dumps(sorted(m for m in ('torch', 'open3d', 'matplotlib') if m in sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_cli_reference_is_current(repo):
    on_disk = (repo / "docs" / "cli.md").read_text(encoding="utf-8")
    assert on_disk == cli_reference(), "docs/cli.md is stale: run `make docs`"
