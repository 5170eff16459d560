"""Warnings the summary opens with and page 1 repeats: a calibration not to be trusted, a diverging loop."""

from __future__ import annotations

import numpy as np

from ._context import Context
from ._sec_refinement import diverged_loops

CONDITION_GUIDANCE = 100.0


def calibration_warnings(ctx: Context) -> list[str]:
    """Return a calibration that did not converge or is ill-conditioned."""
    cal = ctx.inputs.calibration
    if cal is None:
        return []
    out = []
    if not cal.converged:
        out.append(
            f"the kinematic calibration did not converge ({cal.reason or 'no reason recorded'}); "
            "its parameters should not be used"
        )
    if not (np.isfinite(cal.condition_number) and cal.condition_number < CONDITION_GUIDANCE):
        out.append(
            f"the kinematic calibration is ill-conditioned (condition number "
            f"{ctx.num('summary/calibration_condition', cal.condition_number, 'significant')} of the "
            f"estimated parameters, guidance "
            f"< {CONDITION_GUIDANCE:g}): some parameters are poorly determined by these poses"
        )
    return out


def report_warnings(ctx: Context) -> list[str]:
    """Every warning of the summary, in order: calibration first, then diverging refinement loops."""
    return calibration_warnings(ctx) + diverged_loops(ctx)
