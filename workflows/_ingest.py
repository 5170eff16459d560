"""Ingest a run: read its exports (and commands, truth, layout, robot), optionally pose it, store it once.

Split in a pure half and a writing half so that the CLI and the campaign runner run
the same pipeline: :func:`read_measurement` reads and checks everything and returns a
picklable :class:`RunMeasurement` (a runner worker computes it); :func:`store_measurements`
writes measurements in one atomic step (only the runner's parent process writes).
:func:`ingest_run` is the two in a row, with the campaign's creation and defaults.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from metro.core import file_sha256, read_input
from metro.metrology import InstrumentModel, MetrologyError, PoseOptions, RunWrite

from ._exceptions import RunExistsError
from ._pose import PoseRunResult, pose_targets
from ._provenance import BackgroundHashes, given_files, pose_provenance, run_provenance, source_files

if TYPE_CHECKING:
    from metro.kinematics import Trajectory
    from metro.metrology import Campaign, InstrumentPoses, PoseErrorSeries, PoseSeries, TargetTable


@dataclass(frozen=True, eq=False)
class RunMeasurement:
    """One run read (and posed) in memory, ready to be stored; picklable, nothing written.

    Attributes
    ----------
    run : str
    targets : metrology.TargetTable or None
        None for a run read from an instrument's body poses (the poses are the measurement).
    commands, truth : kinematics.Trajectory or None
    pose : PoseRunResult or None
        Poses and errors, when derived.
    provenance : dict
        The run's ``provenance`` attribute (:func:`workflows._provenance.run_provenance`).
    attrs : dict
        Further run attributes: ``layout_toml``, ``robot_toml``, the simulator's
        trajectory description, ``pose_provenance``, the caller's own.
    """

    run: str
    targets: TargetTable | None
    commands: Trajectory | None = None
    truth: Trajectory | None = None
    pose: PoseRunResult | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def poses(self) -> PoseSeries | None:
        """The pose series, when derived."""
        return None if self.pose is None else self.pose.poses

    @property
    def errors(self) -> PoseErrorSeries | None:
        """The pose errors, when derived against commands."""
        return None if self.pose is None else self.pose.errors

    @property
    def parts(self) -> list[str]:
        """The run parts this measurement stores."""
        optional = (("commands", self.commands), ("truth", self.truth), ("poses", self.poses),
                    ("errors", self.errors))
        return ([] if self.targets is None else ["targets"]) + [p for p, v in optional if v is not None]

    def poses_write(self) -> RunWrite:
        """Return the poses and errors with their ``pose_provenance``, as parts added to the stored run."""
        return RunWrite(name=self.run, poses=self.poses, errors=self.errors,
                        attrs={"pose_provenance": self.attrs["pose_provenance"]})

    def run_write(self) -> RunWrite:
        """Return this run as :meth:`metrology.Campaign.write_runs` stores it (typed; replacing it)."""
        return RunWrite(name=self.run, targets=self.targets, commands=self.commands, truth=self.truth,
                        poses=self.poses, errors=self.errors, provenance=self.provenance, attrs=self.attrs,
                        replace=True)


def _read_text(path: str | os.PathLike[str], what: str) -> str:
    """Return the text of a TOML input: the one read of the file this command makes (``core.read_input``)."""
    try:
        return read_input(path).text()
    except FileNotFoundError:
        raise MetrologyError(f"{path}: no such {what} file") from None
    except UnicodeDecodeError:
        raise MetrologyError(f"{path}: {what} file is not UTF-8 text") from None


#: units of the ambient conditions the readers keep (``metadata["conditions"]``,
#: ``InstrumentPoses.conditions``)
CONDITION_UNITS = {"temperature_c": "°C", "pressure_hpa": "hPa", "humidity_percent": "%"}


def conditions_attr(summary: Mapping[str, Mapping[str, float]] | None) -> dict[str, dict[str, Any]]:
    """Return the run's ``conditions`` attribute: min, max, mean and unit per logged quantity.

    Parameters
    ----------
    summary : mapping or None
        Quantity (``temperature_c`` ...) -> ``{"min", "max", "mean"}`` as the readers give it.

    Returns
    -------
    dict
        Empty when nothing was logged.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, values in (summary or {}).items():
        if isinstance(values, Mapping) and {"min", "max"} <= set(values):
            out[str(name)] = {**{k: float(v) for k, v in values.items() if k in ("min", "max", "mean")},
                              "unit": CONDITION_UNITS.get(str(name), "")}
    return out


@dataclass(frozen=True)
class BodyOptions:
    """Which bodies of a 6-DoF export are the platform (and the base).

    Attributes
    ----------
    platform_body : str
        Body whose instrument pose is the platform's.
    base_body : str or None
        Body fixed to the base: the poses are then ``platform2base``, else
        ``platform2instrument``.
    align : str or float
        Clock alignment of the errors against the commands.
    """

    platform_body: str
    base_body: str | None = None
    align: str | float = "shared-clock"


def _measure_bodies(path: Path, run: str, bodies: BodyOptions, reading: ReadOptions,
                    commands: Trajectory | None,
                    ) -> tuple[PoseRunResult, dict[str, Any], dict[str, Any], str, list]:
    """Read one body-pose export and turn it into the run's poses (and errors); pure."""
    from metro.metrology import read_instrument_poses

    kwargs = {"accept_truncated": True} if reading.accept_truncated else {}
    found = read_instrument_poses(path, format=reading.format, units=reading.units,
                                  target_id=reading.target_id, rate_hz=reading.rate_hz, **kwargs)
    return pose_from_bodies(found, str(path), run, bodies, commands)


def pose_from_bodies(found: Mapping[str, InstrumentPoses], where: str, run: str, bodies: BodyOptions,
                     commands: Trajectory | None
                     ) -> tuple[PoseRunResult, dict[str, Any], dict[str, Any], str, list]:
    """Derive the run's poses (and errors) from its bodies' instrument poses (export or recording); pure.

    Returns the poses, their provenance, the logged conditions, the format and the
    export's truncation records (``provenance["truncated"]``; empty for a recording).
    """
    from metro.metrology import compute_pose_errors, pose_series_from_bodies, select_body

    platform = select_body(found, bodies.platform_body, where)
    base = select_body(found, bodies.base_body, where) if bodies.base_body is not None else None
    if base is not None and base.body == platform.body:
        raise MetrologyError(f"{where}: the platform and base body are both {platform.body!r}")
    series = pose_series_from_bodies(platform, base)
    errors = compute_pose_errors(series, commands, bodies.align) if commands is not None else None
    notes: tuple[str, ...] = ()
    if errors is not None and base is None:
        notes = (f"run {run!r}: no base body: poses are platform2instrument, so the errors include the "
                 "instrument-to-base transform (register the run to the robot)",)
    provenance = pose_provenance(series.parameters, bodies.align, None)
    conditions = conditions_attr(series.parameters.get("conditions"))
    truncated = list((platform.metadata or {}).get("truncated") or [])
    return (PoseRunResult(run=run, poses=series, errors=errors, notes=notes), provenance, conditions,
            platform.format, truncated)


def _read_commands(path: str | os.PathLike[str], rate_hz: float | None) -> Trajectory:
    """Commanded poses: a trajectory CSV, or the ``Goal`` columns of a tracker log (m, rad -> mm, deg)."""
    from metro.kinematics import Trajectory, TrajectoryError
    from metro.metrology import detect_format, open_export, read_tracker_commands

    try:
        found = read_input(path)  # one read: the detection, the parse and the hash share these bytes
    except FileNotFoundError:
        raise TrajectoryError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise TrajectoryError(f"{path}: is a directory, not a trajectory CSV") from None
    with open_export(found):
        try:
            is_log = detect_format(path) == "tracker-csv"
        except MetrologyError:
            is_log = False
        return read_tracker_commands(path, rate_hz=rate_hz) if is_log else Trajectory.from_csv(path)


def _simulation_attrs(first_input: Path) -> dict[str, Any]:
    """Trajectory description from a simulator's ``simulation.json`` beside the input."""
    folder = first_input if first_input.is_dir() else first_input.parent
    for candidate in (folder / "simulation.json", folder.parent / "simulation.json"):
        if candidate.is_file():
            try:
                document = json.loads(candidate.read_text(encoding="utf-8"))
            except (ValueError, UnicodeDecodeError):
                return {}
            trajectory = (document.get("parameters") or {}).get("trajectory") or {}
            out: dict[str, Any] = {"simulation": str(candidate)}
            if "kind" in trajectory:
                out["trajectory_kind"] = str(trajectory["kind"])
            for key, value in trajectory.items():
                if key != "kind" and isinstance(value, (int, float, str, bool)):
                    has_unit = key.endswith(("_mm", "_deg", "_hz", "_s"))
                    out[key if has_unit else f"trajectory_{key}"] = value
            return out
    return {}


@dataclass(frozen=True)
class ReadOptions:
    """How a run's exports are read: the reader settings of ``metro ingest`` and of a manifest run.

    The defaults of ``metro ingest``'s reader options, of a manifest run's ``format`` /
    ``format_options`` and of :func:`read_measurement` / :func:`ingest_run` are these fields.

    Attributes
    ----------
    format : str or None
        One of :data:`metrology.FORMATS`; None detects it.
    units : str or None
        Length unit when the export does not say (must agree when it does).
    columns : str or mapping or None
        Column map of the point-list formats (``"frame=Epoch,time=T,id=Name,x=X,y=Y,z=Z"``).
    rate_hz : float or None
        Frame rate of exports without a time column.
    target_id : str or None
        Name of the one target (or probe) of a single-target tracker log.
    strip_prefix : bool
        Drop ``subject:`` prefixes of C3D / Vicon labels.
    accept_truncated : bool
        Read an export that holds fewer frames than its header declares (recorded in
        the run's ``provenance["truncated"]``).
    """

    format: str | None = None
    units: str | None = None
    columns: str | Mapping[str, str] | None = None
    rate_hz: float | None = None
    target_id: str | None = None
    strip_prefix: bool = False
    accept_truncated: bool = False

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any], format: str | None = None) -> ReadOptions:
        """Build from a manifest run's ``format_options`` (and ``format``); refuse an unknown key by name."""
        known = {f.name for f in fields(cls)} - {"format"}
        unknown = sorted(set(options) - known)
        if unknown:
            raise MetrologyError(f"format_options: unknown reader option(s) {', '.join(map(repr, unknown))}; "
                                 f"known: {', '.join(sorted(known))}")
        return cls(format=format, **dict(options))

    def extra(self) -> dict[str, Any]:
        """Return the reader options beyond format, units, columns and rate (as stored in the provenance)."""
        out: dict[str, Any] = {}
        if self.strip_prefix:
            out["strip_prefix"] = True
        if self.accept_truncated:
            out["accept_truncated"] = True
        if self.target_id is not None:
            out["target_id"] = self.target_id
        return out


@dataclass(frozen=True)
class RunFiles:
    """A run's files besides its exports (each optional).

    Attributes
    ----------
    commands : path-like or None
        Commanded poses: a trajectory CSV (``time_s,x_mm,...,gamma_deg``) or a tracker log's ``Goal``
        columns.
    truth : path-like or None
        Ground-truth pose CSV of a simulated run.
    layout, robot : path-like or None
        Target layout and robot description TOML (their text is stored with the run).
    """

    commands: str | os.PathLike[str] | None = None
    truth: str | os.PathLike[str] | None = None
    layout: str | os.PathLike[str] | None = None
    robot: str | os.PathLike[str] | None = None

    def roles(self) -> tuple[tuple[str, str | os.PathLike[str]], ...]:
        """(role, path) of the files given, in provenance order."""
        return tuple((role, path) for role, path in (("commands", self.commands), ("truth", self.truth),
                                                     ("layout", self.layout), ("robot", self.robot))
                     if path is not None)


def read_measurement(
    inputs: Sequence[str | os.PathLike[str]] | str | os.PathLike[str],
    run: str,
    *,
    reading: ReadOptions | None = None,
    files: RunFiles | None = None,
    pose: PoseOptions | None = None,
    instrument: InstrumentModel | None = None,
    metadata: Mapping[str, Any] | None = None,
    attrs: Mapping[str, Any] | None = None,
    where: str | None = None,
    bodies: BodyOptions | None = None,
) -> RunMeasurement:
    """Read one run's exports (and commands, truth, layout, robot) and, with ``pose``, derive its poses.

    Pure: reads the files, writes nothing. Each file is opened once: the export is
    sniffed, parsed and hashed (SHA-256, in a low-priority thread while the reader
    parses) from one open; the commands, truth, layout and robot are read once each.

    Parameters
    ----------
    inputs : path-like or sequence of path-like
        Export file(s) or a directory of epoch files.
    run : str
        Run name.
    reading : ReadOptions, optional
        Reader settings (default: detect everything).
    files : RunFiles, optional
        Commands, truth, layout and robot files.
    pose : metrology.PoseOptions, optional
        Derive the poses (and errors against the commands) from the table just read.
    instrument : metrology.InstrumentModel, optional
        Target uncertainty for the poses (default: the ``metadata``'s assumption).
    metadata : mapping, optional
        Campaign metadata: the layout, robot and instrument where the run brings none.
    attrs : mapping, optional
        Extra run attributes (they win over the simulator's description).
    where : str, optional
        Prefix of pose messages (default ``"run '<run>'"``).
    bodies : BodyOptions, optional
        Read the instrument's body poses instead of targets (6-DoF exports): the
        platform body's pose is the run's measured pose (``platform2base`` with a
        base body, else ``platform2instrument``, recorded in ``pose_provenance``),
        with the export's uncertainties; frames where a body is not tracked are
        flagged, with NaN poses. ``pose`` does not apply.

    Returns
    -------
    RunMeasurement
        With ``conditions`` in the attributes when the export logged ambient
        conditions (min, max, mean and unit per quantity).
    """
    from metro.kinematics import StewartPlatform, TargetLayout, Trajectory
    from metro.metrology import open_export, parse_alignment, read_targets

    if pose is not None:
        parse_alignment(pose.align)  # refuse a bad spec before the work
    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    if not items:
        raise MetrologyError("ingest: no input file given")
    reading, files = reading or ReadOptions(), files or RunFiles()
    format, units, columns, rate_hz = reading.format, reading.units, reading.columns, reading.rate_hz
    commands, truth, layout, robot = files.commands, files.truth, files.layout, files.robot
    layout_text = _read_text(layout, "layout") if layout is not None else None
    layout_obj = TargetLayout.from_toml(layout) if layout is not None else None  # (the same one read)
    robot_text = _read_text(robot, "robot description") if robot is not None else None
    if robot is not None:
        StewartPlatform.from_toml(robot)  # validate before the work
    options = reading.extra()
    if bodies is not None:
        if pose is not None:
            raise MetrologyError(f"run {run!r}: body poses are the measured poses; target-based pose "
                                 "options do not apply")
        if columns is not None:
            raise MetrologyError(f"run {run!r}: a column map does not apply to body-pose exports")
        if len(items) != 1 or Path(items[0]).is_dir():
            raise MetrologyError(f"run {run!r}: body poses are read from one export file, got "
                                 f"{', '.join(str(i) for i in items)}")
        parse_alignment(bodies.align)
    with contextlib.ExitStack() as stack:
        opened = [stack.enter_context(open_export(item)) for item in items if Path(item).is_file()]
        hashes = stack.enter_context(BackgroundHashes(given_files(items), opened))
        commands_traj = _read_commands(commands, rate_hz) if commands is not None else None
        truth_traj = Trajectory.from_csv(truth) if truth is not None else None
        run_attrs: dict[str, Any] = dict(_simulation_attrs(Path(items[0])))
        run_attrs.update(attrs or {})
        if layout_text is not None:
            run_attrs["layout_toml"] = layout_text
        if robot_text is not None:
            run_attrs["robot_toml"] = robot_text
        posed = None
        if bodies is not None:
            table = None
            posed, run_attrs["pose_provenance"], conditions, read_format, truncated = _measure_bodies(
                Path(items[0]), run, bodies, reading, commands_traj)
            read_sources: Sequence[str] = [str(items[0])]
        else:
            try:
                table = read_targets(items, format=format, units=units,
                                     columns=columns, rate_hz=rate_hz, layout=layout_obj, **options)
            except OverflowError:  # the parser found an integer beyond 64 bits (a frame number)
                raise MetrologyError(f"{', '.join(map(str, items))}: a number is too large for its column "
                                     f"(frame numbers must be below 2^63)") from None
            conditions = conditions_attr((table.metadata or {}).get("conditions"))
            truncated = list((table.metadata or {}).get("truncated") or [])
            read_format, read_sources = table.format, table.source
            if pose is not None:
                posed, run_attrs["pose_provenance"] = pose_targets(
                    table, commands_traj, run, run_attrs, metadata or {}, where or f"run {run!r}", pose,
                    instrument=instrument)
        if conditions:
            run_attrs["conditions"] = conditions
        sources = [{"path": str(p), "sha256": hashes.get(p)} for p in source_files(items, read_sources)]
        sources += [{"path": str(path), "sha256": file_sha256(path), "role": label}  # (the bytes read above)
                    for label, path in files.roles()]
    parameters = {"inputs": [str(i) for i in items], "format": format, "units": units,
                  "columns": columns if not isinstance(columns, Mapping) else dict(columns),
                  "rate_hz": rate_hz, "read_options": options,
                  "commands": None if commands is None else str(commands),
                  "truth": None if truth is None else str(truth),
                  "layout": None if layout is None else str(layout),
                  "robot": None if robot is None else str(robot)}
    if reading.target_id is not None:
        parameters["target_id"] = reading.target_id
    if bodies is not None:
        parameters.update(platform_body=bodies.platform_body, base_body=bodies.base_body,
                          pose_kind=posed.poses.parameters["pose_kind"])
    provenance = run_provenance(sources, read_format, parameters)
    if truncated:  # accepted cut files: shown by `metro info` and on the certificate
        provenance["truncated"] = truncated
    return RunMeasurement(run=run, targets=table, commands=commands_traj, truth=truth_traj, pose=posed,
                          provenance=provenance, attrs=run_attrs)


def pose_measurement(measurement: RunMeasurement, options: PoseOptions, *,
                     metadata: Mapping[str, Any] | None = None, instrument: InstrumentModel | None = None,
                     where: str | None = None) -> RunMeasurement:
    """Derive the poses (and errors) of a measurement read without them; pure.

    The layout and robot come from the measurement's attributes, else ``metadata``
    (as :func:`read_measurement` with ``pose`` does).

    Returns
    -------
    RunMeasurement
        The same run with ``pose`` and the ``pose_provenance`` attribute.
    """
    import dataclasses

    from metro.metrology import parse_alignment

    parse_alignment(options.align)
    posed, provenance = pose_targets(measurement.targets, measurement.commands, measurement.run,
                                     measurement.attrs, metadata or {}, where or f"run {measurement.run!r}",
                                     options, instrument=instrument)
    attrs = {**measurement.attrs, "pose_provenance": provenance}
    return dataclasses.replace(measurement, pose=posed, attrs=attrs)


def store_measurements(campaign: str | os.PathLike[str], measurements: Sequence[RunMeasurement], *,
                       compression: str = "auto") -> None:
    """Write measured runs into an existing campaign in one commit (each replaces its run)."""
    from metro.metrology import Campaign

    Campaign(campaign, compression=compression).write_runs([m.run_write() for m in measurements])


def campaign_defaults(store: Campaign, layout_text: str | None, robot_text: str | None,
                      metadata: Mapping[str, Any] | None, instrument: InstrumentModel | None
                      ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Return the metadata of a campaign to create (or the existing one's) and the defaults a run adds.

    Returns
    -------
    (dict, dict)
        Campaign metadata; layout/robot defaults to add to an existing campaign that has none.
    """
    defaults: dict[str, Any] = {}
    if not store.exists():
        campaign_meta = {"campaign": store.path.stem, **(metadata or {})}
        campaign_meta["uncertainty_assumption"] = (instrument or InstrumentModel()).assumption()
        if layout_text is not None:
            campaign_meta["layout_toml"] = layout_text
        if robot_text is not None:
            campaign_meta["robot_toml"] = robot_text
        return campaign_meta, defaults
    campaign_meta = store.metadata()
    if layout_text is not None and not campaign_meta.get("layout_toml"):
        defaults["layout_toml"] = layout_text
    if robot_text is not None and not campaign_meta.get("robot_toml"):
        defaults["robot_toml"] = robot_text
    return campaign_meta, defaults


def write_measurement(store: Campaign, measurement: RunMeasurement, campaign_meta: Mapping[str, Any],
                      defaults: Mapping[str, Any], *, replace: bool,
                      then: Callable[[], RunWrite] | None = None) -> None:
    """Store one measured run, creating the campaign with ``campaign_meta`` when missing.

    The run's files are written without the lock (other processes write theirs at the
    same time); the refusal of an existing run and the index update are made under it.
    ``then`` returns more parts of the run, computed while its targets are written
    (:meth:`metrology.Campaign.write_runs`), stored in the same commit.
    """
    def refuse_existing(current: Campaign) -> None:
        if not replace and current.has_run(measurement.run):
            raise RunExistsError(str(store.path), measurement.run)

    # the layout and robot become the campaign's defaults where it has none (also when another
    # process created the campaign meanwhile)
    fill = {k: v for k, v in {**campaign_meta, **defaults}.items() if k in ("layout_toml", "robot_toml")}
    store.write_runs([measurement.run_write(), *([then] if then is not None else [])], check=refuse_existing,
                     create=dict(campaign_meta), metadata_defaults=fill)


@dataclass(frozen=True)
class IngestResult:
    """What :func:`ingest_run` stored.

    Attributes
    ----------
    campaign : Path
    run : str
    format : str
        Reader used.
    n_rows, n_frames, n_targets : int
        Target rows, frames and distinct targets stored.
    warnings : list of str
        Reader warnings (per-frame problems with counts).
    parts : list of str
        Run parts written.
    pose : PoseRunResult or None
        The poses (and errors) derived in the same step (``ingest_run(pose=...)``).
    """

    campaign: Path
    run: str
    format: str
    n_rows: int
    n_frames: int
    n_targets: int
    warnings: list[str] = field(default_factory=list)
    parts: list[str] = field(default_factory=list)
    pose: PoseRunResult | None = None


def ingest_run(
    campaign: str | os.PathLike[str],
    inputs: Sequence[str | os.PathLike[str]] | str | os.PathLike[str],
    run: str,
    *,
    reading: ReadOptions | None = None,
    files: RunFiles | None = None,
    pose: PoseOptions | None = None,
    instrument: InstrumentModel | None = None,
    metadata: Mapping[str, Any] | None = None,
    attrs: Mapping[str, Any] | None = None,
    bodies: BodyOptions | None = None,
    replace: bool = False,
    compression: str = "auto",
) -> IngestResult:
    """Read target exports (and optional commands, truth, layout, robot) into a campaign run.

    Creates the campaign when it does not exist. Refuses to overwrite an existing
    run unless ``replace``. When a ``simulation.json`` lies beside the first input
    (simulator output), its trajectory description is stored as run attributes.
    With ``pose``, the run's poses (and errors against its commands) are derived from
    the table just read and stored in the same atomic write: the campaign then holds
    what :func:`pose_run` would have added, without reading the targets back or
    rewriting the file a second time.

    Parameters
    ----------
    campaign : path-like
        Campaign HDF5 file.
    inputs : path-like or sequence of path-like
        Export file(s) or a directory of epoch files.
    run : str
        Run name.
    reading : ReadOptions, optional
        Reader settings (:func:`read_measurement`); ``accept_truncated`` reads an export
        that holds fewer frames than its header declares (refused by default), the run's
        ``provenance["truncated"]`` recording declared and found frames.
    files : RunFiles, optional
        Commands, truth, layout and robot files; the layout and robot are stored with
        the run (and as the campaign default when it has none).
    pose : metrology.PoseOptions or None
        Derive and store the poses in the same step (the layout, robot and instrument
        model are resolved as :func:`pose_run` does: from the run, else the campaign).
    instrument : metrology.InstrumentModel, optional
        Target uncertainty specification recorded as the campaign's assumption (when
        the campaign is created).
    metadata : mapping, optional
        Campaign metadata for a new campaign (``campaign``, ``operator``, ``lab``, ...).
    attrs : mapping, optional
        Extra run attributes.
    bodies : BodyOptions, optional
        Store the instrument's pose of a body as the run's poses (:func:`read_measurement`).
    replace : bool
        Replace an existing run of that name.
    compression : str
        HDF5 filter of the stored series (:class:`metrology.Campaign`).

    Returns
    -------
    IngestResult
    """
    from metro.metrology import Campaign, parse_alignment
    from metro.metrology._campaign import _check_run_name

    run = _check_run_name(run)
    store = Campaign(campaign, compression=compression)
    exists = store.exists()
    if exists and not replace and run in store.run_names():
        raise RunExistsError(str(store.path), run)
    files = files or RunFiles()
    layout_text = _read_text(files.layout, "layout") if files.layout is not None else None
    robot_text = _read_text(files.robot, "robot description") if files.robot is not None else None
    campaign_meta, defaults = campaign_defaults(store, layout_text, robot_text, metadata, instrument)
    known, where = {**campaign_meta, **defaults}, f"{store.path}: run {run!r}"
    later = pose is not None and bodies is None  # the poses derived while the targets are written
    if later:
        parse_alignment(pose.align)  # refuse a bad spec before the work
    measurement = read_measurement(inputs, run, reading=reading, files=files, pose=None if later else pose,
                                   metadata=known, attrs=attrs, where=where, bodies=bodies)
    posed: list[RunMeasurement] = []

    def poses() -> RunWrite:
        posed.append(pose_measurement(measurement, pose, metadata=known, where=where))
        return posed[0].poses_write()

    write_measurement(store, measurement, campaign_meta, defaults, replace=replace,
                      then=poses if later else None)
    measurement = posed[0] if posed else measurement
    table = measurement.targets
    if table is None:  # body poses: frames are the pose series'
        series = measurement.poses
        return IngestResult(campaign=store.path, run=run, format=measurement.provenance.get("format", ""),
                            n_rows=0, n_frames=len(series.frame), n_targets=0, warnings=list(series.warnings),
                            parts=measurement.parts, pose=measurement.pose)
    return IngestResult(campaign=store.path, run=run, format=table.format, n_rows=len(table),
                        n_frames=len(table.frames), n_targets=len(table.target_ids),
                        warnings=list(table.warnings), parts=measurement.parts, pose=measurement.pose)
