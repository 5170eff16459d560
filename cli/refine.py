"""``metro refine``: the next command of an iterative-learning loop from a measured run."""

from __future__ import annotations

import json

import click

from ._progress import Activity


@click.command()
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--run", "run", required=True,
              help="Run that executed the current command (ingested with --commands, with poses).")
@click.option("--desired", "desired", required=True, type=click.Path(exists=True, dir_okay=False),
              help="Desired trajectory CSV (time_s,x_mm,...,gamma_deg): the run's time base.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Next command CSV to write (NEXT.csv; lineage in NEXT.lineage.json).")
@click.option("--gain", type=float, default=1.0, show_default=True,
              help="Learning gain: share of the measured error corrected per iteration; 0 < G <= 1 "
                   "never amplifies it.")
@click.option("--robot", "robot_path", type=click.Path(exists=True, dir_okay=False),
              help="Nominal robot TOML: stroke check and l1_mm..l6_mm columns [stroke checked with the "
                   "campaign's robot when stored].")
@click.option("--json", "as_json", is_flag=True, help="Print the iteration summary as JSON.")
def refine(campaign: str, run: str, desired: str, output: str, gain: float, robot_path: str | None,
           as_json: bool) -> None:
    """Compute the next command for DESIRED from the measured RUN (iterative learning).

    The measured error of RUN against DESIRED (desired - measured, on DESIRED's
    time base) is averaged over the trajectory's cycles, low-pass filtered
    without phase shift and added, times the gain, to the command RUN executed.
    The command is registered in CAMPAIGN under /refinement/<desired>/ with its
    lineage (source run, iteration); `metro info` shows the iteration history.
    Commands outside the stroke are refused; nothing is written on error.

    \b
    Examples:
      metro ingest it0/targets.c3d -o lab.h5 --run circle40_it0 --commands circle40.csv --layout L.toml --pose
      metro refine lab.h5 --run circle40_it0 --desired circle40.csv -o circle40_it1.csv
      # run circle40_it1.csv on the robot, measure, ingest as circle40_it1, then:
      metro refine lab.h5 --run circle40_it1 --desired circle40.csv -o circle40_it2.csv --robot robot.toml
    """
    from metro import workflows

    with Activity("refine", "learning the next command"):
        out = workflows.refine_run(campaign, run, desired, output, gain=gain, robot=robot_path)
    res = out.result
    if as_json:
        click.echo(json.dumps(out.lineage, indent=2, default=float))
        return
    s = res.stats
    floor = "" if s.noise_floor_mm is None else f", noise floor {s.noise_floor_mm:.4f} mm RMS"
    click.echo(f"{run}: executed iteration {out.executed_iteration} of {out.desired_name}; measured error "
               f"(desired - measured, {s.valid_samples} samples): RMS {s.rms_position_mm:.4f} mm, "
               f"mean {s.mean_position_mm:.4f} mm, max {s.max_position_mm:.4f} mm position{floor}")
    if res.previous is not None:
        click.echo(f"iteration before: RMS {res.previous.rms_position_mm:.4f} mm -> now "
                   f"{s.rms_position_mm:.4f} mm ({res.ratio:.3f}x): {res.status}")
    else:
        click.echo(f"status: {res.status}")
    if res.diverging:
        click.echo(f"WARNING: the learning diverges (measured error grew {res.ratio:.2f}x); lower --gain "
                   "and refine again from the best run", err=True)
    for note in res.notes:
        click.echo(f"note: {note}", err=True)
    avg = (f"{res.cycles_averaged} cycles of {res.period_s:g} s averaged" if res.period_s else
           "no cycle averaging")
    worst = max(abs(res.correction[:, :3]).max(), 0.0)
    click.echo(f"iteration {res.iteration}: gain {res.config.gain:g}, {avg}, Q-filter {res.cutoff_hz:g} Hz; "
               f"largest position correction {worst:.4f} mm")
    registered = f"; registered {out.group}" if out.group else ""
    click.echo(f"wrote {out.output} and {out.lineage_path}{registered}")
