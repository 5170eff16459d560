"""Each default lives in one place: the CLI, a manifest and the Python API pose a run alike.

The pose settings' defaults are ``metrology.PoseOptions``' fields (and the instrument's are
``metrology.InstrumentModel``'s); ``metro pose`` reads its option defaults from there and the
manifest reader takes a setting it is not given from there too. So the same run posed by
``metro ingest`` + ``metro pose --uncertainty mc`` and by ``metro campaign run`` with a manifest
that names only ``uncertainty = "mc"`` has identical poses and Monte Carlo covariances (before
this, the CLI drew 1000 samples and a manifest 200).

Training and report settings follow the same rule: ``models.TrainingOptions`` (kind, seed;
the hyperparameters are ``models.ModelConfig``'s per kind) and ``reports.ReportSettings``
(title, formats) give the defaults of ``metro train`` / ``metro report``, of a manifest's
``[plan.model]`` / ``[plan.report]`` and of ``models.train`` / ``reports.build_report``.
"""

from __future__ import annotations

import dataclasses
import inspect

import click
import numpy as np
from click.testing import CliRunner
from test_campaign_runner import make_campaign

from metro import batch, kinematics, models, reports, workflows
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


def _cli_defaults(name: str) -> dict:
    command = metro.get_command(click.Context(metro), name)
    ctx = click.Context(command)
    return {p.name: p.get_default(ctx) for p in command.params}


def test_cli_option_defaults_are_the_library_defaults():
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
def test_training_and_report_defaults_are_one_dataclass_each(tmp_path):
    training, settings = models.TrainingOptions(), reports.ReportSettings()
    assert dataclasses.is_dataclass(training)
    assert dataclasses.is_dataclass(settings)
    # the CLI: --seed is the library's; --model, --title and --format unset mean "the library's"
    train_cli = _cli_defaults("train")
    assert train_cli["seed"] == training.seed
    assert train_cli["kind"] is None
    assert models.config_from_sources(None, {}) == models.ModelConfig.for_kind(training.kind)
    report_cli = _cli_defaults("report")
    assert (report_cli["title"], report_cli["fmt"]) == (None, None)
    assert settings.title is None
    # the API
    assert inspect.signature(models.train).parameters["seed"].default == training.seed
    assert inspect.signature(reports.build_report).parameters["title"].default == settings.title
    assert tuple(inspect.signature(reports.write_report).parameters["formats"].default) == settings.formats
    # a manifest whose [plan.model] and [plan.report] give no settings
    path = make_campaign(tmp_path / "c", runs=ONE_RUN)
    text = path.read_text(encoding="utf-8").replace('[plan.model]\nkind = "linear"', "[plan.model]")
    path.write_text(text + "\n[plan.report]\n", encoding="utf-8")
    plan = Manifest.from_toml(path).plan
    assert (plan.model.kind, plan.model.seed, plan.model.options) == (training.kind, training.seed, {})
    assert (plan.report.title, plan.report.formats) == (settings.title, settings.formats)


def test_cli_and_manifest_train_the_same_model(tmp_path):
    """The same runs trained by `metro train` and by a manifest without kind or seed."""
    path = make_campaign(tmp_path / "c", runs=ONE_RUN)
    text = path.read_text(encoding="utf-8")
    text = text.replace('[plan.pose]', '[plan]\nsteps = ["ingest", "pose", "train"]\n\n[plan.pose]')
    text = text.replace('[plan.model]\nkind = "linear"', "[plan.model]\noptions = { epochs = 3 }")
    path.write_text(text, encoding="utf-8")
    result = run_campaign(path, tmp_path / "out")
    assert result.ok, batch.format_summary(result)

    campaign, cli_model = tmp_path / "out" / "campaign.h5", tmp_path / "cli.pt"
    done = CliRunner().invoke(metro, ["train", str(campaign), "--runs", "sine_10", "--epochs", "3",
                                      "--device", "cpu", "--no-progress", "-o", str(cli_model)])
    assert done.exit_code == 0, done.output

    from_manifest = models.load_predictor(tmp_path / "out" / "model.pt")
    from_cli = models.load_predictor(cli_model)
    assert from_cli.kind == from_manifest.kind == models.TrainingOptions.kind
    assert from_cli.config.differences(from_manifest.config) in ([], ["device: 'cpu' -> 'auto'"])
    commands = Campaign(campaign).read_run("sine_10").commands
    np.testing.assert_array_equal(from_cli.predict(commands.time_s, commands.poses),
                                  from_manifest.predict(commands.time_s, commands.poses))


def test_simulate_option_defaults_are_the_library_defaults():
    defaults = _cli_defaults("simulate")
    for spec_field in dataclasses.fields(kinematics.TrajectorySpec):
        assert defaults[spec_field.name] == spec_field.default, spec_field.name
    effects = kinematics.NonGeometricEffects()
    assert (defaults["noise_floor_mm"], defaults["noise_per_m_mm"]) == (effects.noise_floor_mm,
                                                                      effects.noise_per_m_mm)
    assert defaults["camera_distance_mm"] == kinematics.CameraSetup().distance_mm
