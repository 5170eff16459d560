"""The manifest's ``[plan]``: which steps run, and the settings of each.

Each plan's defaults are the library's (one source): :class:`PosePlan` takes
``metrology.PoseOptions``', :class:`ModelPlan` ``models.TrainingOptions``', :class:`ReportPlan`
``reports.ReportSettings``'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from metro import reports
from metro.metrology import PoseOptions
from metro.models import TrainingOptions

from ._toml_table import TomlTable, plain

STEPS: tuple[str, ...] = ("ingest", "pose", "calibrate", "train", "evaluate", "compensate", "refine",
                          "report")
UNCERTAINTY_METHODS: tuple[str, ...] = ("linear", "mc", "none")


@dataclass(frozen=True)
class PosePlan:
    """How poses are derived: uncertainty method, residual gate, Monte Carlo size.

    Attributes
    ----------
    uncertainty : str
        ``linear`` (first order), ``mc`` (Monte Carlo) or ``none``.
    gate_k : float
        Residual gate: flag a frame with a target beyond ``gate_k`` sigma.
    mc_samples : int
        Monte Carlo draws per frame when ``uncertainty = "mc"``.
    seed : int
        Seed of the Monte Carlo draws.
    """

    # the defaults are metrology.PoseOptions' (one source for the CLI, manifests and the API)
    uncertainty: str = PoseOptions.uncertainty
    gate_k: float = PoseOptions.gate_k
    mc_samples: int = PoseOptions.mc_samples
    seed: int = PoseOptions.seed


@dataclass(frozen=True)
class ModelPlan:
    """Which error model to train on the ``train`` runs.

    Attributes
    ----------
    kind : str
        Model name as ``metro train --model`` knows it (``linear``, ``cnn-gru`` ...).
    seed : int
        Training seed.
    options : dict
        Extra configuration passed to the trainer (epochs, window ...).
    """

    kind: str = TrainingOptions.kind
    seed: int = TrainingOptions.seed
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CalibrationPlan:
    """Kinematic calibration of the 42 geometric parameters from the ``train`` runs.

    Attributes
    ----------
    options : dict
        ``kinematics.CalibrationConfig`` fields (``rcond``, ``leg_sigma_mm`` ...).
    validate : bool
        Validate the calibrated robot on the ``test`` runs.
    """

    options: dict[str, Any] = field(default_factory=dict)
    validate: bool = True


@dataclass(frozen=True)
class CompensationPlan:
    """Which compensators to apply to the ``compensate`` runs' commanded trajectories.

    Attributes
    ----------
    methods : tuple of str
        Compensator names (``dual-loop``, ``iterative`` ...).
    options : dict
        Extra options passed to the compensator.
    """

    methods: tuple[str, ...] = ("dual-loop",)
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RefinementPlan:
    """How the next command of each refinement loop is computed (``metro refine``).

    Attributes
    ----------
    gain : float
        Learning gain (0 < gain <= 1 never amplifies the measured error).
    """

    gain: float = 1.0


@dataclass(frozen=True)
class ReportPlan:
    """The campaign report.

    Attributes
    ----------
    title : str or None
        Report title (``None``: ``"Test report: <campaign>"``, as ``metro report`` writes).
    formats : tuple of str
        ``html`` and/or ``pdf``.
    """

    title: str | None = reports.ReportSettings.title
    formats: tuple[str, ...] = reports.ReportSettings.formats


@dataclass(frozen=True)
class ProcessingPlan:
    """What the runner does after ingest and pose.

    Attributes
    ----------
    steps : tuple of str
        The steps to run, in pipeline order (default: all).
    pose : PosePlan
    calibration : CalibrationPlan or None
        ``None``: no kinematic calibration (and no ``calibrated`` compensation).
    model : ModelPlan or None
        ``None``: no model is trained (and nothing is evaluated or compensated).
    compensation : CompensationPlan or None
    refinement : RefinementPlan
        Settings of the ``refine`` step (runs only for runs with ``[runs.refinement]``).
    report : ReportPlan or None
    """

    steps: tuple[str, ...] = STEPS
    pose: PosePlan = field(default_factory=PosePlan)
    calibration: CalibrationPlan | None = None
    model: ModelPlan | None = None
    compensation: CompensationPlan | None = None
    report: ReportPlan | None = None
    refinement: RefinementPlan = field(default_factory=RefinementPlan)


def parse_plan(table: TomlTable) -> ProcessingPlan:
    steps = table.get("steps", list, list(STEPS))
    for step in steps:
        if step not in STEPS:
            table.fail(f"unknown step {step!r} (known: {', '.join(STEPS)})", "steps")
    ordered = tuple(s for s in STEPS if s in steps)

    pose_t = table.table("pose")
    pose = PosePlan(
        uncertainty=pose_t.choice("uncertainty", UNCERTAINTY_METHODS, PosePlan.uncertainty),
        gate_k=pose_t.get("gate_k", float, PosePlan.gate_k),
        mc_samples=pose_t.get("mc_samples", int, PosePlan.mc_samples),
        seed=pose_t.get("seed", int, PosePlan.seed),
    )
    if not pose.gate_k > 0:
        pose_t.fail("must be positive", "gate_k")
    if pose.mc_samples < 10:
        pose_t.fail("must be at least 10", "mc_samples")
    pose_t.finish()

    model: ModelPlan | None = None
    if "model" in table.values:
        model_t = table.table("model")
        model = ModelPlan(kind=model_t.get("kind", str, ModelPlan.kind),
                          seed=model_t.get("seed", int, ModelPlan.seed),
                          options=plain(model_t.get("options", dict, {})))
        model_t.finish()
    else:
        table.seen.add("model")

    calibration: CalibrationPlan | None = None
    if "calibration" in table.values:
        cal_t = table.table("calibration")
        calibration = CalibrationPlan(options=plain(cal_t.get("options", dict, {})),
                                      validate=cal_t.get("validate", bool, CalibrationPlan.validate))
        cal_t.finish()
    else:
        table.seen.add("calibration")

    compensation: CompensationPlan | None = None
    if "compensation" in table.values:
        comp_t = table.table("compensation")
        methods = comp_t.get("methods", (list, str), list(CompensationPlan.methods))
        methods = [methods] if isinstance(methods, str) else methods
        if not methods or not all(isinstance(m, str) and m for m in methods):
            comp_t.fail("expected a non-empty list of method names", "methods")
        needs_calibration = sorted({"calibrated", "calibrated+residual"} & set(methods))
        if needs_calibration and "calibration" not in table.values:
            comp_t.fail(f"{needs_calibration[0]} needs [plan.calibration] (the calibrated robot)", "methods")
        if "calibrated+residual" in methods and "model" not in table.values:
            comp_t.fail("calibrated+residual needs [plan.model] (the kind of its residual model)", "methods")
        compensation = CompensationPlan(methods=tuple(methods),
                                        options=plain(comp_t.get("options", dict, {})))
        comp_t.finish()
    else:
        table.seen.add("compensation")

    refinement = RefinementPlan()
    if "refinement" in table.values:
        ref_t = table.table("refinement")
        refinement = RefinementPlan(gain=ref_t.get("gain", float, RefinementPlan.gain))
        if not (refinement.gain > 0 and refinement.gain < float("inf")):
            ref_t.fail(f"expected a positive number, got {refinement.gain}", "gain")
        ref_t.finish()
    else:
        table.seen.add("refinement")

    report: ReportPlan | None = None
    if "report" in table.values:
        report_t = table.table("report")
        formats = report_t.get("formats", list, list(ReportPlan.formats))
        for fmt in formats:
            if fmt not in reports.FORMATS:
                report_t.fail(f"unknown format {fmt!r} (known: html, pdf)", "formats")
        if not formats:
            report_t.fail("empty list", "formats")
        report = ReportPlan(title=report_t.get("title", str, ReportPlan.title),
                            formats=tuple(dict.fromkeys(formats)))
        report_t.finish()
    else:
        table.seen.add("report")
    table.finish()
    if calibration is None:
        ordered = tuple(s for s in ordered if s != "calibrate")
    if model is None:
        ordered = tuple(s for s in ordered if s not in ("train", "evaluate", "compensate"))
    if compensation is None:
        ordered = tuple(s for s in ordered if s != "compensate")
    if report is None:
        ordered = tuple(s for s in ordered if s != "report")
    return ProcessingPlan(steps=ordered, pose=pose, calibration=calibration, model=model,
                          compensation=compensation, report=report, refinement=refinement)
