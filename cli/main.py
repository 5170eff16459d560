"""The ``metro`` click group.

Commands are loaded lazily from one module each (``cli/<command>.py``), and each
command imports the library packages inside its body, so ``metro --help`` and
``metro <command> --help`` import click only (not even numpy: ``metro.core`` is
imported when a command runs, or for ``--version``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

import click

from . import _guard
from ._lazy import LazyGroup

# command name -> "module:attribute"; a command whose module is absent is not listed.
COMMANDS: dict[str, str] = {
    "simulate": "metro.cli.simulate:simulate",
    "ingest": "metro.cli.ingest:ingest",
    "record": "metro.cli.record:record",
    "pose": "metro.cli.pose:pose",
    "export": "metro.cli.export:export",
    "info": "metro.cli.info:info",
    "annotate": "metro.cli.annotate:annotate",
    "train": "metro.cli.train:train",
    "evaluate": "metro.cli.evaluate:evaluate",
    "predict": "metro.cli.predict:predict",
    "compensate": "metro.cli.compensate:compensate",
    "refine": "metro.cli.refine:refine",
    "calibrate": "metro.cli.calibrate:calibrate",
    "report": "metro.cli.report:report",
    "dcc": "metro.cli.dcc:dcc",
    "dcc-check": "metro.cli.dcc:dcc_check",
    "campaign": "metro.cli.campaign:campaign",
    "demo": "metro.cli.demo:demo",
    "sample-data": "metro.cli.sample_data:sample_data",
    "reproduce": "metro.cli.reproduce:reproduce",
}


class _MetroGroup(LazyGroup):
    """Lazy command loading and one-line errors (tracebacks only with --debug)."""

    lazy_commands = COMMANDS

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        command = super().get_command(ctx, cmd_name)
        return None if command is None else _guard.prepare(command, (cmd_name,))

    def invoke(self, ctx: click.Context) -> object:
        from metro.core import MetroError

        debug = bool(ctx.params.get("debug"))
        try:
            result = super().invoke(ctx)
            if _guard.interrupt_noted():  # Python swallowed the KeyboardInterrupt (in a finalizer)
                raise KeyboardInterrupt
            return result
        except KeyboardInterrupt:  # Ctrl-C: one honest line, exit 130 (docs/reliability.md)
            click.echo(_guard.interrupted_line(), err=True)
            raise click.exceptions.Exit(130) from None
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except MetroError as exc:
            if debug:
                raise
            raise click.ClickException(str(exc)) from exc
        except BrokenPipeError:
            # the reader went away (``metro info C.h5 | head``): stop quietly, as `cat` does;
            # anything written to files is complete, only our own output was cut
            with contextlib.suppress(OSError, ValueError):  # a stdout without a descriptor: nothing to do
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            raise click.exceptions.Exit(141) from None
        except OSError as exc:
            if debug:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            raise click.ClickException(f"{where}{exc.strerror or exc}") from exc
        except Exception as exc:  # noqa: BLE001 - the CLI promises no traceback
            if _guard.caused_by_interrupt(exc):  # e.g. h5py cleanup failing after Ctrl-C
                click.echo(_guard.interrupted_line(), err=True)
                raise click.exceptions.Exit(130) from None
            if debug:
                raise
            message = str(exc).splitlines()[0] if str(exc) else ""
            raise click.ClickException(
                f"internal error ({type(exc).__name__}: {message}); rerun with --debug "
                f"for the traceback") from exc


def _show_version(ctx: click.Context, param: click.Parameter, value: bool) -> None:  # noqa: ARG001
    if not value or ctx.resilient_parsing:
        return
    from metro.core import software_version

    click.echo(f"metro, version {software_version()}")
    ctx.exit()


@click.group(cls=_MetroGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--version", is_flag=True, expose_value=False, is_eager=True, callback=_show_version,
              help="Show the version and exit.")
@click.option("--debug", is_flag=True, help="Show full tracebacks instead of one-line errors.")
def metro(debug: bool) -> None:  # noqa: ARG001 - read by _MetroGroup.invoke
    """metro: metrology of 6-DOF parallel robots (6-UPS Stewart platforms).

    Poses everywhere are x, y, z in mm and alpha, beta, gamma in degrees with
    R = Rz(gamma)·Ry(beta)·Rx(alpha); time in seconds.
    """


def main() -> None:
    """Console-script entry point."""
    signal.signal(signal.SIGINT, _guard.on_sigint)  # Ctrl-C: noted, then KeyboardInterrupt
    sys.unraisablehook = _guard.quiet_interrupts(sys.unraisablehook)
    metro.main(prog_name="metro")


if __name__ == "__main__":
    sys.exit(main())
