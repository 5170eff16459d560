"""``metro info``: summarise a campaign file."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command(epilog="Examples:\n\n\b\n  metro info lab.h5\n  metro info lab.h5 --json")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def info(campaign: str, as_json: bool) -> None:
    """Show CAMPAIGN's schema, metadata and runs (parts, frames, flags, alignment).

    Refined trajectories (`metro refine`) are listed with their measured error per
    iteration, whether the loop converges, and a warning when it diverged.
    """
    from metro import metrology, workflows

    summary = workflows.campaign_info(campaign)  # the refinement history included: one open
    if as_json:
        click.echo(json.dumps(summary, indent=2, sort_keys=True, default=str))
        return
    root = summary["root"]
    click.echo(f"{summary['file']}: {root.get('schema')} v{root.get('schema_version')}, "
               f"created {root.get('created_utc')} by {root.get('creator')}, {summary['size_bytes']} bytes"
               + (f" (index and {summary['run_files']} run file(s) in {Path(summary['file']).name}.d/)"
                  if summary.get("run_files") else ""))
    for key, value in sorted(summary["metadata"].items()):
        click.echo(f"  {key}: {_readable(value)}")
    click.echo(f"{len(summary['runs'])} run(s)")
    for name, entry in sorted(summary["runs"].items()):
        parts = ", ".join(entry["parts"]) or "empty"
        click.echo(f"- {name}: {parts}")
        timing = _timing(entry)
        details = [timing] if timing else []
        if "target_rows" in entry:
            details.append(f"{entry['target_rows']} target rows ({entry.get('format')})")
        for cut in entry.get("truncated") or []:
            details.append(f"TRUNCATED input accepted: {cut['path']}: {cut['field']} declares "
                           f"{cut['declared_frames']} frames, the file holds {cut['found_frames']}")
        if "dropped_frames" in entry:
            dropped = entry["dropped_frames"]
            details.append(f"recorded live: {dropped['count']} dropped frame(s) in {dropped['gaps']} gap(s) "
                           "(not interpolated)")
        if "frames" in entry:
            details.append(f"{entry['frames']} pose frames, {entry['clean_frames']} unflagged, "
                           f"uncertainty {entry['uncertainty']}")
        if "error_frames_valid" in entry:
            details.append(f"{entry['error_frames_valid']} error frames ({entry['alignment']}, "
                           f"offset {entry['offset_s']} s)")
        if "trajectory_kind" in entry:
            details.append(f"trajectory {entry['trajectory_kind']}")
        if entry.get("predictions"):
            details.append(f"predictions: {', '.join(entry['predictions'])}")
        for detail in details:
            click.echo(f"    {detail}")
    if summary["groups"]:
        click.echo(f"other groups: {', '.join(summary['groups'])}")
    for name, steps in summary["refinement"].items():
        _echo_refinement(name, [metrology.RefinementStep(**step) for step in steps])


def _echo_refinement(name: str, steps: list) -> None:
    """Print the measured error per iteration of one refined desired trajectory."""
    click.echo(f"refinement of {name}: {len(steps)} measured iteration(s)")
    for step in steps:
        floor = "" if step.noise_floor_mm is None else f", noise floor {step.noise_floor_mm:.4f} mm"
        click.echo(f"  iteration {step.measured_iteration} (run {step.run}): measured error RMS "
                   f"{step.rms_position_mm:.4f} mm, mean {step.mean_position_mm:.4f} mm, max "
                   f"{step.max_position_mm:.4f} mm position{floor}; {step.status}; gain {step.gain:g} "
                   f"-> command of iteration {step.next_iteration}")
    last = steps[-1]
    if any(step.diverging for step in steps):
        bad = ", ".join(str(s.measured_iteration) for s in steps if s.diverging)
        click.echo(f"  WARNING: the learning diverged (measured error grew at iteration {bad}); "
                   "lower the gain and refine from the best run")
    elif len(steps) > 1:
        trend = "converging" if last.rms_position_mm < steps[0].rms_position_mm else "not converging"
        click.echo(f"  {trend}: {steps[0].rms_position_mm:.4f} -> {last.rms_position_mm:.4f} mm RMS over "
                   f"{len(steps)} measured iterations; iteration {last.next_iteration} not measured yet")


def _readable(value) -> str:
    """Render a metadata value as text: mappings as ``key value`` pairs, lists comma-separated."""
    if isinstance(value, dict):
        return "; ".join(f"{key} {_readable(item)}" for key, item in value.items())
    if isinstance(value, (list, tuple)):
        return ", ".join(_readable(item) for item in value)
    return str(value)


def _timing(entry: dict) -> str:
    """Describe the frames, rate (Hz) and duration (s) of a run (poses, targets' time span)."""
    span = entry.get("time_span_s")
    frames = entry.get("frames")
    if frames is None and span is None:
        return ""
    if span is None:
        return f"{frames} frames"
    duration = float(span[1]) - float(span[0])
    if frames is None:
        return f"duration {duration:.3f} s (frames: run `metro pose` for the count)"
    rate = f", {(frames - 1) / duration:.4g} Hz" if frames > 1 and duration > 0 else ""
    return f"{frames} frames{rate}, duration {duration:.3f} s"
