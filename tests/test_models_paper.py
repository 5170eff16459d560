"""The paper's prediction experiment: the recommended model against the noise floor and baselines."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from metro.studies import NOISE_STD_MM, STATIC_BASELINES, simulate_run
from metro.studies import reproduce_prediction as reproduce

STATIC = list(STATIC_BASELINES)


def test_simulated_run_matches_the_paper_protocol(rng):
    run = simulate_run("sine_20", "sine", 20.0, False, rng)
    assert len(run) == 400                                   # 10 cycles at 40 samples per cycle
    np.testing.assert_allclose(np.diff(run.time_s), 0.25)
    noise = run.error - run.truth_error
    assert np.abs(noise[:, :3]).max() <= 0.04
    assert np.std(noise[:, :3]) == pytest.approx(NOISE_STD_MM, rel=0.1)
    np.testing.assert_array_equal(noise[:, 3:], 0.0)
    # the Table 1 errors give a sub-millimetre, mostly constant error (paper: MAE ~0.69 mm)
    assert 0.3 < np.mean(np.abs(run.truth_error[:, :3])) < 1.5


def _check_geometric(result, trajectories, amplitudes):
    for trajectory in trajectories:
        for amplitude in amplitudes:
            row = result.score("geometric", trajectory, "recommended", amplitude)
            assert row.rmse_truth_mm <= 0.2 * NOISE_STD_MM, (trajectory, amplitude, row)


def _check_dynamic(result, trajectories, amplitudes):
    for trajectory in trajectories:
        for amplitude in amplitudes:
            ours = result.score("dynamic", trajectory, "recommended", amplitude)
            for baseline in STATIC:
                theirs = result.score("dynamic", trajectory, baseline, amplitude)
                assert ours.rmse_truth_mm < theirs.rmse_truth_mm, (trajectory, amplitude, baseline)


def test_recommended_fast_variant():
    """Shorter training (20 epochs) of the same protocol: floor and baselines still met."""
    result = reproduce(scenarios=("geometric", "dynamic"), trajectories=("sine", "circle"),
                       models=(*STATIC, "recommended"), epochs=20, seed=0)
    _check_geometric(result, ("sine", "circle"), (20.0, 40.0, 60.0))
    _check_dynamic(result, ("sine", "circle"), (20.0, 40.0, 60.0))


@pytest.mark.slow
def test_recommended_paper_protocol_geometric_and_dynamic():
    """500 epochs (Table 2): RMSE vs truth <= 0.2 noise std at 20/40/60 mm; beats static baselines."""
    result = reproduce(scenarios=("geometric", "dynamic"), trajectories=("sine", "circle"),
                       models=(*STATIC, "recommended"), epochs=500, seed=0)
    _check_geometric(result, ("sine", "circle"), (20.0, 40.0, 60.0))
    _check_dynamic(result, ("sine", "circle"), (20.0, 40.0, 60.0))


def test_reproduce_command_writes_tables(tmp_path):
    from metro.cli.main import metro

    out = tmp_path / "rep"
    result = CliRunner().invoke(metro, ["reproduce", "prediction", "--scenario", "geometric",
                                        "--trajectory", "sine", "--epochs", "2", "--cycles", "2",
                                        "--jobs", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "| paper cnn-gru (Table 3) | – | 0.0025 | 0.0030 |" in result.output
    for model in ("zero", "offset", "linear (pose)", "cnn-gru (paper)", "gru (paper)", "recommended"):
        assert f"| {model} |" in result.output
    document = json.loads((out / "prediction.json").read_text())
    assert len(document["rows"]) == 8 * 3
    assert (out / "prediction.md").read_text().startswith("#### geometric scenario, sine")


def _rows_without_times(result):
    return [{k: v for k, v in row.__dict__.items() if k != "train_s"} for row in result.rows]


def test_parallel_trainings_give_the_serial_rows():
    """The study's trainings in two worker processes: the rows, notes and floors of the serial run."""
    from metro.batch import LocalExecutor

    protocol = {"scenarios": ("geometric",), "trajectories": ("circle",),
                "models": ("linear (pose)", "cnn-gru (paper)", "recommended"), "epochs": 2,
                "cycles": 2, "seed": 4}
    seen = []
    serial = reproduce(**protocol)
    parallel = reproduce(**protocol, executor=LocalExecutor(jobs=2),
                         progress=lambda done, total: seen.append((done, total)))
    assert _rows_without_times(parallel) == _rows_without_times(serial)
    assert len(serial.rows) == 3 * 3
    assert parallel.notes == serial.notes
    assert parallel.uncorrected == serial.uncorrected
    assert seen == [(done, 3) for done in range(1, 4)]           # progress after every model


@pytest.mark.slow
def test_trainings_on_a_dask_cluster_give_the_serial_rows():
    """The same tasks on Dask workers (one thread each, as for the campaign runner): the serial rows."""
    distributed = pytest.importorskip("distributed")
    from metro.batch import DaskExecutor

    protocol = {"scenarios": ("dynamic",), "trajectories": ("sine",),
                "models": ("offset", "gru (paper)"), "epochs": 2, "cycles": 2, "seed": 1}
    serial = reproduce(**protocol)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = reproduce(**protocol, executor=DaskExecutor(cluster.scheduler_address))
    assert _rows_without_times(on_dask) == _rows_without_times(serial)
