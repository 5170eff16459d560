"""The campaign manifest: a TOML file that names everything a campaign run needs.

The format is documented in docs/campaigns.md.  Loading validates the whole file
and fails with one :class:`BatchError` line that names the file and the key
(``runs[2].role``, ``plan.model.kind`` ...).  Paths in the manifest are relative
to the manifest's folder.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from metro import reports
from metro.metrology import InstrumentModel, PoseOptions
from metro.models import TrainingOptions

from ._exceptions import BatchError

MANIFEST_SCHEMA = "metro-campaign-manifest"
MANIFEST_VERSION = 1

ROLES: tuple[str, ...] = ("train", "test", "compensate")
STEPS: tuple[str, ...] = ("ingest", "pose", "calibrate", "train", "evaluate", "compensate", "refine",
                          "report")
UNCERTAINTY_METHODS: tuple[str, ...] = ("linear", "mc", "none")
INTERPRETATIONS: tuple[str, ...] = ("standard", "bound")
_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_ALIGN = re.compile(r"^(shared-clock|xcorr|offset=[-+]?[0-9.]+(e[-+]?[0-9]+)?)$")


class _Table:
    """A TOML table being validated: remembers its key path and rejects unknown keys."""

    def __init__(self, source: Path, key: str, value: object) -> None:
        self.source = source
        self.key = key
        if not isinstance(value, dict):
            self.fail(f"expected a table, got {type(value).__name__}")
        self.values: dict[str, Any] = dict(value)
        self.seen: set[str] = set()

    def where(self, name: str | None = None) -> str:
        if name is None:
            return self.key or "(top level)"
        return f"{self.key}.{name}" if self.key else name

    def fail(self, message: str, name: str | None = None) -> None:
        raise BatchError(f"{self.source}: {self.where(name)}: {message}")

    def get(self, name: str, kind: type | tuple[type, ...], default: object = None,
            required: bool = False) -> Any:
        self.seen.add(name)
        if name not in self.values:
            if required:
                self.fail("missing (required)", name)
            return default
        value = self.values[name]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and kind is not bool and bool not in (
                kind if isinstance(kind, tuple) else (kind,)):
            self.fail(f"expected {_kind_name(kind)}, got a boolean", name)
        if not isinstance(value, kind):
            self.fail(f"expected {_kind_name(kind)}, got {type(value).__name__}", name)
        return value

    def choice(self, name: str, choices: tuple[str, ...], default: str | None = None,
               required: bool = False) -> str | None:
        value = self.get(name, str, default, required)
        if value is not None and value not in choices:
            self.fail(f"expected one of {', '.join(choices)}, got {value!r}", name)
        return value

    def table(self, name: str, required: bool = False) -> _Table:
        value = self.get(name, dict, {}, required)
        return _Table(self.source, self.where(name), value)

    def path(self, name: str, base: Path, required: bool = False) -> Path | None:
        value = self.get(name, str, None, required)
        if value is None:
            return None
        if not value.strip():
            self.fail("empty path", name)
        return (base / value).resolve() if not Path(value).is_absolute() else Path(value)

    def finish(self) -> None:
        unknown = sorted(set(self.values) - self.seen)
        if unknown:
            self.fail(f"unknown key(s) {', '.join(unknown)}", unknown[0] if len(unknown) == 1 else None)


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", int: "an integer", float: "a number", bool: "true or false",
             dict: "a table", list: "an array"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _plain(value: object) -> object:
    """Make a TOML value JSON-serialisable (TOML dates become ISO strings)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)


@dataclass(frozen=True)
class CampaignInfo:
    """Who measured what, where: copied into the campaign HDF5 metadata.

    Attributes
    ----------
    name : str
        Campaign name.
    operator, lab, description, date : str
        Free text; empty when not given.
    """

    name: str
    operator: str = ""
    lab: str = ""
    description: str = ""
    date: str = ""


@dataclass(frozen=True)
class InstrumentSpec:
    """The measuring instrument and the uncertainty assumption applied to its targets.

    Attributes
    ----------
    name : str
        Instrument name (e.g. ``"AICON MoveInspect XR"``).
    constant_mm, per_metre_mm : float
        Specification ``constant_mm + per_metre_mm * distance_m`` per coordinate.
    interpretation : str
        ``"standard"``: the figure is a standard uncertainty; ``"bound"``: a bound of a
        rectangular distribution, so ``u = figure / sqrt(3)`` (METHODS.md section 2).
    use_export_sigmas : bool
        Use per-target sigmas from the export when present (default true).
    """

    # the defaults are the library's own (one source: metrology.InstrumentModel, PoseOptions)
    name: str = InstrumentModel.name
    constant_mm: float = InstrumentModel.constant_mm
    per_metre_mm: float = InstrumentModel.per_metre_mm
    interpretation: str = InstrumentModel.kind
    use_export_sigmas: bool = PoseOptions.use_export_sigmas

    def as_dict(self) -> dict[str, Any]:
        """Return the assumption as a JSON-serialisable mapping (stored with the campaign)."""
        return {"instrument": self.name, "constant_mm": self.constant_mm,
                "per_metre_mm": self.per_metre_mm, "interpretation": self.interpretation,
                "use_export_sigmas": self.use_export_sigmas}


@dataclass(frozen=True)
class RefinementSpec:
    """A run that executed iteration ``iteration`` of an iterative-learning loop.

    Attributes
    ----------
    desired : Path
        The desired trajectory CSV (iteration 0 is this trajectory itself).
    iteration : int
        Iteration of the command the run executed (its ``commands``), >= 0.
    name : str
        Name of the loop (``/refinement/<name>`` in the campaign); default: the desired
        file's stem.
    """

    desired: Path
    iteration: int
    name: str


@dataclass(frozen=True)
class RunSpec:
    """One measured run of the campaign.

    Attributes
    ----------
    name : str
        Run name (the group name in the campaign HDF5).
    files : tuple of Path
        Export files (or one folder of per-epoch files).
    roles : tuple of str
        Any of ``train``, ``test``, ``compensate``; empty: ingested and posed only.
    format : str or None
        Reader name; ``None`` = auto-detect.
    format_options : dict
        Reader options (``units``, ``columns``, ``rate_hz`` ...).
    commands : Path or None
        Commanded trajectory (pose CSV).
    truth : Path or None
        Ground-truth poses (pose CSV) of a simulated run.
    trajectory : dict
        Description of the commanded motion (``kind``, ``amplitude_mm``, ``frequency_hz`` ...),
        stored as run attributes.
    options : dict
        Per-run processing options: ``align`` (``shared-clock`` | ``xcorr`` | ``offset=S``).
    compensated_from : str or None
        This run executed a compensated command of the named run: its ``commands`` are
        that run's desired trajectory, so its error is the accuracy achieved after
        compensation.
    compensation_method : str or None
        The compensator that made the command (with ``compensated_from``).
    refinement : RefinementSpec or None
        This run executed an iteration of a refinement loop (``[runs.refinement]``); its
        ``commands`` are the command executed, scored against ``refinement.desired``.
    platform_body : str or None
        The export holds the instrument's body poses (a 6-DoF export): this body's pose
        is the run's measured pose, as ``metro ingest`` takes it; no targets are fitted.
    base_body : str or None
        With ``platform_body``: the body fixed to the base, so the poses are
        ``platform2base`` (else ``platform2instrument``).
    """

    name: str
    files: tuple[Path, ...]
    roles: tuple[str, ...] = ()
    format: str | None = None
    format_options: dict[str, Any] = field(default_factory=dict)
    commands: Path | None = None
    truth: Path | None = None
    trajectory: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    compensated_from: str | None = None
    compensation_method: str | None = None
    refinement: RefinementSpec | None = None
    platform_body: str | None = None
    base_body: str | None = None

    def has_role(self, role: str) -> bool:
        """Return whether the run plays ``role``."""
        return role in self.roles

    @property
    def align(self) -> str:
        """Clock alignment of commands and measurement (default ``shared-clock``)."""
        return str(self.options.get("align", "shared-clock"))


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


@dataclass(frozen=True)
class Manifest:
    """A validated campaign manifest.

    Attributes
    ----------
    path : Path
        The manifest file (paths inside it are resolved against its folder).
    campaign : CampaignInfo
    robot : Path or None
        Robot description TOML.
    layout : Path or None
        Target layout TOML (base and platform target ids and nominal positions).
    instrument : InstrumentSpec
    runs : tuple of RunSpec
    plan : ProcessingPlan
    certificate : dict
        ``[certificate]``: metadata the report's certificate prints (reviewer,
        robot_serial, instrument_serial, instrument_certificate, temperature_c, ...; the fields
        of ``metro annotate``).
    specification : dict
        ``[specification]``: limits named after ISO 9283 characteristics
        (``AT_p_mm = 0.1``...) and an optional ``decision_rule``.
    """

    path: Path
    campaign: CampaignInfo
    robot: Path | None
    layout: Path | None
    instrument: InstrumentSpec
    runs: tuple[RunSpec, ...]
    plan: ProcessingPlan
    certificate: dict[str, Any] = field(default_factory=dict)
    specification: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_toml(cls, path: str | Path) -> Manifest:
        """Load and validate a manifest file.

        Parameters
        ----------
        path : str or Path
            The manifest TOML.

        Returns
        -------
        Manifest

        Raises
        ------
        BatchError
            One line naming the file and the key at fault.
        """
        path = Path(path).resolve()
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise BatchError(f"{path}: no such manifest file") from None
        except IsADirectoryError:
            raise BatchError(f"{path}: is a folder, expected a manifest TOML file") from None
        except UnicodeDecodeError:
            raise BatchError(f"{path}: not UTF-8 text") from None
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise BatchError(f"{path}: not valid TOML ({exc})") from None
        except RecursionError:
            raise BatchError(f"{path}: not a manifest (arrays or tables nested too deeply)") from None
        return cls.from_dict(doc, path)

    @classmethod
    def from_dict(cls, doc: dict[str, Any], path: str | Path) -> Manifest:
        """Validate a parsed manifest mapping.

        Parameters
        ----------
        doc : dict
            The parsed TOML document.
        path : str or Path
            Where the manifest lives (for messages and relative paths).

        Returns
        -------
        Manifest
        """
        path = Path(path).resolve()
        base = path.parent
        top = _Table(path, "", doc)
        schema = top.get("schema", str, MANIFEST_SCHEMA)
        if schema != MANIFEST_SCHEMA:
            top.fail(f"expected {MANIFEST_SCHEMA!r}, got {schema!r}", "schema")
        version = top.get("version", int, MANIFEST_VERSION)
        if version != MANIFEST_VERSION:
            top.fail(f"unsupported manifest version {version} (this metro reads version "
                     f"{MANIFEST_VERSION})", "version")

        info_t = top.table("campaign", required=True)
        info = CampaignInfo(
            name=info_t.get("name", str, required=True),
            operator=info_t.get("operator", str, ""),
            lab=info_t.get("lab", str, ""),
            description=info_t.get("description", str, ""),
            date=str(info_t.get("date", (str, object), "")),
        )
        if not info.name.strip():
            info_t.fail("empty", "name")
        if not _RUN_NAME.fullmatch(info.name):  # the default output folder is out/<name>: a name, not a path
            info_t.fail(f"invalid campaign name {info.name!r} (a name, not a path: letters, digits, '_', "
                        f"'.', '-'; no leading punctuation)", "name")
        info_t.finish()

        robot_t = top.table("robot")
        robot = robot_t.path("file", base)
        robot_t.finish()
        layout_t = top.table("layout")
        layout = layout_t.path("file", base)
        layout_t.finish()

        inst_t = top.table("instrument")
        unc_t = inst_t.table("uncertainty")
        instrument = InstrumentSpec(
            name=inst_t.get("name", str, InstrumentSpec.name),
            constant_mm=unc_t.get("constant_mm", float, InstrumentSpec.constant_mm),
            per_metre_mm=unc_t.get("per_metre_mm", float, InstrumentSpec.per_metre_mm),
            interpretation=unc_t.choice("interpretation", INTERPRETATIONS, InstrumentSpec.interpretation),
            use_export_sigmas=unc_t.get("use_export_sigmas", bool, InstrumentSpec.use_export_sigmas),
        )
        for name in ("constant_mm", "per_metre_mm"):
            if not getattr(instrument, name) >= 0.0:
                unc_t.fail("must be a non-negative number", name)
        unc_t.finish()
        inst_t.finish()

        certificate = _certificate(top.table("certificate"))
        specification = _specification(top.table("specification"), path)

        defaults_t = top.table("defaults")
        defaults = {
            "format": defaults_t.get("format", str),
            "format_options": defaults_t.get("format_options", dict, {}),
            "options": defaults_t.get("options", dict, {}),
        }
        defaults_t.finish()

        plan = _plan(top.table("plan"))

        raw_runs = top.get("runs", list, required=True)
        if not raw_runs:
            top.fail("no runs listed (add [[runs]] tables)", "runs")
        runs = tuple(_run(_Table(path, f"runs[{i}]", item), base, defaults)
                     for i, item in enumerate(raw_runs))
        seen: dict[str, int] = {}
        for i, run in enumerate(runs):
            if run.name in seen:
                raise BatchError(f"{path}: runs[{i}].name: duplicate run name {run.name!r} "
                                    f"(also runs[{seen[run.name]}])")
            seen[run.name] = i
        for i, run in enumerate(runs):
            source = run.compensated_from
            if source is not None and (source not in seen or source == run.name):
                raise BatchError(f"{path}: runs[{i}].compensated_from: {source!r} is not another "
                                    f"run of this manifest")
        if not any(r.refinement is not None for r in runs):  # no loop declared: nothing to refine
            plan = dataclasses.replace(plan, steps=tuple(s for s in plan.steps if s != "refine"))
        loops: dict[tuple[str, int], int] = {}
        for i, run in enumerate(runs):
            ref = run.refinement
            if ref is None:
                continue
            key = (ref.name, ref.iteration)
            if key in loops:
                raise BatchError(f"{path}: runs[{i}].refinement: iteration {ref.iteration} of "
                                    f"{ref.name!r} is also declared by runs[{loops[key]}]")
            loops[key] = i
        for i, run in enumerate(runs):
            ref = run.refinement
            if ref is not None and any(r.refinement is not None and r.refinement.name == ref.name
                                       and r.refinement.desired != ref.desired for r in runs):
                raise BatchError(f"{path}: runs[{i}].refinement.desired: loop {ref.name!r} is declared "
                                    "with different desired trajectories")
        top.finish()

        if plan.calibration is not None:
            if robot is None:
                raise BatchError(f"{path}: plan.calibration: needs robot.file (the nominal robot "
                                    f"to calibrate)")
            if not any(r.has_role("train") for r in runs):
                raise BatchError(f"{path}: plan.calibration: no run has role 'train' (the runs "
                                    f"the calibration identifies from)")
        wants_model = plan.model is not None and "train" in plan.steps
        if wants_model and not any(r.has_role("train") for r in runs):
            raise BatchError(f"{path}: runs: plan.model is set but no run has role 'train' "
                                f"(set role = \"train\" on some runs, or remove [plan.model])")
        return cls(path=path, campaign=info, robot=robot, layout=layout,
                   instrument=instrument, runs=runs, plan=plan, certificate=certificate,
                   specification=specification)

    # ------------------------------------------------------------------ queries
    def run(self, name: str) -> RunSpec:
        """Return the run called ``name``.

        Parameters
        ----------
        name : str

        Returns
        -------
        RunSpec
        """
        for run in self.runs:
            if run.name == name:
                return run
        raise BatchError(f"{self.path}: no run named {name!r}")

    def runs_with_role(self, role: str) -> tuple[RunSpec, ...]:
        """Return the runs that play ``role`` (``train``, ``test`` or ``compensate``)."""
        return tuple(r for r in self.runs if r.has_role(role))

    def missing_files(self) -> list[str]:
        """List the referenced files that do not exist, each as ``key: path``.

        Returns
        -------
        list of str
            Empty when every file is present.
        """
        problems = []
        for key, file in (("robot.file", self.robot), ("layout.file", self.layout)):
            if file is not None and not file.exists():
                problems.append(f"{key}: {file}")
        for i, run in enumerate(self.runs):
            for j, file in enumerate(run.files):
                if not file.exists():
                    problems.append(f"runs[{i}].files[{j}] ({run.name}): {file}")
            for key in ("commands", "truth"):
                file = getattr(run, key)
                if file is not None and not file.exists():
                    problems.append(f"runs[{i}].{key} ({run.name}): {file}")
            if run.refinement is not None and not run.refinement.desired.exists():
                problems.append(f"runs[{i}].refinement.desired ({run.name}): {run.refinement.desired}")
        return problems

    def metadata(self) -> dict[str, Any]:
        """Return the campaign metadata in the campaign HDF5's ``/metadata`` layout."""
        return {
            "campaign": self.campaign.name,
            "operator": self.campaign.operator,
            "lab": self.campaign.lab,
            "description": self.campaign.description,
            "date": self.campaign.date,
            "instrument": self.instrument.name,
            "uncertainty_assumption": json.dumps(self.instrument.as_dict(), sort_keys=True),
            **self.certificate,
            **({"specification": json.dumps({**self.specification, "source": "campaign manifest"},
                                            sort_keys=True)} if self.specification else {}),
        }


def _certificate(table: _Table) -> dict[str, Any]:
    """``[certificate]``: checked like ``metro annotate``'s options."""
    from metro import metrology, workflows

    for name in table.values:
        table.seen.add(name)
        if workflows.RENAMED_FIELDS.get(name, name) not in workflows.ANNOTATION_FIELDS:
            table.fail(f"unknown key (known: {', '.join(workflows.ANNOTATION_FIELDS)})", name)
    try:
        return workflows.check_annotations(table.values)
    except metrology.MetrologyError as exc:
        table.fail(str(exc))
    return {}


def _specification(table: _Table, path: Path) -> dict[str, Any]:
    """``[specification]``: limits checked by ``reports.Specification``."""
    from metro import reports

    table.seen.update(table.values)
    if not table.values:
        return {}
    try:
        spec = reports.Specification.from_mapping(table.values, f"{path}: specification")
    except reports.ReportError as exc:
        raise BatchError(str(exc)) from None
    return {**spec.limits, "decision_rule": spec.rule}


def _run(table: _Table, base: Path, defaults: dict[str, Any]) -> RunSpec:
    name = table.get("name", str, required=True)
    if not _RUN_NAME.fullmatch(name):  # fullmatch: '$' would let a trailing newline through
        table.fail(f"invalid run name {name!r} (letters, digits, '_', '.', '-'; no leading "
                   f"punctuation)", "name")
    raw_files = table.get("files", (list, str), required=True)
    if isinstance(raw_files, str):
        raw_files = [raw_files]
    if not raw_files:
        table.fail("empty list of export files", "files")
    files = []
    for j, item in enumerate(raw_files):
        if not isinstance(item, str) or not item.strip():
            table.fail("expected a non-empty path string", f"files[{j}]")
        files.append((base / item).resolve() if not Path(item).is_absolute() else Path(item))
    raw_roles = table.get("role", (str, list), [])
    roles = [raw_roles] if isinstance(raw_roles, str) else list(raw_roles)
    for role in roles:
        if role not in ROLES:
            table.fail(f"expected one of {', '.join(ROLES)}, got {role!r}", "role")
    if "train" in roles and "test" in roles:
        table.fail("a run cannot be both 'train' and 'test' (the split is by run)", "role")
    fmt = table.get("format", str, defaults["format"])
    format_options = {**defaults["format_options"], **table.get("format_options", dict, {})}
    options = {**defaults["options"], **table.get("options", dict, {})}
    unknown = sorted(set(options) - {"align"})
    if unknown:
        table.fail(f"unknown option(s) {', '.join(unknown)} (known: align)", "options")
    align = str(options.get("align", "shared-clock"))
    if not _ALIGN.match(align):
        table.fail(f"expected shared-clock, xcorr or offset=SECONDS, got {align!r}",
                   "options.align")
    trajectory = table.get("trajectory", dict, {})
    compensated_from = table.get("compensated_from", str)
    compensation_method = table.get("compensation_method", str)
    if compensation_method is not None and compensated_from is None:
        table.fail("needs compensated_from (the run whose command was compensated)",
                   "compensation_method")
    if compensated_from is not None and "train" in roles:
        table.fail("a run measured with a compensated command cannot train the model", "role")
    refinement = None
    if "refinement" in table.values:
        ref_t = table.table("refinement")
        desired = ref_t.path("desired", base, required=True)
        iteration = ref_t.get("iteration", int, required=True)
        if iteration < 0:
            ref_t.fail(f"expected an integer >= 0, got {iteration}", "iteration")
        loop = ref_t.get("name", str, re.sub(r"[^A-Za-z0-9_.-]+", "_", desired.stem).strip("_.") or "desired")
        if not _RUN_NAME.match(loop):
            ref_t.fail(f"invalid loop name {loop!r} (letters, digits, '_', '.', '-')", "name")
        ref_t.finish()
        if compensated_from is not None:
            table.fail("a run is either compensated_from a run or an iteration of a refinement, not both",
                       "refinement")
        if "train" in roles:
            table.fail("a run executing a refined command cannot train the model", "role")
        refinement = RefinementSpec(desired=desired, iteration=iteration, name=loop)
    else:
        table.seen.add("refinement")
    platform_body = table.get("platform_body", str)
    base_body = table.get("base_body", str)
    for key, body in (("platform_body", platform_body), ("base_body", base_body)):
        if body is not None and not body.strip():
            table.fail("expected a body name of the export", key)
    if base_body is not None and platform_body is None:
        table.fail("applies with platform_body only (the body whose pose is the platform's)", "base_body")
    if base_body is not None and base_body == platform_body:
        table.fail(f"the platform and base body are both {base_body!r}", "base_body")
    commands = table.path("commands", base)
    if commands is None and (roles or compensated_from is not None or refinement is not None):
        why = (f"role {roles[0]!r}" if roles else "compensated_from" if compensated_from is not None
               else "refinement (the command the run executed)")
        table.fail(f"missing: {why} needs the commanded trajectory (pose errors are measured - "
                   f"commanded)", "commands")
    spec = RunSpec(
        name=name,
        files=tuple(files),
        roles=tuple(dict.fromkeys(roles)),
        format=fmt,
        format_options=_plain(format_options),
        commands=commands,
        truth=table.path("truth", base),
        trajectory=_plain(trajectory),
        options=_plain(options),
        compensated_from=compensated_from,
        compensation_method=compensation_method,
        refinement=refinement,
        platform_body=platform_body,
        base_body=base_body,
    )
    table.finish()
    return spec


def _plan(table: _Table) -> ProcessingPlan:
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
                          options=_plain(model_t.get("options", dict, {})))
        model_t.finish()
    else:
        table.seen.add("model")

    calibration: CalibrationPlan | None = None
    if "calibration" in table.values:
        cal_t = table.table("calibration")
        calibration = CalibrationPlan(options=_plain(cal_t.get("options", dict, {})),
                                      validate=cal_t.get("validate", bool, True))
        cal_t.finish()
    else:
        table.seen.add("calibration")

    compensation: CompensationPlan | None = None
    if "compensation" in table.values:
        comp_t = table.table("compensation")
        methods = comp_t.get("methods", (list, str), ["dual-loop"])
        methods = [methods] if isinstance(methods, str) else methods
        if not methods or not all(isinstance(m, str) and m for m in methods):
            comp_t.fail("expected a non-empty list of method names", "methods")
        needs_calibration = sorted({"calibrated", "calibrated+residual"} & set(methods))
        if needs_calibration and "calibration" not in table.values:
            comp_t.fail(f"{needs_calibration[0]} needs [plan.calibration] (the calibrated robot)", "methods")
        if "calibrated+residual" in methods and "model" not in table.values:
            comp_t.fail("calibrated+residual needs [plan.model] (the kind of its residual model)", "methods")
        compensation = CompensationPlan(methods=tuple(methods),
                                        options=_plain(comp_t.get("options", dict, {})))
        comp_t.finish()
    else:
        table.seen.add("compensation")

    refinement = RefinementPlan()
    if "refinement" in table.values:
        ref_t = table.table("refinement")
        refinement = RefinementPlan(gain=ref_t.get("gain", float, 1.0))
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
