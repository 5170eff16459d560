"""What README.md says the product does, checked against the product (cheap checks only).

Checked elsewhere: the CLI tour runs as written (tools/readme_tour.py in CI; its commands parse:
test_readme_tour.py); page 1 carries AT/RT of trajectory runs with U, limit and decision
(test_reports_certificate.py) and AP/RP of a tracker's cube test (test_certificate_leftovers.py);
the layers import only those below them (test_architecture.py); every --help example runs
(test_cli_examples.py).
"""

from __future__ import annotations

import re
from pathlib import Path

import click

from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text(encoding="utf-8")


def _choices(command: str, option: str) -> set[str]:
    found = metro.get_command(click.Context(metro), command)
    param = next(p for p in found.params if option in p.opts)
    return set(param.type.choices)


def test_every_linked_file_exists():
    links = re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", README)
    assert links
    assert [link for link in links if not (REPO / link).exists()] == []


def test_simulate_writes_every_format_ingest_reads():
    # "simulates complete lab runs, writing every real file format with ground truth"
    from metro.metrology import ALL_FORMATS

    read = _choices("ingest", "--format")
    assert read <= set(ALL_FORMATS), read - set(ALL_FORMATS)


def test_the_named_models_and_compensation_methods_exist():
    # "the paper's CNN-GRU and GRU, honest baselines and a recommended regression + sequence hybrid"
    assert {"cnn-gru", "gru", "recommended", "zero", "offset", "linear"} <= _choices("train", "--model")
    # "the paper's dual-loop ..., an iterative pre-compensator ..., and 42-parameter kinematic calibration"
    assert {"dual-loop", "iterative", "calibrated"} <= _choices("compensate", "--method")


def test_the_tour_writes_under_a_git_ignored_out_folder():
    assert "out/" in (REPO / ".gitignore").read_text(encoding="utf-8").split()
    # the tour runner fails a pass that writes a file outside out/ (tools/readme_tour.py)
    assert "wrote outside out/" in (REPO / "tools" / "readme_tour.py").read_text(encoding="utf-8")


def test_make_demo_runs_the_sample_manifest_the_tour_names():
    makefile = (REPO / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^demo:.*\n\t\$\(VENV\)/bin/metro demo ", makefile, flags=re.MULTILINE)
    from metro.batch import SAMPLE_MANIFEST

    assert SAMPLE_MANIFEST.resolve() == (REPO / "sample_data" / "campaign" / "campaign.toml").resolve()
    assert "metro campaign run sample_data/campaign/campaign.toml" in README


def test_the_shipped_specification_reads_with_path_and_pose_limits():
    # the tour's `metro annotate --spec sample_data/specs/lab_hexapod.toml`: limits on the path
    # characteristics its trajectory runs assess, and on pose characteristics they cannot assess
    from metro.reports import Specification

    spec = Specification.from_toml(REPO / "sample_data" / "specs" / "lab_hexapod.toml")
    assert {"AT_p_mm", "RT_p_mm"} <= set(spec.limits)
    assert {"AP_p_mm", "RP_l_mm"} <= set(spec.limits)
    assert spec.rule == "guarded"
