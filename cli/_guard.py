"""What every command gets from the group: output guards, the write-lock policy, honest interrupts.

Kept in one place so that no command can forget them (docs/reliability.md):

- an output (``-o``/``--out``/``--json``) that is one of the command's inputs (any other
  path parameter: campaign, trajectory, model ...) or another of its outputs is refused
  before anything runs (:func:`core.refuse_output_onto_input`);
- an output whose suffix the command does not write (:data:`OUTPUT_SUFFIXES`), or an existing
  file of another kind under its name (a campaign, a model, a PDF, a manifest), is refused
  before anything runs (:func:`core.check_output`);
- commands that write a campaign get ``--no-wait``: fail at once instead of waiting when
  another metro process is writing the same campaign (the wait is announced on stderr);
- Ctrl-C ends with one line saying what was stored and what is unchanged, exit 130.
"""

from __future__ import annotations

import functools
import os
import stat
from pathlib import Path
from typing import Any

import click

#: commands that write a campaign (and so take the campaign write lock)
CAMPAIGN_WRITERS = {("ingest",), ("record",), ("pose",), ("calibrate",), ("evaluate",), ("campaign", "run")}
#: file name suffixes of a campaign HDF5 file
CAMPAIGN_SUFFIXES = {".h5", ".hdf5", ".hdf", ".he5"}
#: option names of outputs
OUTPUT_OPTS = {"-o", "--out", "--output", "--json"}
#: the names each file output may have, (command path, parameter) -> suffixes (``core.check_output``:
#: the suffix decides the format where there are several; a file of another kind is never replaced)
OUTPUT_SUFFIXES: dict[tuple[tuple[str, ...], str], tuple[str, ...]] = {
    (("export",), "output"): (".csv", ".tsv", ".c3d"),  # which part may be which: workflows.EXPORT_SUFFIXES
    (("predict",), "output"): (".csv",),
    (("compensate",), "output"): (".csv",),
    (("compensate",), "summary_path"): (".json",),
    (("refine",), "output"): (".csv",),
    (("calibrate",), "output"): (".toml",),
    (("calibrate",), "summary_path"): (".json",),
    (("evaluate",), "json_path"): (".json",),
    (("train",), "output"): (".pt",),
    (("ingest",), "campaign"): tuple(sorted(CAMPAIGN_SUFFIXES)),
    (("report",), "out"): ("", ".html", ".pdf"),
}

_NO_WAIT = click.Option(["--no-wait"], is_flag=True,
                        help="Fail at once when another metro process is writing the campaign "
                             "(default: wait for it).")

#: the command being run: its path (``("campaign", "run")``) and parameters
_current: dict[str, Any] = {"path": (), "params": {}, "outputs": [], "campaign": None}


def _paths(value: Any) -> list[str]:
    if value is None or value is False or value is True:
        return []
    if isinstance(value, (tuple, list)):
        return [str(v) for v in value if v is not None]
    return [str(value)]


def _split(command: click.Command, params: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Return (outputs, inputs): the path values of output options, and of every other path parameter."""
    outputs: list[str] = []
    inputs: list[str] = []
    for param in command.params:
        if not isinstance(param.type, click.Path) or param.name not in params:
            continue
        values = _paths(params[param.name])
        if isinstance(param, click.Option) and OUTPUT_OPTS & set(param.opts):
            outputs += values
        else:
            inputs += values
    return outputs, inputs


def prepare(command: click.Command, path: tuple[str, ...]) -> click.Command:
    """Give ``command`` (and a group's subcommands) the guards above, once."""
    if getattr(command, "_metro_guarded", False):
        return command
    command._metro_guarded = True  # type: ignore[attr-defined]
    if isinstance(command, click.Group):
        for name, sub in command.commands.items():
            prepare(sub, (*path, name))
        return command
    writer = path in CAMPAIGN_WRITERS
    if writer and not any(p.name == "no_wait" for p in command.params):
        command.params.append(_NO_WAIT)
    callback = command.callback
    if callback is None:
        return command

    @functools.wraps(callback)
    def guarded(*args: Any, **kwargs: Any) -> Any:
        from metro.core import refuse_output_onto_input

        no_wait = bool(kwargs.pop("no_wait", False)) if writer else False
        outputs, inputs = _split(command, kwargs)
        campaign = kwargs.get("campaign")
        _current.update(path=path, params=dict(kwargs), outputs=outputs,
                        campaign=str(campaign) if writer and campaign else None)
        for item in inputs:  # a FIFO or a device would hang the reader or never end
            mode = os.stat(item).st_mode if os.path.exists(item) else None
            if mode is not None and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
                raise click.ClickException(f"{item}: not a regular file (a FIFO, device or socket); metro "
                                           f"reads files and folders only")
        for k, output in enumerate(outputs):
            refuse_output_onto_input(output, inputs + outputs[:k])
        suffix = Path(campaign).suffix.lower() if campaign else ""
        if writer and campaign in outputs and suffix not in CAMPAIGN_SUFFIXES:
            raise click.BadParameter(f"{campaign}: a campaign is an HDF5 file; name it *.h5 (nothing was "
                                     f"written)", param_hint="'-o' / '--output'")
        _check_output_names(command, path, kwargs)
        if writer:
            from metro import metrology

            metrology.set_wait_policy(wait=not no_wait, on_wait=lambda message: click.echo(message, err=True))
        return callback(*args, **kwargs)

    command.callback = guarded
    return command


def _check_output_names(command: click.Command, path: tuple[str, ...], params: dict[str, Any]) -> None:
    """Refuse, before anything runs, an output a command cannot write or a file of another kind."""
    from metro.core import check_output

    for param in command.params:
        suffixes = OUTPUT_SUFFIXES.get((path, param.name))
        if suffixes is not None and params.get(param.name) is not None:
            check_output(params[param.name], suffixes, f"metro {' '.join(path)}", param.opts[0])


def interrupted_line() -> str:
    """One honest line for Ctrl-C: what this process stored, or what is unchanged."""
    from metro.core import committed_outputs, output_path

    done = list(dict.fromkeys(committed_outputs()))
    path = _current["path"]
    params = _current["params"]
    if path == ("campaign", "run"):
        if done:
            return ("interrupted; the steps completed so far are stored, rerun `metro campaign run` "
                    "to resume")
        return "interrupted; nothing was changed"
    targets = list({output_path(t): t for t in [_current["campaign"], *_current["outputs"]] if t}.values())
    shown = {output_path(t): t for t in targets}
    if not done:
        return f"interrupted; {', '.join(targets) if targets else 'nothing was changed'}" + (
            " unchanged" if targets else "")
    parts = []
    campaign = _current["campaign"]
    for item in done:
        name = shown.get(item, str(item))
        run = params.get("run")
        if campaign and item == output_path(campaign) and isinstance(run, str):
            parts.append(f"run {run!r} was stored in {name}")
        else:
            parts.append(f"{name} was written")
    left = [t for t in targets if output_path(t) not in done]
    tail = f"; {', '.join(left)} unchanged" if left else ""
    return f"interrupted after {', '.join(parts)}{tail}"


def on_sigint(signum: int, frame: Any) -> None:  # noqa: ARG001
    """SIGINT handler of the console script: note the interrupt, then raise KeyboardInterrupt."""
    from metro.core import note_interrupt

    note_interrupt()
    raise KeyboardInterrupt


def quiet_interrupts(hook: Any) -> Any:
    """Wrap ``sys.unraisablehook``: an interrupt swallowed in a finalizer prints no traceback.

    The interrupt is not lost: :func:`on_sigint` noted it, and the group ends the command.
    """
    def unraisable(info: Any) -> None:
        if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
            return
        hook(info)

    return unraisable


def interrupt_noted() -> bool:
    """Tell whether Ctrl-C was pressed during this command (even if Python swallowed it)."""
    from metro.core import interrupt_noted as noted

    return noted()


def caused_by_interrupt(exc: BaseException) -> bool:
    """Tell whether ``exc`` is, or was raised while handling, a KeyboardInterrupt."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
        seen += 1
    return False

