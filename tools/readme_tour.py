"""Run the README's CLI tour as written, twice in a row, in a fresh folder.

The tour is the ``sh`` block under the ``## CLI tour`` heading of README.md, read from the
README itself (never a copy).  It is written to run from the repository root, so the fresh
folder is a copy of the repository's files (what a fresh clone holds: the files ``git
ls-files`` lists, tracked and untracked-not-ignored, as they are in the working tree; links
stay links) with ``.venv`` linked to the repository's virtual environment, and the copy's own
code on ``PYTHONPATH``; no ``out/`` is copied, the tour writes its own.  Each pass runs the
block verbatim with ``bash`` (``set -euo pipefail``, ``.venv/bin`` first on ``PATH``, every
command echoed).  The second pass runs in the same folder, over the first one's outputs: the
tour must be repeatable.  A pass fails when it writes a file outside ``out/`` (the README says
every file lands there).

Usage::

    python tools/readme_tour.py               # two passes in a temporary folder, removed after
    python tools/readme_tour.py --passes 1 --keep   # one pass, keep the folder (path printed)

Exit status 0 when every command of every pass succeeded; otherwise the failing pass's status.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEADING = "## CLI tour"


def tour_block(readme: Path = ROOT / "README.md") -> str:
    """The first ``sh`` fenced block after the ``## CLI tour`` heading of ``readme``."""
    text = readme.read_text(encoding="utf-8")
    start = text.find("\n" + HEADING + "\n")
    if start < 0:
        raise SystemExit(f"{readme}: no '{HEADING}' heading")
    section = text[start + len(HEADING) + 2 :]
    following = re.search(r"^## ", section, flags=re.MULTILINE)
    if following:
        section = section[: following.start()]
    match = re.search(r"^```sh\n(.*?)^```$", section, flags=re.MULTILINE | re.DOTALL)
    if match is None:
        raise SystemExit(f"{readme}: no ```sh block under '{HEADING}'")
    return match.group(1)


def _repository_files(root: Path) -> list[str]:
    listed = subprocess.run(
        ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        check=True, capture_output=True,
    ).stdout.decode()
    names = [name for name in listed.split("\0") if name]
    return [name for name in names if (root / name).is_file() or (root / name).is_symlink()]


def fresh_copy(root: Path, folder: Path) -> None:
    """Copy the repository's files into ``folder`` and link its ``.venv``."""
    for name in _repository_files(root):
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if (root / name).is_symlink():  # e.g. src/metro/<package> -> ../../<package>: kept a link
            target.symlink_to(os.readlink(root / name))
        else:
            shutil.copy2(root / name, target)
    venv = root / ".venv"
    if not venv.exists():  # a worktree without its own: the environment running this script
        venv = Path(sys.prefix)
    (folder / ".venv").symlink_to(venv.resolve(), target_is_directory=True)


def files_outside_out(folder: Path) -> dict[str, int]:
    """Every file of ``folder`` outside ``out/`` (and ``.venv``, ``__pycache__``): name -> mtime (ns)."""
    found = {}
    for path in folder.rglob("*"):
        relative = path.relative_to(folder)
        if relative.parts[0] in ("out", ".venv") or "__pycache__" in relative.parts or not path.is_file():
            continue
        found[str(relative)] = path.stat().st_mtime_ns
    return found


def run_pass(block: str, folder: Path, number: int) -> int:
    """Run the tour block once in ``folder``; the exit status of bash."""
    env = dict(os.environ)
    env["PATH"] = f"{folder / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    # the copy's code runs (as in a fresh clone), whatever the venv's editable install names:
    # the import root is src/ where the package links its folders from there, else the top
    source = folder / "src"
    env["PYTHONPATH"] = str(source if (source / "metro").is_dir() else folder)
    env.setdefault("MPLBACKEND", "Agg")
    env["PS4"] = f"+ [tour pass {number}] "
    script = "set -euo pipefail\nset -x\n" + block
    started = time.perf_counter()
    print(f"readme_tour: pass {number} in {folder}", flush=True)
    status = subprocess.run(["bash", "-c", script], cwd=folder, env=env, check=False).returncode
    elapsed = time.perf_counter() - started
    verdict = "ok" if status == 0 else f"FAILED (exit status {status})"
    print(f"readme_tour: pass {number} {verdict} in {elapsed:.0f} s", flush=True)
    return status


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=2, help="how many times in a row (default 2)")
    parser.add_argument("--keep", action="store_true", help="keep the folder (its path is printed)")
    args = parser.parse_args(argv)
    block = tour_block()
    folder = Path(tempfile.mkdtemp(prefix="metro-tour-"))
    try:
        fresh_copy(ROOT, folder)
        before = files_outside_out(folder)
        for number in range(1, args.passes + 1):
            status = run_pass(block, folder, number)
            if status != 0:
                return status
            after = files_outside_out(folder)
            strays = sorted(name for name, mtime in after.items() if before.get(name) != mtime)
            if strays:  # the README says every file lands under out/
                print(f"readme_tour: pass {number} wrote outside out/: {', '.join(strays[:10])}")
                return 1
        return 0
    finally:
        if args.keep:
            print(f"readme_tour: kept {folder}")
        else:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
