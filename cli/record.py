"""``metro record``: record a run live from the motion-capture stream into a campaign."""

from __future__ import annotations

import signal
import sys
import threading
import time

import click


def _names(text: str | None) -> tuple[str, ...]:
    return tuple(n.strip() for n in (text or "").split(",") if n.strip())


def _dof_text(values, mm: str, deg: str, absolute: bool = False) -> str:
    """``x 1.00 y 2.00 z 3.00 mm, alpha ... deg`` (``|x|`` ... for magnitudes)."""
    names = [f"|{n}|" if absolute else n for n in ("x", "y", "z", "alpha", "beta", "gamma")]
    position = " ".join(f"{n} {v:{mm}}" for n, v in zip(names[:3], values[:3], strict=True))
    orientation = " ".join(f"{n} {v:{deg}}" for n, v in zip(names[3:], values[3:], strict=True))
    return f"{position} mm, {orientation} deg"


def status_line(status) -> str:
    """Return the live view's line: elapsed, rate vs nominal, drops, markers per body, platform pose."""
    nominal = "not stated" if status.nominal_hz is None else f"{status.nominal_hz:.1f} Hz"
    parts = [
        f"{status.elapsed_s:.1f} s",
        f"{status.frames} frames",
        f"{status.rate_hz:.1f} Hz received (nominal {nominal})",
        f"{status.dropped} dropped",
    ]
    if status.markers_per_body:
        parts.append("markers " + ", ".join(f"{k} {v}" for k, v in status.markers_per_body.items()))
    for values, label, missing, mm, deg, absolute in (
            (status.platform_pose, "platform", "platform not tracked", ".2f", ".3f", False),
            (status.error, "error vs commands",
             "error vs commands: waiting for the start or outside the commands", "+.3f", "+.4f", False),
            (status.predicted_max, "predicted by the model for the next 1 s: max",
             "predicted by the model: waiting for the start or past the commands", ".3f", ".4f", True)):
        if values is not None:  # NaN: nothing to show yet
            shown = missing if values[0] != values[0] else f"{label} {_dof_text(values, mm, deg, absolute)}"
            parts.append(shown)
    return "record: " + "; ".join(parts)


def _check_usage(run: str | None, source: str | None, platform_body: str | None, base_body: str | None,
                 duration_s: float | None, frames: int | None, start_body: str | None,
                 start_at_s: float | None) -> None:
    """Refuse option combinations that cannot record (a usage error, exit status 2)."""
    if run is None or source is None:
        raise click.UsageError("--run and --source are required (or --recover)")
    if base_body is not None and platform_body is None:
        raise click.UsageError("--base-body applies with --platform-body only")
    if duration_s is not None and duration_s <= 0 or frames is not None and frames <= 0:
        raise click.UsageError("--duration and --frames must be positive")
    if start_body is not None and start_at_s is not None:
        raise click.UsageError("--start-when-moves and --start-at: give one of them")


class _LiveView:
    """One status line on stderr: rewritten in place on a terminal, else a plain line every few seconds."""

    def __init__(self, every_s: float) -> None:
        self.stream = sys.stderr
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self._clock = time.monotonic
        self._last = self._clock()
        self._open = False

    def __call__(self, status) -> None:
        if status.event is not None:
            self.end()
            click.echo(f"record: {status.elapsed_s:.1f} s: {status.event}", err=True)
        line = status_line(status)
        if self.tty:
            self.stream.write("\r\033[K" + line)
            self.stream.flush()
            self._open = True
        elif status.event is None and self._clock() - self._last >= self.every_s:
            self._last = self._clock()
            click.echo(line, err=True)

    def end(self) -> None:
        if self._open:
            self.stream.write("\n")
            self._open = False


@click.command()
@click.argument("campaign", type=click.Path(dir_okay=False))
@click.option("--run", "run", help="Run name inside the campaign.")
@click.option(
    "--source",
    metavar="URL",
    help="natnet://HOST[:PORT][?data_port=N&multicast=GROUP] for OptiTrack Motive (command port 1510, "
    "default multicast 239.255.42.99:1511; data_port=N receives unicast frames on local port N), or "
    "qtm://HOST[:PORT] for Qualisys QTM (real-time port 22223).",
)
@click.option("--duration", "duration_s", type=float, metavar="S", help="Stop after S seconds.")
@click.option("--frames", type=int, metavar="N", help="Stop after N frames.")
@click.option(
    "--markers",
    metavar="NAMES",
    help="Markers kept as targets, comma-separated names or patterns (Platform:*); default all.",
)
@click.option(
    "--bodies", metavar="NAMES", help="Rigid bodies whose markers are kept as targets; default all."
)
@click.option(
    "--platform-body",
    metavar="NAME",
    help="Store the instrument's pose of this rigid body as the run's measured poses (as ingest does).",
)
@click.option(
    "--base-body", metavar="NAME", help="Rigid body fixed to the base: the poses are then platform-to-base."
)
@click.option(
    "--commands",
    type=click.Path(dir_okay=False),
    help="Commanded trajectory CSV (time_s,x_mm,...,gamma_deg).",
)
@click.option(
    "--robot", type=click.Path(dir_okay=False), help="Robot description TOML (stored with the run)."
)
@click.option(
    "--start-when-moves",
    "start_body",
    metavar="BODY",
    help="Start trigger: the commanded time 0 is the first frame in which this rigid body has moved "
    "more than --start-mm from where it was first seen.",
)
@click.option(
    "--start-mm", type=float, default=0.5, show_default=True, help="Movement of the trigger body, mm."
)
@click.option(
    "--start-at",
    "start_at_s",
    type=float,
    metavar="S",
    help="Explicit start: the commanded time 0 is S seconds after the first recorded frame.",
)
@click.option(
    "--model",
    type=click.Path(dir_okay=False),
    help="Error model (metro train): the live view shows its predicted error along --commands for the "
    "coming second.",
)
@click.option(
    "--reconnect",
    is_flag=True,
    help="On a lost connection, reconnect and resume; the gap is recorded as dropped frames.",
)
@click.option("--replace", is_flag=True, help="Replace an existing run of that name.")
@click.option(
    "--recover",
    is_flag=True,
    help="Only commit recordings a crash left beside the campaign (CAMPAIGN.record-RUN folders).",
)
def record(
    campaign: str,
    run: str | None,
    source: str | None,
    duration_s: float | None,
    frames: int | None,
    markers: str | None,
    bodies: str | None,
    platform_body: str | None,
    base_body: str | None,
    commands: str | None,
    robot: str | None,
    start_body: str | None,
    start_mm: float,
    start_at_s: float | None,
    model: str | None,
    reconnect: bool,
    replace: bool,
    recover: bool,
) -> None:
    """Record run RUN of CAMPAIGN live from Motive (NatNet) or QTM, until --duration, --frames or Ctrl-C.

    Frames are kept in CAMPAIGN.record-RUN/ as they arrive (at most 0.25 s at risk); at the
    end they become one ordinary run: markers as targets in mm (Motive streams metres) and,
    with --platform-body, that body's poses, with the frame numbers, the instrument's
    timestamps and the server in the provenance. Gaps in the frame numbers are dropped
    frames: counted, stored and reported, never filled. With --start-when-moves or
    --start-at, the start is recorded and the errors against --commands are aligned on it
    (the final line gives the matching `metro pose --align`). A recording killed on the way
    is committed by the next `metro record` on the campaign, or by --recover. Ctrl-C stops
    and keeps what came.

    \b
    Examples:
      metro record lab.h5 --run sine10 --source natnet://192.168.0.106 --duration 60 \\
          --platform-body Platform --base-body Base --commands sine10_commands.csv --start-when-moves Platform
      metro record lab.h5 --run static --source "natnet://10.0.0.5:1510?data_port=1511" --frames 1200
      metro record lab.h5 --run circle --source qtm://192.168.0.20 --duration 30 --platform-body Platform
      metro record lab.h5 --recover
    """
    from metro import workflows

    view = _LiveView(every_s=5.0)

    def recovered(result) -> None:
        click.echo(f"recovered a recording left by a crash: {result.summary()}")

    if recover:
        results = workflows.recover_recordings(campaign)
        for result in results:
            recovered(result)
        if not results:
            click.echo(f"{campaign}: no recording left to recover")
        return
    _check_usage(run, source, platform_body, base_body, duration_s, frames, start_body, start_at_s)
    options = workflows.RecordOptions(
        markers=_names(markers),
        bodies=_names(bodies),
        platform_body=platform_body,
        base_body=base_body,
        commands=commands,
        robot=robot,
        replace=replace,
        start_body=start_body,
        start_threshold_mm=start_mm,
        start_at_s=start_at_s,
        model=model,
    )
    stop = threading.Event()  # Ctrl-C stops the recording, which is then committed (not abandoned)
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        result = workflows.record_run(
            campaign,
            run,
            source,
            options,
            duration_s=duration_s,
            frames=frames,
            reconnect=reconnect,
            status_every_s=1.0 if view.tty else 0.5,
            on_status=view,
            on_recovered=recovered,
            stop=stop,
        )
    except workflows.RecordInterrupted as exc:  # Ctrl-C: one line saying what was kept, exit 130
        view.end()
        click.echo(f"interrupted; kept {exc.result.summary()}", err=True)
        raise click.exceptions.Exit(130) from None
    except workflows.ConnectionLost as exc:
        view.end()
        raise click.ClickException(f"{exc} (use --reconnect to resume after a loss)") from None
    except workflows.RunExistsError as exc:
        raise click.ClickException(f"{exc} (use --replace to overwrite it)") from None
    finally:
        signal.signal(signal.SIGINT, previous)
    view.end()
    click.echo(result.summary())
