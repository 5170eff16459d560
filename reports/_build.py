"""Build the report model from a campaign's data.

:func:`build_report_from_inputs` turns :class:`reports.ReportInputs` into a
:class:`reports.Report`: certificate → summary → method → uncertainty → error
models (predictions) → compensation (measured) → closed-loop refinement
(measured, when the campaign holds a loop) → calibration, then the
appendices (details per run, provenance).  The sections live in ``_sec_*.py``;
what they share is computed once in :class:`reports._context.Context`.
"""

from __future__ import annotations

import datetime as _dt
import json

from metro.core import software_version

from ._assess import assessments
from ._characteristics import characteristics
from ._context import Context
from ._dcc_model import dcc_record
from ._inputs import ReportInputs
from ._model import Report
from ._sec_certificate import certificate, certificate_fields, certificate_number, robot_toml_of
from ._sec_method import budget, method
from ._sec_models import calibration, compensation, models
from ._sec_refinement import refinement
from ._sec_runs import provenance, run_details
from ._sec_summary import summary
from ._settings import ReportSettings
from ._spec import Specification
from ._warnings import report_warnings


def specification_of(inputs: ReportInputs, spec: Specification | None = None) -> Specification:
    """Return the specification to decide against.

    The one given (``--spec``), else the campaign metadata's ``specification``
    (``metro annotate --spec``), else the robot TOML's ``[specification]`` table.
    """
    if spec is not None:
        return spec
    stored = inputs.metadata.get("specification")
    if isinstance(stored, str) and stored.strip():
        try:
            stored = json.loads(stored)
        except json.JSONDecodeError:
            stored = None
    if isinstance(stored, dict) and stored:
        source = str(stored.pop("source", "") or "campaign metadata")
        return Specification.from_mapping(stored, source)
    return Specification.from_robot_toml(robot_toml_of(inputs), "robot description")


def build_report_from_inputs(inputs: ReportInputs, title: str | None = ReportSettings.title,
                             created_utc: str | None = None,
                             spec: Specification | None = None) -> Report:
    """Build the report model from in-memory campaign data.

    Parameters
    ----------
    inputs : ReportInputs
    title : str, optional
        Defaults to :attr:`ReportSettings.title` ("Test report: <campaign>").
    created_utc : str, optional
        Timestamp printed on the certificate (default: now), ``YYYY-MM-DD HH:MM UTC``.
    spec : Specification, optional
        Limits to decide against (default: the campaign's or the robot's, see
        :func:`specification_of`).

    Returns
    -------
    Report
    """
    created = created_utc or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    ctx = Context(inputs, specification_of(inputs, spec))
    results = characteristics(ctx)
    rows = assessments(ctx, results)
    cert, continued = certificate(ctx, results, rows)
    sections = tuple(s for s in (
        cert,
        continued,
        summary(ctx, results),
        method(ctx),
        budget(ctx, results),
        models(ctx),
        compensation(ctx),
        refinement(ctx),
        calibration(ctx),
        run_details(ctx),
        provenance(ctx, created),
    ) if s is not None)
    verdict = next((b.text for b in cert.blocks if getattr(b, "style", "") == "verdict"), "")
    campaign = str(inputs.metadata.get("campaign", ""))
    names = [r.name for r in inputs.runs]
    kind = "single-run report" if len(names) == 1 else f"campaign report, {len(names)} runs"
    fields = certificate_fields(ctx)
    return Report(title=ReportSettings(title=title).title_for(campaign),
                  subtitle=f"{kind} · metro {software_version()}", sections=sections,
                  numbers=dict(ctx.num.values), created_utc=created,
                  certificate_number=certificate_number(ctx), draft=fields["reviewer"] == "not stated",
                  assessments=tuple(rows), fields=fields, warnings=tuple(report_warnings(ctx)),
                  dcc=dcc_record(ctx, results, created, verdict))
