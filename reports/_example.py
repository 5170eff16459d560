"""Synthetic report inputs: sine and circle runs with plausible errors (tests, benchmark, docs).

The errors follow METHODS.md section 4 in miniature: a constant geometric
offset, a servo-lag term proportional to the velocity (90 degrees out of phase),
and uniform non-geometric noise of +-0.04 mm; the poses carry a covariance from
the instrument figure.  This is not a simulator (``kinematics.simulate`` is):
it gives report code data of the right shape and size without the ingest chain.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from ._inputs import CompensationPair, ReportInputs, RunInput, SourceFile

FLAG_OCCLUDED = 1
FLAG_RESIDUAL = 2


def example_run(name: str, kind: str, amplitude_mm: float, rng: np.random.Generator, *,
                period_s: float = 2.0, cycles: int = 5, rate_hz: float = 100.0,
                error_scale: float = 1.0, flagged_fraction: float = 0.01,
                with_commands: bool = True, with_prediction: bool = False) -> RunInput:
    """One synthetic run of ``cycles`` periods of a sine (along x) or a circle (in xy).

    Parameters
    ----------
    name : str
    kind : {"sine", "circle"}
    amplitude_mm : float
        Sine amplitude or circle radius.
    rng : numpy.random.Generator
    period_s, cycles, rate_hz : float, int, float
    error_scale : float
        Multiplies the systematic error (a compensated run uses a small value).
    flagged_fraction : float
        Fraction of frames flagged (occlusion or residual gate).
    with_commands : bool
        False drops the commanded trajectory (a run that cannot give errors).
    with_prediction : bool
        Add a stored prediction ``"cnn-gru"`` close to the systematic error.

    Returns
    -------
    RunInput
    """
    n = int(round(period_s * cycles * rate_hz))
    time_s = np.arange(n) / rate_hz
    omega = 2.0 * np.pi / period_s
    commanded = np.zeros((n, 6))
    commanded[:, 2] = 300.0
    if kind == "sine":
        commanded[:, 0] = amplitude_mm * np.sin(omega * time_s)
        velocity = np.zeros((n, 6))
        velocity[:, 0] = amplitude_mm * omega * np.cos(omega * time_s)
    else:
        commanded[:, 0] = amplitude_mm * np.cos(omega * time_s)
        commanded[:, 1] = amplitude_mm * np.sin(omega * time_s)
        velocity = np.zeros((n, 6))
        velocity[:, 0] = -amplitude_mm * omega * np.sin(omega * time_s)
        velocity[:, 1] = amplitude_mm * omega * np.cos(omega * time_s)
    offset = np.array([0.35, -0.28, 0.42, 0.004, -0.003, 0.002])
    lag_s = 1.0 / 400.0                      # K_v = 400 1/s
    systematic = error_scale * (offset + 0.002 * commanded * np.array([1, 1, 0, 0, 0, 0]) - lag_s * velocity)
    noise = rng.uniform(-0.04, 0.04, size=(n, 6)) * np.array([1, 1, 1, 0.01, 0.01, 0.01])
    measured = commanded + systematic + noise
    flags = np.zeros(n, dtype=np.uint32)
    n_flag = int(flagged_fraction * n)
    if n_flag:
        picked = rng.choice(n, size=n_flag, replace=False)
        flags[picked[: n_flag // 2]] = FLAG_OCCLUDED
        flags[picked[n_flag // 2:]] = FLAG_RESIDUAL
        measured[picked[: n_flag // 2]] += rng.normal(0.0, 0.5, size=(n_flag // 2, 6))
    sigma = np.array([0.006, 0.006, 0.008, 0.0012, 0.0012, 0.0008])
    covariance = np.broadcast_to(np.diag(sigma**2), (n, 6, 6)).copy()
    predictions = {}
    if with_prediction:
        scale = np.array([1.0, 1.0, 1.0, 0.01, 0.01, 0.01])
        predictions["cnn-gru"] = systematic + rng.normal(0.0, 0.002, size=(n, 6)) * scale
    attrs = {"trajectory_kind": kind, "amplitude_mm": amplitude_mm, "period_s": period_s,
             "cycles": cycles}
    return RunInput(
        name=name, attrs=attrs, time_s=time_s, measured=measured,
        commanded=commanded if with_commands else None, valid=flags == 0, flags=flags,
        flag_reasons={FLAG_OCCLUDED: "target occluded", FLAG_RESIDUAL: "circle residual > 3 sigma"},
        covariance=covariance, expanded_uncertainty=2.0 * np.broadcast_to(sigma, (n, 6)).copy(),
        predictions=predictions,
        sources=(SourceFile(f"{name}/targets_points.csv", hashlib.sha256(name.encode()).hexdigest()),))


def example_inputs(n_runs: int = 2, seed: int = 0, *, with_model: bool = True,
                   with_compensation: bool = True) -> ReportInputs:
    """Build a synthetic campaign: sines and circles of 20, 40, 60 mm, optionally compensated.

    Parameters
    ----------
    n_runs : int
        Number of uncompensated runs (alternating sine and circle).
    seed : int
    with_model : bool
        Store predictions and a training history.
    with_compensation : bool
        Add one compensated rerun of the first run.

    Returns
    -------
    ReportInputs
    """
    rng = np.random.default_rng(seed)
    runs = []
    for i in range(n_runs):
        kind = "sine" if i % 2 == 0 else "circle"
        amplitude = 20.0 * (1 + (i // 2) % 3)
        runs.append(example_run(f"{kind}_{amplitude:g}" + (f"_{i}" if i >= 6 else ""), kind, amplitude,
                                rng, with_prediction=with_model))
    pairs = []
    if with_compensation and runs:
        first = runs[0]
        kind = str(first.attrs["trajectory_kind"])
        rerun = example_run(f"{first.name}_compensated", kind, float(first.attrs["amplitude_mm"]), rng,
                            error_scale=0.05)
        # it executed the compensated command of the first run: measured "after compensation"
        runs.append(dataclasses.replace(rerun, attrs={**rerun.attrs, "compensated_from": first.name,
                                                      "compensation_method": "dual-loop"}))
        pairs.append(CompensationPair(first.name, first.name, runs[-1].name, "dual-loop"))
    histories = ()
    if with_model:
        from metro.models import TrainingHistory

        epochs = np.arange(1, 101)
        history = TrainingHistory(train_loss=tuple(0.5 * np.exp(-epochs / 20) + 0.02),
                                  validation_loss=tuple(0.55 * np.exp(-epochs / 22) + 0.03),
                                  best_epoch=100, epochs_run=100)
        histories = (("cnn-gru", history),)
    metadata = {"campaign": "synthetic example", "operator": "A. Tester", "lab": "metro test bench",
                "instrument": "MoveInspect XR (simulated)", "created_utc": "2026-12-14T00:00:00Z",
                "uncertainty_assumption": {"instrument": "5 µm + 10 µm/m", "used_as": "standard uncertainty",
                                           "per_target_sigmas": "from the export when present"}}
    return ReportInputs(campaign_path="synthetic.h5", metadata=metadata, runs=tuple(runs),
                        histories=histories, compensation=tuple(pairs))
