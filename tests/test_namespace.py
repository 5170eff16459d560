"""metro is imported under one name, so a user's own modules can never shadow its internals.

The repository keeps its top-level folders (``kinematics/``, ``metrology/`` ...), but they are
only ever imported as ``metro.kinematics``, ``metro.metrology`` ...: a user's ``models.py`` or
``cli.py`` beside their script is then never picked up by metro.
"""

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import metro

REPO = Path(__file__).resolve().parents[1]
SUBPACKAGES = ("core", "kinematics", "metrology", "models", "reports", "workflows", "studies", "batch", "cli")


def _bare_imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [f"{path.relative_to(REPO)}:{node.lineno}: import {name}"
                  for name in names if name.split(".")[0] in SUBPACKAGES]
    return found


def test_no_file_imports_a_subpackage_by_its_bare_name():
    offences = []
    for folder in (*SUBPACKAGES, "src", "tests", "benchmarks", "tools"):
        for path in sorted((REPO / folder).rglob("*.py")):
            offences += _bare_imports(path)
    assert offences == []


def test_the_subpackages_are_the_repository_folders():
    for name in SUBPACKAGES:
        module = __import__(f"metro.{name}", fromlist=["_"])
        assert Path(module.__file__).resolve().parent == REPO / name


def test_user_modules_named_like_metro_folders_do_not_shadow_it(tmp_path):
    for name in SUBPACKAGES:
        (tmp_path / f"{name}.py").write_text(f"raise ImportError('a user module {name}.py was imported')\n")
    script = tmp_path / "analysis.py"
    script.write_text(textwrap.dedent(f"""
        import numpy as np
        from click.testing import CliRunner

        from metro import kinematics, metrology
        from metro.cli.main import metro as group

        robot = kinematics.StewartPlatform.from_toml({str(REPO / "sample_data/robots/lab_hexapod.toml")!r})
        table = metrology.read_targets({str(REPO / "sample_data/exports/targets_points.csv")!r})
        print(len(table.target_ids), robot.inverse(np.zeros((1, 6)) + robot.home_pose).shape)
        for command in ("--help", "ingest --help", "pose --help", "train --help", "report --help"):
            result = CliRunner().invoke(group, command.split())
            assert result.exit_code == 0, (command, result.output)
        print("ok")
    """))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(Path(metro.__file__).resolve().parents[1])
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["8", "(1,", "6)", "ok"]


def test_the_folders_are_not_importable_by_their_bare_names_from_the_venv(tmp_path):
    # the editable install puts src/ on sys.path (it holds only metro/), never the
    # repository root: outside the checkout ``import models`` finds nothing of metro's
    probe = "; ".join(f"__import__('importlib.util').util.find_spec({name!r}) is None or print({name!r})"
                      for name in SUBPACKAGES)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", probe + "; import metro; print(metro.__file__)"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [str(REPO / "src" / "metro" / "__init__.py")]
