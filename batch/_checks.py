"""Checks of a manifest's plan against the libraries that will run it.

:meth:`Manifest.from_toml` checks keys, types and files without importing the heavy
libraries; these checks ask the model and compensation code itself, so that
`metro campaign validate` refuses what `metro campaign run` would refuse after ingest and
pose (unknown model kinds or options, a window of 0, unknown compensation methods or
options), and a `compensated_from` chain that loops.
"""

from __future__ import annotations

import dataclasses

from metro import core, metrology, models

from ._exceptions import BatchError
from ._manifest import Manifest


def check_plan(manifest: Manifest) -> None:
    """Raise :class:`BatchError` for a plan that a run would reject later.

    Parameters
    ----------
    manifest : Manifest
        A manifest already read by :meth:`Manifest.from_toml`.

    Raises
    ------
    BatchError
        Naming the manifest file and the key at fault.
    """
    where = manifest.path
    steps = manifest.plan.steps
    _check_cycles(manifest)
    if manifest.plan.model is not None and {"train", "evaluate", "compensate"} & set(steps):
        plan = manifest.plan.model
        try:
            models.ModelConfig.from_dict({"kind": plan.kind, **plan.options}, source="model")
        except models.ModelError as exc:
            raise BatchError(f"{where}: plan.model: {_tail(str(exc))}") from None
    if manifest.plan.compensation is not None and "compensate" in steps:
        plan = manifest.plan.compensation
        unknown = [m for m in plan.methods if m not in models.COMPENSATION_METHODS]
        if unknown:
            raise BatchError(f"{where}: plan.compensation.methods: unknown method {unknown[0]!r} "
                                f"(known: {', '.join(models.COMPENSATION_METHODS)})")
        known = {f.name for f in dataclasses.fields(models.CompensationConfig)}
        extra = sorted(set(plan.options) - known)
        if extra:
            raise BatchError(f"{where}: plan.compensation.options: unknown key(s) {', '.join(extra)} "
                                f"(known: {', '.join(sorted(known))})")


def _tail(message: str) -> str:
    return message.split(": ", 1)[1] if message.startswith("model: ") else message


def _check_cycles(manifest: Manifest) -> None:
    source = {run.name: run.compensated_from for run in manifest.runs if run.compensated_from}
    for start in source:
        seen = [start]
        current = source.get(start)
        while current is not None:
            if current in seen:
                loop = " -> ".join([*seen[seen.index(current):], current])
                raise BatchError(f"{manifest.path}: runs: compensated_from makes a loop ({loop})")
            seen.append(current)
            current = source.get(current)


def check_bodies(manifest: Manifest) -> None:
    """Raise :class:`BatchError` for a run whose named instrument body is not in its export.

    The runs with ``platform_body`` (and ``base_body``) are read as the ingest step reads
    them (``metrology.read_instrument_poses``) and the bodies looked up as it looks them up,
    so `metro campaign validate` refuses what `metro campaign run` would fail that run for.
    Missing files are left to :meth:`Manifest.missing_files`.

    Parameters
    ----------
    manifest : Manifest

    Raises
    ------
    BatchError
        Naming the manifest, the run's key and the bodies the export holds.
    """
    for i, run in enumerate(manifest.runs):
        if run.platform_body is None or not run.files or not run.files[0].is_file():
            continue
        options = {k: v for k, v in run.format_options.items() if k in ("units", "target_id", "rate_hz")}
        try:
            found = metrology.read_instrument_poses(run.files[0], format=run.format, **options)
        except (core.MetroError, OSError) as exc:
            raise BatchError(f"{manifest.path}: runs[{i}].files[0] ({run.name}): {exc}") from None
        for key, body in (("platform_body", run.platform_body), ("base_body", run.base_body)):
            if body is None:
                continue
            try:
                metrology.select_body(found, body, str(run.files[0]))
            except core.MetroError as exc:
                raise BatchError(f"{manifest.path}: runs[{i}].{key} ({run.name}): {exc}") from None
