"""`metro annotate --spec` says which limits it stored in the lab's words, not as JSON."""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from metro import workflows
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
EXPORTS = REPO / "sample_data" / "exports"


def test_annotate_prints_each_limit_with_its_name_and_unit(tmp_path):
    campaign = tmp_path / "c.h5"
    workflows.ingest_run(campaign, EXPORTS / "targets_points.csv", "r1",
                         files=workflows.RunFiles(layout=EXPORTS / "layout.toml"))
    spec = REPO / "sample_data" / "specs" / "lab_hexapod.toml"
    result = CliRunner().invoke(metro, ["annotate", str(campaign), "--spec", str(spec)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "specification (lab_hexapod.toml), decided by guarded acceptance:"
    assert "  Path accuracy (AT_p) ≤ 0.25 mm" in lines
    assert "  Path repeatability (RT_p) ≤ 0.5 mm" in lines
    assert "  Pose accuracy (AP_p) ≤ 0.3 mm" in lines
    assert "  Pose repeatability (RP_l) ≤ 0.1 mm" in lines
    assert "{" not in result.output
    assert not re.search(r"\b[A-Z]{2}_[a-z]+_(mm|deg)\b", result.output)  # no raw keys such as AT_p_mm


def test_every_annotation_field_has_the_annotate_option_of_its_name():
    # the DCC's missing-fields line names each field's option by this rule (cli/_dcc_options.py)
    import click

    from metro.workflows import ANNOTATION_FIELDS

    command = metro.get_command(click.Context(metro), "annotate")
    options = {opt for p in command.params if isinstance(p, click.Option) for opt in p.opts}
    assert sorted(f for f in ANNOTATION_FIELDS if f"--{f.replace('_', '-')}" not in options) == []
