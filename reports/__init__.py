"""Test reports a calibration lab signs: PDF and HTML from one report model (docs/reports.md).

``build_report(campaign.h5, runs=None, model=None, title=None, spec=None)`` reads
a campaign and returns a :class:`Report`: a certificate (page 1), summary,
method, uncertainty budget, error models (predictions), compensation (measured),
calibration, and the appendices (details per run, provenance), every number
formatted by :func:`format_value` (a value with its U by :func:`format_measurement`,
GUM 7.2.6); page 1's results are :attr:`Report.assessments`; ``write_report(report, out)`` renders it to
``out.html`` and ``out.pdf``.  ``path_performance`` and ``pose_performance``
give the ISO 9283 characteristics, :class:`Specification` and :func:`decide`
the conformity decision.  Beside the PDF, ``write_report`` writes the Digital
Calibration Certificate ``out.dcc.xml`` (:func:`write_dcc`, PTB DCC 3.2.0, validated
against the vendored schema); :func:`read_dcc` reads and checks any DCC.

>>> from metro.reports import build_report_from_inputs, example_inputs
>>> report = build_report_from_inputs(example_inputs(n_runs=1, with_model=False))
>>> [s.key for s in report.sections][:3]
['certificate', 'summary', 'method']
"""

from ._build import build_report_from_inputs, specification_of
from ._campaign import inputs_from_campaign
from ._characteristics import Contribution, Result, characteristics
from ._context import Context
from ._dcc import DccError, DccMissing, check_signing, dcc_bytes, write_dcc
from ._dcc_model import PERFORMANCE_LOCATIONS, DccRecord, DccResult
from ._dcc_read import DccReading, DccRow, format_dsi_unit, read_dcc
from ._dcc_schema import SCHEMA_VERSION as DCC_SCHEMA_VERSION
from ._example import example_inputs, example_run
from ._exceptions import ReportError
from ._figures import DRAWERS, STYLE
from ._format import format_measurement, format_value
from ._html import render_html, write_html
from ._inputs import (
    CalibrationInput,
    CalibrationParameter,
    CompensationPair,
    PredictedCompensation,
    ReportInputs,
    RunInput,
    SourceFile,
)
from ._iso9283 import (
    PathPerformance,
    PosePerformance,
    estimate_period,
    is_pose_test,
    path_performance,
    pose_performance,
)
from ._metrics import ErrorStatistics
from ._model import (
    DRAFT_MARK,
    NOT_ASSESSED,
    NOT_STATED,
    Assessment,
    Columns,
    Figure,
    HeaderCell,
    KeyValues,
    Paragraph,
    Report,
    Section,
    Table,
)
from ._pdf import render_pdf
from ._settings import FORMATS, ReportSettings
from ._spec import CHARACTERISTICS, FAIL, NOT_PROVEN, PASS, RULES, Decision, Specification, decide
from ._write import build_report, write_report

__all__ = [
    "CHARACTERISTICS",
    "DRAFT_MARK",
    "NOT_ASSESSED",
    "NOT_STATED",
    "Assessment",
    "Columns",
    "format_measurement",
    "DRAWERS",
    "FAIL",
    "NOT_PROVEN",
    "PASS",
    "RULES",
    "Context",
    "Contribution",
    "DCC_SCHEMA_VERSION",
    "DccError",
    "DccMissing",
    "DccReading",
    "DccRecord",
    "DccResult",
    "DccRow",
    "PERFORMANCE_LOCATIONS",
    "check_signing",
    "dcc_bytes",
    "format_dsi_unit",
    "read_dcc",
    "write_dcc",
    "Decision",
    "PosePerformance",
    "Result",
    "Specification",
    "characteristics",
    "specification_of",
    "decide",
    "is_pose_test",
    "pose_performance",
    "FORMATS",
    "ReportSettings",
    "STYLE",
    "CalibrationInput",
    "CalibrationParameter",
    "CompensationPair",
    "ErrorStatistics",
    "Figure",
    "HeaderCell",
    "KeyValues",
    "Paragraph",
    "PathPerformance",
    "PredictedCompensation",
    "Report",
    "ReportError",
    "ReportInputs",
    "RunInput",
    "Section",
    "SourceFile",
    "Table",
    "build_report",
    "build_report_from_inputs",
    "estimate_period",
    "example_inputs",
    "example_run",
    "format_value",
    "inputs_from_campaign",
    "path_performance",
    "render_html",
    "render_pdf",
    "write_html",
    "write_report",
]
