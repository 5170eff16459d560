"""Runs for the models: read them from a campaign, store predictions back, predict along a file.

Runs are read only through ``metrology.Campaign``; a run is usable when it was
ingested with its commanded trajectory and posed (it has an ``errors`` part).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from metro import metrology, models
from metro.kinematics import Trajectory
from metro.models import ModelError, RunSeries


def parse_run_list(text: str, what: str = "runs") -> list[str]:
    """Split ``"R1,R2, R3"`` into run names (empty items refused).

    Parameters
    ----------
    text : str
    what : str
        How the message names the list (the CLI passes its option, e.g. ``"--runs"``).

    Returns
    -------
    list of str

    Examples
    --------
    >>> parse_run_list("sine_10, sine_30,sine_50")
    ['sine_10', 'sine_30', 'sine_50']
    """
    names = [item.strip() for item in str(text).split(",")]
    if not names or any(not n for n in names):
        raise ModelError(f"{what} {text!r}: expected comma-separated run names")
    return names


def read_runs(campaign: str | Path, names: Sequence[str]) -> list[RunSeries]:
    """Read runs (commanded poses, measured error, truth when simulated) for models.

    Parameters
    ----------
    campaign : str or Path
        Campaign HDF5 file.
    names : sequence of str
        Run names; each must exist and hold commanded-vs-measured errors.

    Returns
    -------
    list of RunSeries
    """
    path = Path(campaign)
    if not path.is_file():
        raise ModelError(f"{path}: no such campaign file")
    store = metrology.Campaign(path)
    known = store.run_names()
    missing = [n for n in names if n not in known]
    if missing:
        raise ModelError(f"{path}: no run {missing[0]!r} (runs: {', '.join(known) or 'none'})")
    series = []
    for name in names:
        data = store.read_run(name, parts=("commands", "errors", "truth"))
        if data.errors is None:
            hint = ("it has no commanded trajectory: ingest it with its commanded trajectory CSV"
                    if data.commands is None else "derive its poses first")
            raise ModelError(f"{path}: run {name!r} has no commanded-vs-measured errors; {hint}")
        try:
            series.append(RunSeries.from_run_data(data))
        except ModelError as exc:
            raise ModelError(f"{path}: {exc}") from None
    return series


def store_predictions(campaign: str | Path, runs: Sequence[RunSeries],
                      predictions: dict[str, np.ndarray], model_name: str,
                      attrs: dict | None = None) -> None:
    """Write predicted errors into ``/runs/<run>/predictions/<model_name>``.

    Parameters
    ----------
    campaign : str or Path
    runs : sequence of RunSeries
        As returned by :func:`read_runs`.
    predictions : dict of str to numpy.ndarray
        Per run name, (F, 6) predictions aligned with the run's error series, as in
        ``EvaluationResult.predictions``.
    model_name : str
        Group name under ``predictions/``.
    attrs : dict, optional
        ``model_sha256``, ``model_kind``, ...
    """
    store = metrology.Campaign(campaign)
    for run in runs:
        store.write_predictions(run.name, model_name, predictions[run.name], attrs=attrs or {})


def predict_trajectory_csv(model: str | Path, trajectory: str | Path, output: str | Path) -> Path:
    """Predict the pose error along a trajectory CSV and write it as a CSV.

    The output has the trajectory CSV's columns (``time_s, x_mm, ..., gamma_deg``)
    holding the predicted error (measured − commanded) per DOF.

    Parameters
    ----------
    model : str or Path
        Checkpoint.
    trajectory : str or Path
        Commanded trajectory CSV.
    output : str or Path

    Returns
    -------
    Path
    """
    predictor = models.load_predictor(model)
    commanded = Trajectory.from_csv(trajectory)
    predicted = predictor.predict(commanded.time_s, commanded.poses)
    Trajectory(time_s=commanded.time_s, poses=predicted).to_csv(output)
    return Path(output)
