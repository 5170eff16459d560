"""One ``[[runs]]`` table of a manifest: the run's files, roles, commands and options."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._toml_table import TomlTable, plain

ROLES: tuple[str, ...] = ("train", "test", "compensate")
RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_ALIGN = re.compile(r"^(shared-clock|xcorr|offset=[-+]?[0-9.]+(e[-+]?[0-9]+)?)$")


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


def parse_run(table: TomlTable, base: Path, defaults: dict[str, Any]) -> RunSpec:
    name = table.get("name", str, required=True)
    if not RUN_NAME.fullmatch(name):  # fullmatch: '$' would let a trailing newline through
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
        if not RUN_NAME.match(loop):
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
        format_options=plain(format_options),
        commands=commands,
        truth=table.path("truth", base),
        trajectory=plain(trajectory),
        options=plain(options),
        compensated_from=compensated_from,
        compensation_method=compensation_method,
        refinement=refinement,
        platform_body=platform_body,
        base_body=base_body,
    )
    table.finish()
    return spec
