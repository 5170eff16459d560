"""The campaign manifest: a TOML file that names everything a campaign run needs.

The format is documented in docs/campaigns.md.  Loading validates the whole file
and fails with one :class:`BatchError` line that names the file and the key
(``runs[2].role``, ``plan.model.kind`` ...).  Paths in the manifest are relative
to the manifest's folder.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from metro import metrology, reports, workflows
from metro.metrology import InstrumentModel, PoseOptions

from ._exceptions import BatchError
from ._plan import ProcessingPlan, parse_plan
from ._run_spec import RUN_NAME, RunSpec, parse_run
from ._toml_table import TomlTable

MANIFEST_SCHEMA = "metro-campaign-manifest"
MANIFEST_VERSION = 1

INTERPRETATIONS: tuple[str, ...] = ("standard", "bound")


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
        top = TomlTable(path, "", doc)
        schema = top.get("schema", str, MANIFEST_SCHEMA)
        if schema != MANIFEST_SCHEMA:
            top.fail(f"expected {MANIFEST_SCHEMA!r}, got {schema!r}", "schema")
        version = top.get("version", int, MANIFEST_VERSION)
        if version != MANIFEST_VERSION:
            top.fail(f"unsupported manifest version {version} (this metro reads version "
                     f"{MANIFEST_VERSION})", "version")
        info = _campaign_info(top.table("campaign", required=True))
        robot_t = top.table("robot")
        robot = robot_t.path("file", base)
        robot_t.finish()
        layout_t = top.table("layout")
        layout = layout_t.path("file", base)
        layout_t.finish()
        instrument = _instrument(top.table("instrument"))
        certificate = _certificate(top.table("certificate"))
        specification = _specification(top.table("specification"), path)
        defaults = _run_defaults(top.table("defaults"))
        plan = parse_plan(top.table("plan"))
        runs = _runs(top, base, defaults)
        if not any(r.refinement is not None for r in runs):  # no loop declared: nothing to refine
            plan = dataclasses.replace(plan, steps=tuple(s for s in plan.steps if s != "refine"))
        top.finish()
        _check_plan_inputs(path, plan, robot, runs)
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


def _certificate(table: TomlTable) -> dict[str, Any]:
    """``[certificate]``: checked like ``metro annotate``'s options."""
    for name in table.values:
        table.seen.add(name)
        if workflows.RENAMED_FIELDS.get(name, name) not in workflows.ANNOTATION_FIELDS:
            table.fail(f"unknown key (known: {', '.join(workflows.ANNOTATION_FIELDS)})", name)
    try:
        return workflows.check_annotations(table.values)
    except metrology.MetrologyError as exc:
        table.fail(str(exc))
    return {}


def _specification(table: TomlTable, path: Path) -> dict[str, Any]:
    """``[specification]``: limits checked by ``reports.Specification``."""
    table.seen.update(table.values)
    if not table.values:
        return {}
    try:
        spec = reports.Specification.from_mapping(table.values, f"{path}: specification")
    except reports.ReportError as exc:
        raise BatchError(str(exc)) from None
    return {**spec.limits, "decision_rule": spec.rule}


def _campaign_info(table: TomlTable) -> CampaignInfo:
    """``[campaign]``: the name (it names the default output folder) and free-text fields."""
    info = CampaignInfo(
        name=table.get("name", str, required=True),
        operator=table.get("operator", str, ""),
        lab=table.get("lab", str, ""),
        description=table.get("description", str, ""),
        date=str(table.get("date", (str, object), "")),
    )
    if not info.name.strip():
        table.fail("empty", "name")
    if not RUN_NAME.fullmatch(info.name):  # the default output folder is out/<name>: a name, not a path
        table.fail(f"invalid campaign name {info.name!r} (a name, not a path: letters, digits, '_', "
                   f"'.', '-'; no leading punctuation)", "name")
    table.finish()
    return info


def _instrument(table: TomlTable) -> InstrumentSpec:
    """``[instrument]`` and its ``[instrument.uncertainty]`` (the library's defaults where not given)."""
    unc_t = table.table("uncertainty")
    instrument = InstrumentSpec(
        name=table.get("name", str, InstrumentSpec.name),
        constant_mm=unc_t.get("constant_mm", float, InstrumentSpec.constant_mm),
        per_metre_mm=unc_t.get("per_metre_mm", float, InstrumentSpec.per_metre_mm),
        interpretation=unc_t.choice("interpretation", INTERPRETATIONS, InstrumentSpec.interpretation),
        use_export_sigmas=unc_t.get("use_export_sigmas", bool, InstrumentSpec.use_export_sigmas),
    )
    for name in ("constant_mm", "per_metre_mm"):
        if not getattr(instrument, name) >= 0.0:
            unc_t.fail("must be a non-negative number", name)
    unc_t.finish()
    table.finish()
    return instrument


def _run_defaults(table: TomlTable) -> dict[str, Any]:
    """``[defaults]``: reader and processing options every run starts from."""
    defaults = {
        "format": table.get("format", str),
        "format_options": table.get("format_options", dict, {}),
        "options": table.get("options", dict, {}),
    }
    table.finish()
    return defaults


def _runs(top: TomlTable, base: Path, defaults: dict[str, Any]) -> tuple[RunSpec, ...]:
    """Read ``[[runs]]``: every run, with unique names, compensation sources and refinement iterations."""
    path = top.source
    raw_runs = top.get("runs", list, required=True)
    if not raw_runs:
        top.fail("no runs listed (add [[runs]] tables)", "runs")
    runs = tuple(parse_run(TomlTable(path, f"runs[{i}]", item), base, defaults)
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
    _check_refinement_loops(path, runs)
    return runs


def _check_refinement_loops(path: Path, runs: tuple[RunSpec, ...]) -> None:
    """Each loop iteration is declared once, and a loop has one desired trajectory."""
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


def _check_plan_inputs(path: Path, plan: ProcessingPlan, robot: Path | None,
                       runs: tuple[RunSpec, ...]) -> None:
    """Check that the plan's steps have what they need: a robot to calibrate, runs to train on."""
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
