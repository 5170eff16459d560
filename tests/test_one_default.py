"""Each default lives in one place: the CLI, a manifest and the Python API pose a run alike.

The pose settings' defaults are ``metrology.PoseOptions``' fields (and the instrument's are
``metrology.InstrumentModel``'s); ``metro pose`` reads its option defaults from there and the
manifest reader takes a setting it is not given from there too. So the same run posed by
``metro ingest`` + ``metro pose --uncertainty mc`` and by ``metro campaign run`` with a manifest
that names only ``uncertainty = "mc"`` has identical poses and Monte Carlo covariances (before
this, the CLI drew 1000 samples and a manifest 200).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from click.testing import CliRunner
from test_campaign_runner import make_campaign

from metro import batch, workflows
from metro.batch import Manifest, run_campaign
from metro.cli.main import metro
from metro.metrology import Campaign, InstrumentModel, PoseOptions

ONE_RUN = (("sine_10", "sine", 10.0, "train"),)


def test_manifest_defaults_are_the_library_defaults(tmp_path):
    manifest = Manifest.from_toml(make_campaign(tmp_path / "c", runs=ONE_RUN))
    options = PoseOptions()
    plan = manifest.plan.pose
    assert (plan.gate_k, plan.mc_samples, plan.seed) == (options.gate_k, options.mc_samples, options.seed)
    assert (manifest.instrument.constant_mm, manifest.instrument.per_metre_mm) == (
        InstrumentModel.constant_mm, InstrumentModel.per_metre_mm)


def test_cli_option_defaults_are_the_library_defaults():
    import click

    command = metro.get_command(click.Context(metro), "pose")
    ctx = click.Context(command)
    defaults = {p.name: p.get_default(ctx) for p in command.params}
    for field in ("uncertainty", "gate_k", "mc_samples", "seed", "align"):
        assert defaults[field] == getattr(PoseOptions, field), field
    assert dataclasses.fields(PoseOptions)  # a dataclass: the fields above are its defaults


def test_cli_and_manifest_give_identical_monte_carlo_poses(tmp_path):
    manifest_path = make_campaign(tmp_path / "c", runs=ONE_RUN)
    text = manifest_path.read_text(encoding="utf-8")
    text = text.replace('[plan.pose]\nuncertainty = "linear"', '[plan]\nsteps = ["ingest", "pose"]\n\n'
                        '[plan.pose]\nuncertainty = "mc"')
    manifest_path.write_text(text, encoding="utf-8")
    result = run_campaign(manifest_path, tmp_path / "out")
    assert result.ok, batch.format_summary(result)

    folder, cli_campaign = tmp_path / "c", tmp_path / "cli.h5"
    runner = CliRunner()
    done = runner.invoke(metro, ["ingest", str(folder / "sine_10.csv"), "-o", str(cli_campaign),
                                 "--run", "sine_10", "--commands", str(folder / "sine_10.commands.csv"),
                                 "--layout", str(folder / "layout.toml")])
    assert done.exit_code == 0, done.output
    done = runner.invoke(metro, ["pose", str(cli_campaign), "--run", "sine_10", "--uncertainty", "mc"])
    assert done.exit_code == 0, done.output

    from_manifest = Campaign(tmp_path / "out" / "campaign.h5").read_run("sine_10").poses
    from_cli = Campaign(cli_campaign).read_run("sine_10").poses
    assert from_cli.covariance is not None
    np.testing.assert_array_equal(from_cli.poses, from_manifest.poses)
    np.testing.assert_array_equal(from_cli.covariance, from_manifest.covariance)
    # and the API with no settings gives the same series
    api_campaign = tmp_path / "api.h5"
    workflows.ingest_run(api_campaign, folder / "sine_10.csv", "sine_10",
                         files=workflows.RunFiles(commands=folder / "sine_10.commands.csv",
                                                  layout=folder / "layout.toml"))
    workflows.pose_run(api_campaign, "sine_10", uncertainty="mc")
    np.testing.assert_array_equal(Campaign(api_campaign).read_run("sine_10").poses.covariance,
                                  from_cli.covariance)


def test_ingest_reader_defaults_are_the_read_options_fields():
    """``metro ingest``'s reader options, a manifest run's format options and the API share ReadOptions."""
    import click

    command = metro.get_command(click.Context(metro), "ingest")
    ctx = click.Context(command)
    defaults = {p.name: p.get_default(ctx) for p in command.params}
    reading = workflows.ReadOptions()
    assert defaults["format_"] == reading.format
    for name in ("units", "columns", "rate_hz", "target_id", "accept_truncated"):
        assert defaults[name] == getattr(reading, name), name
    assert defaults["instrument"] == InstrumentModel().kind
    assert workflows.ReadOptions.from_mapping({}) == reading  # a manifest run without format options
    assert workflows.ReadOptions.from_mapping({"units": "mm"}, format="points") == workflows.ReadOptions(
        format="points", units="mm")


def test_a_manifest_reader_option_reaches_the_reader_and_a_misspelt_one_is_refused():
    """``format_options = { units = "mm" }`` (docs/campaigns.md) used to collide with ``units=``."""
    import pytest
    from conftest import SAMPLE

    from metro.metrology import MetrologyError

    reading = workflows.ReadOptions.from_mapping({"units": "mm"})
    measured = workflows.read_measurement([SAMPLE / "exports" / "targets_points.csv"], "r", reading=reading)
    assert measured.provenance["parameters"]["units"] == "mm"
    with pytest.raises(MetrologyError, match="unknown reader option.*'unit'"):
        workflows.ReadOptions.from_mapping({"unit": "mm"})
