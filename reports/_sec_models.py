"""Error models and their predictions, compensation (measured), kinematic calibration."""

from __future__ import annotations

from typing import Any

import numpy as np

from metro.core import POSE_UNITS

from ._context import DOF_HEADERS, DOF_KEYS, Context, missing_paragraphs, trajectory_text
from ._format import format_measurement
from ._inputs import RunInput
from ._model import Figure, HeaderCell, KeyValues, Paragraph, Section, Table
from ._sec_summary import measured_compensation
from ._warnings import CONDITION_GUIDANCE


def _distinct_models(runs: list[RunInput]) -> list[str]:
    """Model names, one per model: two names whose predictions agree wherever both exist are one.

    (A checkpoint given with ``--model`` predicts every run; the same model's stored
    predictions cover its test runs: one column, the one covering more runs.)
    """
    names = sorted({m for r in runs for m in r.predictions})
    coverage = {n: sum(n in r.predictions for r in runs) for n in names}
    kept: list[str] = []
    for name in sorted(names, key=lambda n: -coverage[n]):
        def same(other: str, name: str = name) -> bool:
            both = [r for r in runs if name in r.predictions and other in r.predictions]
            return bool(both) and all(np.allclose(r.predictions[name], r.predictions[other], rtol=1e-6,
                                                  atol=1e-9, equal_nan=True) for r in both)

        if not any(same(other) for other in kept):
            kept.append(name)
    return sorted(kept)


def _score_table(ctx: Context, key: str, caption: str, runs: list[RunInput], columns: list[str],
                 reference: str, notes: str) -> Table:
    """Per run and DOF RMSE/MAE of each column's residual (layout of the paper's Tables 3 and 5)."""
    num = ctx.num
    header = (
        (HeaderCell("run"), HeaderCell("DOF"), *(HeaderCell(c, 2) for c in columns)),
        (HeaderCell(""), HeaderCell(""), *(HeaderCell(h) for _ in columns for h in ("RMSE", "MAE"))),
    )
    rows = []
    for run in runs:
        target = run.error if reference == "measured" else run.truth - run.commanded
        residuals = {"uncorrected": target}
        residuals.update({m: p - target for m, p in run.predictions.items()})
        label = run.name
        if any(run.name in names for names in ctx.inputs.training_runs.values()):
            label += " (training run)"
        for d, dof in enumerate(DOF_KEYS):
            cells = [label if d == 0 else "", DOF_HEADERS[d]]
            for column in columns:
                residual = residuals.get(column)
                rmse = mae = None
                if residual is not None:
                    ok = run.usable & np.isfinite(residual[:, d])
                    if ok.any():
                        rmse = float(np.sqrt(np.mean(residual[ok, d] ** 2)))
                        mae = float(np.mean(np.abs(residual[ok, d])))
                k = f"{key}/{run.name}/{column}/{dof}"
                cells += [num(f"{k}/rmse", rmse, POSE_UNITS[d]), num(f"{k}/mae", mae, POSE_UNITS[d])]
            rows.append(tuple(cells))
    return Table(key, caption, header, tuple(rows), notes)


def _predicted_compensation(ctx: Context) -> Table | None:
    num = ctx.num
    rows = []
    exact: list[str] = []  # methods whose predicted residual is zero by construction: no row
    for item in ctx.inputs.predicted_compensation:
        before = ctx.stats.get(item.run)
        if before is None:
            continue
        residual_p = np.linalg.norm(item.residual[:, :3], axis=1)
        finite = np.isfinite(residual_p)
        mean = float(residual_p[finite].mean()) if finite.any() else float("nan")
        peak = float(residual_p[finite].max()) if finite.any() else float("nan")
        if peak < 5e-6:  # prints as 0.00000 mm: the model inverted exactly, nothing to read
            if item.method not in exact:
                exact.append(item.method)
            continue
        key = f"predictions/compensation/{item.run}/{item.method}"
        rows.append((trajectory_text(ctx.run(item.run)), item.method,
                     num(f"{key}/before_mae_mm", before.position_mae_mm, "mm"),
                     num(f"{key}/predicted_mae_mm", mean, "mm"), num(f"{key}/predicted_max_mm", peak, "mm")))
    omitted = (f" Not listed: {', '.join(exact)} — a predicted residual below 0.00001 mm on every "
               "trajectory (zero by construction: the command inverts the model exactly)." if exact else "")
    if not rows:
        return None
    return Table.simple(
        "predicted-compensation", "Predicted by the model: position error left after compensation "
        "(not measured)", ("trajectory", "method", "before, measured: mean |e_p| (mm)",
                           "after, predicted: mean |e_p| (mm)", "after, predicted: max |e_p| (mm)"), rows,
        "predicted residual = commanded + predicted error − desired: what the model expects to remain. "
        "It is not an achieved accuracy. Achieved accuracy: the measured compensation in the "
        "Compensation section." + omitted)


def models(ctx: Context) -> Section:
    """Error models and everything they predict, labelled as predictions."""
    runs = [r for r in ctx.inputs.runs if r.predictions and r.error is not None]
    names = _distinct_models(runs)
    missing = []
    blocks: list[Any] = [Paragraph("Everything in this section is a model prediction; no certificate "
                                   "value depends on it.")]
    if not names:
        missing.append("no model predictions are stored in the campaign and no model checkpoint was given")
    else:
        columns = ["uncorrected", *names]
        blocks.append(_score_table(
            ctx, "models", "Prediction error of the models against the measured error", runs, columns,
            "measured", "RMSE and MAE of predicted − measured error over the usable frames, per DOF (mm; "
            "deg for α, β, γ), as metro evaluate prints them; 'uncorrected' is the measured error itself "
            "(the zero predictor)."))
        with_truth = [r for r in runs if r.truth is not None]
        if with_truth:
            blocks.append(_score_table(
                ctx, "models-truth", "Prediction error against the noise-free error (simulated runs)",
                with_truth, columns, "truth",
                "reference: true pose − commanded; no predictor can beat the measurement noise on the "
                "measured error, this score shows what the model learned."))
        model = names[0]
        ok = np.concatenate([r.usable & np.all(np.isfinite(r.predictions.get(model, np.full((r.n_frames, 6),
                                                                                           np.nan))), axis=1)
                             for r in runs])
        measured = np.concatenate([r.error for r in runs])[ok]
        predicted = np.concatenate([r.predictions.get(model, np.full((r.n_frames, 6), np.nan))
                                    for r in runs])[ok]
        if len(measured):
            blocks.append(Figure("prediction-scatter", f"Predicted ({model}) against measured pose error, "
                                 f"usable frames of {len(runs)} run(s).", "scatter",
                                 {"measured": measured, "predicted": predicted, "model": model}, (6.8, 2.8)))
    table = _predicted_compensation(ctx)
    if table is not None:
        blocks.append(table)
    histories = [(name, h) for name, h in ctx.inputs.histories if h.train_loss]
    if histories:
        blocks.append(Figure(
            "training-curves", "Training and validation loss per epoch.", "training",
            {"histories": [(name, np.arange(1, len(h.train_loss) + 1), np.asarray(h.train_loss),
                            np.asarray(h.validation_loss)
                            if len(h.validation_loss) == len(h.train_loss) else None,
                            "loss (normalised, 1)") for name, h in histories]}, (6.8, 2.8)))
    blocks += missing_paragraphs(missing)
    return Section("models", "Error models (predictions)", tuple(blocks), tuple(missing))


def compensation(ctx: Context) -> Section:
    """Compensated commands executed and measured again: measured rows only."""
    missing = []
    blocks: list[Any] = []
    for pair in ctx.inputs.compensation:
        if pair.before not in ctx.stats or pair.after not in ctx.stats:
            missing.append(f"{pair.label}: run {pair.before} or {pair.after} has no pose error")
    table = measured_compensation(ctx)
    if table is not None:
        blocks.append(Table(
            "compensation", table.caption + " (layout of the paper's Tables 4 and 6)", table.header,
            table.rows, table.notes))
        blocks.append(Paragraph("The error of each run against time is in appendix Details per run; the "
                                "summary shows the runs before and after compensation side by side."))
    elif ctx.inputs.predicted_compensation:
        missing.append("no compensated command has been executed and measured again; the model's "
                       "predicted residuals are in the section Error models (predictions)")
    else:
        missing.append("no compensation results in the campaign")
    blocks += missing_paragraphs(missing)
    return Section("compensation", "Compensation (measured)", tuple(blocks), tuple(missing))


def calibration(ctx: Context) -> Section:
    """Return identified kinematic parameters: identifiability in a sentence, the parameters in a table."""
    num = ctx.num
    cal = ctx.inputs.calibration
    if cal is None:
        missing = ("no kinematic calibration is recorded in the campaign",)
        return Section("calibration", "Kinematic calibration",
                       (Paragraph(f"Missing: {missing[0]}.", "missing"),), missing)
    identifiable = sum(p.identifiable for p in cal.parameters)
    condition = num("calibration/condition_number", cal.condition_number, "significant")
    well = np.isfinite(cal.condition_number) and cal.condition_number < CONDITION_GUIDANCE
    n_params = len(cal.parameters)
    statement = (
        f"{identifiable} of {n_params} parameters are identifiable on their own from the "
        f"{num('calibration/n_poses', cal.n_poses, 'count')} poses: their corrections are listed with "
        f"U below. The identification Jacobian has rank {num('calibration/rank', cal.rank, 'count')}: the "
        f"poses determine {num('calibration/rank', cal.rank, 'count')} independent combinations of the "
        f"{n_params} parameters; the {n_params - identifiable} parameters that are not identifiable on their "
        f"own enter only in combinations the measurements cannot separate: those the calibration did not "
        f"estimate are fixed at their nominal values (correction 0), the others stand for a combination; "
        f"neither has a U, and they are not to be used one by one. "
        f"Condition number of the estimated parameters {condition} "
        f"({'below' if well else 'above'} the guidance of {CONDITION_GUIDANCE:g}); "
        + ("the identification converged." if cal.converged else f"the identification did NOT converge "
                                                                  f"({cal.reason}).")
        + (f" Gauge: {cal.gauge}." if cal.gauge else ""))
    blocks: list[Any] = [Paragraph(statement, "body" if well and cal.converged else "warning")]
    blocks.append(KeyValues((
        ("RMS leg residual before (mm)", num("calibration/rms_before_mm", cal.rms_residual_before_mm, "mm")),
        ("RMS leg residual after (mm)", num("calibration/rms_after_mm", cal.rms_residual_after_mm, "mm")),
        ("Reduced χ²", num("calibration/chi2_reduced", cal.chi2_reduced, "significant")),
        ("Noise amplification index", num("calibration/noise_amplification", cal.noise_amplification,
                                           "significant")),
    ), "Fit"))
    rows = []
    for p in cal.parameters:
        # value and U rounded together (GUM 7.2.6); without a U the value keeps 5 decimals
        value, u = format_measurement(p.value_mm, 2.0 * p.standard_uncertainty_mm, "mm")
        num.values[f"calibration/{p.name}/value_mm"], num.values[f"calibration/{p.name}/U_mm"] = value, u
        rows.append((p.name, value, u, "yes" if p.identifiable else "no"))
    blocks.append(Table.simple(
        "calibration", "Identified parameter corrections", ("parameter", "value (mm)", "U, k = 2 (mm)",
                                                            "identifiable"),
        rows, "U = 2 × the standard uncertainty from the identification covariance, to two significant "
              "digits and the value to the same decimal place (GUM 7.2.6); n/a where the parameter is not "
              "identifiable on its own (its value is part of a combination)."))
    return Section("calibration", "Kinematic calibration", tuple(blocks), ())
