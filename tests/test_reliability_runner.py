"""The campaign runner touches only what it made (issue #13, docs/reliability.md)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from test_campaign_runner import make_campaign

from metro import metrology, workflows
from metro.batch import BatchError, Manifest, format_summary, run_campaign


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A mini campaign run once (ingest, pose, train, evaluate, compensate)."""
    folder = tmp_path_factory.mktemp("runner")
    manifest = make_campaign(folder / "c")
    out = folder / "out"
    result = run_campaign(manifest, out)
    assert result.ok, format_summary(result)
    return manifest, out


def test_runs_added_by_hand_survive_the_runner_and_force_refuses_by_name(done):
    manifest, out = done
    campaign = out / "campaign.h5"
    extra = manifest.parent / "sine_10.csv"
    workflows.ingest_run(campaign, [extra], "by_hand")
    again = run_campaign(manifest, out)
    assert again.ok, format_summary(again)
    assert "by_hand" in metrology.Campaign(campaign).run_names()
    with pytest.raises(BatchError, match=r"holds run\(s\) not made by this manifest's runs \(by_hand\)"):
        run_campaign(manifest, out, force=True)
    assert "by_hand" in metrology.Campaign(campaign).run_names()
    metrology.Campaign(campaign).delete_run("by_hand")


def test_a_truncated_model_is_not_up_to_date(done):
    manifest, out = done
    model = out / "model.pt"
    intact = model.read_bytes()
    model.write_bytes(intact[: len(intact) // 2])
    again = run_campaign(manifest, out)
    train = next(s for s in again.steps if s.step == "train")
    assert train.status == "done"
    assert model.read_bytes() != intact[: len(intact) // 2]
    third = {s.step: s.status for s in run_campaign(manifest, out).steps}
    assert third["train"] == "up to date"


def test_the_runner_removes_only_its_own_stale_temporaries(done):
    manifest, out = done
    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)
    stale = out / f".campaign.h5.{dead}.0a1b2c3d.tmp"
    live = out / f".campaign.h5.{os.getppid()}.0a1b2c3d.tmp"
    foreign = out / ".notes.tmp"
    for path in (stale, live, foreign):
        path.write_text("x")
    run_campaign(manifest, out)
    assert not stale.exists()
    assert live.exists()
    assert foreign.exists()
    live.unlink()
    foreign.unlink()


@pytest.mark.parametrize(("old", "new", "message"), [
    ('name = "mini"', 'name = "../../escaped"', r"campaign\.name: invalid campaign name '\.\./\.\./escaped' "
                                                r"\(a name, not a path"),
    ('name = "mini"', 'name = "a/b"', r"campaign\.name: invalid campaign name"),
    ('name = "sine_20"', 'name = "sine_20\\n"', r"runs\[2\]\.name: invalid run name 'sine_20\\n'"),
])
def test_manifest_names_are_names_not_paths(tmp_path, old, new, message):
    manifest = make_campaign(tmp_path / "c")
    text = manifest.read_text(encoding="utf-8")
    assert old in text
    manifest.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(BatchError, match=message):
        Manifest.from_toml(manifest)


def test_run_names_with_newlines_are_refused_by_ingest_too(tmp_path):
    manifest = make_campaign(tmp_path / "c")
    with pytest.raises(metrology.CampaignError, match=r"run name 'a\\nb': must be non-empty, printable"):
        workflows.ingest_run(tmp_path / "c.h5", [manifest.parent / "sine_10.csv"], "a\nb")
    assert not (tmp_path / "c.h5").exists()


@pytest.mark.parametrize(("old", "new", "message"), [
    ('kind = "linear"', 'kind = "nope"', r"plan\.model: model kind 'nope' unknown"),
    ('kind = "linear"', 'kind = "cnn-gru"\noptions = { window = 0 }',
     r"plan\.model: .*window must be a positive"),
    ('kind = "linear"', 'kind = "linear"\noptions = { epochz = 3 }',
     r"plan\.model: unknown field\(s\) epochz"),
    ('methods = ["dual-loop"]', 'methods = ["bogus"]',
     r"plan\.compensation\.methods: unknown method 'bogus'"),
    ('methods = ["dual-loop"]', 'methods = ["dual-loop"]\noptions = { nope = 1 }',
     r"plan\.compensation\.options: unknown key\(s\) nope"),
])
def test_validate_refuses_what_run_would_refuse_later(tmp_path, old, new, message):
    from click.testing import CliRunner

    from metro.cli.main import metro

    manifest = make_campaign(tmp_path / "c")
    text = manifest.read_text(encoding="utf-8")
    assert old in text
    manifest.write_text(text.replace(old, new, 1), encoding="utf-8")
    result = CliRunner().invoke(metro, ["campaign", "validate", str(manifest)])
    assert result.exit_code == 1
    assert len(result.output.strip().splitlines()) == 1
    assert re.search(message, result.output), result.output
    with pytest.raises(BatchError, match=message):
        run_campaign(manifest, tmp_path / "out")
    assert not (tmp_path / "out" / "campaign.h5").exists()  # refused before any work


def test_a_compensated_from_loop_is_refused(tmp_path):
    runs = (("sine_10", "sine", 10.0, "train"), ("a", "sine", 20.0, "test"), ("b", "sine", 30.0, "test"))
    manifest = make_campaign(tmp_path / "c", runs=runs)
    text = manifest.read_text(encoding="utf-8")
    text = text.replace('name = "a"', 'name = "a"\ncompensated_from = "b"').replace(
        'name = "b"', 'name = "b"\ncompensated_from = "a"')
    manifest.write_text(text, encoding="utf-8")
    # private on purpose: the runner's preflight check alone, without running a campaign
    from metro.batch._checks import check_plan

    with pytest.raises(BatchError, match=r"runs: compensated_from makes a loop \(a -> b -> a\)"):
        check_plan(Manifest.from_toml(manifest))
