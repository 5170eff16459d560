"""metro is a normal Python package: the wheel is complete and runs outside the checkout.

The wheel is built from this checkout (``pip wheel``, no build isolation: setuptools comes
from the dev venv) and installed into a fresh venv outside the checkout whose third-party
dependencies come from the dev venv (a ``.pth`` line naming its site-packages, so nothing is
downloaded); metro itself comes only from the wheel.
"""

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SUBPACKAGES = ("core", "kinematics", "metrology", "models", "reports", "workflows", "studies", "batch", "cli")


def _tracked(folder: str) -> list[str]:
    done = subprocess.run(["git", "ls-files", "-z", folder], cwd=REPO, capture_output=True, check=True)
    return [p for p in done.stdout.decode().split("\0") if p]


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                           "-q", "-w", str(out), str(REPO)], capture_output=True, text=True,
                          env=_clean_env(), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    # "no warning when building": setuptools' warnings (package data, licence, ...) reach stderr
    assert "Warning" not in done.stderr, done.stderr[-3000:]
    (path,) = out.glob("metro_toolkit-*.whl")
    return path


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    venv = tmp_path_factory.mktemp("venv") / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c",
                                "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    (site / "zz_dev_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # --ignore-installed: the dev venv's editable metro is visible through that .pth line
    done = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"),
                           "install", "-q", "--no-deps", "--ignore-installed", str(wheel)],
                          capture_output=True, text=True, env=_clean_env(), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return venv


def test_wheel_holds_every_module_and_every_tracked_sample_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"metro/{p}" for folder in SUBPACKAGES for p in _tracked(folder)
                if p.endswith(".py") or "/templates/" in p or "/schemas/" in p}
    expected |= {f"metro/{p}" for p in _tracked("sample_data")}
    assert expected, "git ls-files found nothing"
    assert sorted(expected - names) == []
    assert "metro/__init__.py" in names
    assert "metro/py.typed" in names
    # nothing but metro (and the wheel's metadata) is installed at the top level
    version = wheel.name.split("-")[1]
    assert {n.split("/")[0] for n in names} == {"metro", f"metro_toolkit-{version}.dist-info"}


def test_every_package_folder_is_linked_into_the_import_package():
    folders = {p.parent.name for p in REPO.glob("*/__init__.py")}
    linked = {p.name for p in (REPO / "src" / "metro").iterdir() if p.is_symlink()}
    assert folders == set(SUBPACKAGES)
    assert folders <= linked
    for name in linked:
        assert (REPO / "src" / "metro" / name).resolve() == REPO / name


def test_installed_wheel_copies_sample_data_and_simulates_outside_the_checkout(installed, tmp_path):
    python, metro = installed / "bin" / "python", installed / "bin" / "metro"
    where = subprocess.run([str(python), "-c", "import metro.kinematics as k; print(k.__file__); "
                            "print(k.sample_data_dir())"], cwd=tmp_path, env=_clean_env(),
                           capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(p).is_relative_to(installed) for p in where), where
    done = subprocess.run([str(metro), "sample-data", "samples"], cwd=tmp_path, env=_clean_env(),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    copied = sorted(str(p.relative_to(tmp_path / "samples")) for p in (tmp_path / "samples").rglob("*")
                    if p.is_file())
    assert copied == sorted(str(Path(p).relative_to("sample_data")) for p in _tracked("sample_data"))
    done = subprocess.run([str(metro), "simulate", "--robot", "samples/robots/lab_hexapod.toml",
                           "--errors", "samples/errors/paper_table1.toml", "--cycles", "1",
                           "--formats", "points,c3d", "-o", "sim"], cwd=tmp_path, env=_clean_env(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    written = {p.name for p in (tmp_path / "sim").iterdir()}
    assert {"commands.csv", "truth.csv", "layout.toml", "targets.c3d"} <= written


@pytest.mark.slow
def test_installed_wheel_runs_the_demo_outside_the_checkout(installed, tmp_path):
    done = subprocess.run([str(installed / "bin" / "metro"), "demo", "--out", "demo", "--no-progress"],
                          cwd=tmp_path, env=_clean_env(MPLBACKEND="Agg"), capture_output=True,
                          text=True, timeout=1200)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert (tmp_path / "demo").is_dir()
    assert list((tmp_path / "demo").rglob("*.pdf")), sorted(p.name for p in (tmp_path / "demo").rglob("*"))
