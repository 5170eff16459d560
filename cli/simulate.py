"""``metro simulate``: run a commanded trajectory on a simulated "real" robot."""

from __future__ import annotations

import dataclasses
from typing import Any

import click

from ._defaults import LibraryDefault
from ._progress import Bar

_SPEC = "metro.kinematics:TrajectorySpec."
_EFFECTS = "metro.kinematics:NonGeometricEffects."
_AXES = ("x", "y", "z", "alpha", "beta", "gamma")


def _parse_formats(text: str, known: tuple[str, ...]) -> tuple[str, ...]:
    if text == "all":
        return known
    if text == "none":
        return ()
    chosen = tuple(f.strip() for f in text.split(",") if f.strip())
    unknown = [f for f in chosen if f not in known]
    if unknown:
        raise click.BadParameter(f"unknown format(s) {', '.join(unknown)}; expected all, none or "
                                 f"some of {', '.join(known)}", param_hint="--formats")
    return chosen


def _effects(preset: str, *, no_servo: bool, no_random_error: bool, no_noise: bool,
             **values: float | None) -> Any:
    """Return the NonGeometricEffects of the preset with the given option values changed.

    ``values`` are the effect options by field name of ``kinematics.NonGeometricEffects``
    (``None``: not given, the preset's value stays).
    """
    from metro import kinematics

    base = (kinematics.NonGeometricEffects.typical() if preset == "typical"
            else kinematics.NonGeometricEffects())
    changes: dict[str, object] = {k: v for k, v in values.items() if v is not None}
    if no_servo:
        changes["servo_gain_per_s"] = None
    if no_random_error:
        changes["random_error_mm"] = None
    changes["measurement_noise"] = not no_noise
    return dataclasses.replace(base, **changes)


def _parse_occlusions(specs: tuple[str, ...]) -> dict[str, list[int]]:
    hidden: dict[str, list[int]] = {}
    for spec in specs:
        target, _, frames = spec.partition(":")
        first, _, last = frames.partition("-")
        try:
            lo = int(first)
            hi = int(last) if last else lo
        except ValueError:
            raise click.BadParameter(f"expected ID:FRAME or ID:FIRST-LAST, got {spec!r}",
                                     param_hint="--occlude") from None
        if not target or lo < 0 or hi < lo:
            raise click.BadParameter(f"expected ID:FIRST-LAST with 0 <= FIRST <= LAST, got {spec!r}",
                                     param_hint="--occlude")
        hidden.setdefault(target, []).extend(range(lo, hi + 1))
    return hidden


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro simulate --trajectory sine --axis x --amplitude-mm 20 -o sim/sine20\n"
                      "  metro simulate --trajectory circle --radius-mm 40 --effects typical \\\n"
                      "      --formats qualisys-tsv,c3d -o sim/circle40")
@click.option("--robot", "robot_path", type=click.Path(dir_okay=False),
              help="Nominal robot TOML.  [default: sample_data/robots/lab_hexapod.toml]")
@click.option("--errors", "errors_path", type=click.Path(dir_okay=False),
              help="Geometric errors TOML of the real robot, e.g. "
                   "sample_data/errors/paper_table1.toml.  [default: none]")
@click.option("--trajectory", "source", cls=LibraryDefault, default_from=_SPEC + "source",
              metavar="sine|circle|FILE.csv",
              help="Generated sine or circle about the home pose, or a trajectory CSV "
                   "(time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg).")
@click.option("--axis", type=click.Choice(_AXES), cls=LibraryDefault, default_from=_SPEC + "axis",
              help="Sine: degree of freedom.")
@click.option("--amplitude-mm", type=float, cls=LibraryDefault, default_from=_SPEC + "amplitude_mm",
              help="Sine amplitude on x, y or z.")
@click.option("--amplitude-deg", type=float, cls=LibraryDefault, default_from=_SPEC + "amplitude_deg",
              help="Sine amplitude on alpha, beta or gamma.")
@click.option("--plane", type=click.Choice(["xy", "yz", "zx", "xz"]), cls=LibraryDefault,
              default_from=_SPEC + "plane", help="Circle: plane.")
@click.option("--radius-mm", type=float, cls=LibraryDefault, default_from=_SPEC + "radius_mm",
              help="Circle: radius.")
@click.option("--frequency-hz", type=float, cls=LibraryDefault, default_from=_SPEC + "frequency_hz")
@click.option("--cycles", type=float, cls=LibraryDefault, default_from=_SPEC + "cycles")
@click.option("--samples-per-cycle", type=int, cls=LibraryDefault, default_from=_SPEC + "samples_per_cycle")
@click.option("--effects", "preset", type=click.Choice(["none", "typical"]), default="none",
              show_default=True,
              help="Non-geometric effects preset; 'typical' = servo lag K_v 30/s, gain error 2e-4, "
                   "backlash 0.02 mm, leg stiffness 2e4 N/mm, random error 0.04 mm.  The options "
                   "below override single values.")
@click.option("--servo-gain", "servo_gain_per_s", type=float, metavar="PER_S",
              help="Servo velocity gain K_v [1/s].")
@click.option("--dead-time-s", type=float, help="Servo dead time [s].")
@click.option("--leg-gain-error", type=float, help="Relative actuator scale error, e.g. 2e-4.")
@click.option("--backlash-mm", type=float, help="Play width per leg [mm].")
@click.option("--stiffness-n-per-mm", "leg_stiffness_n_per_mm", type=float,
              help="Leg stiffness for gravity deflection [N/mm].")
@click.option("--payload-kg", type=float,
              help="Moving mass for the deflection [kg] (default: the effects preset's, 50).")
@click.option("--random-error-mm", type=float,
              help="Bound of the uniform random error on x, y, z (the paper: 0.04).")
@click.option("--no-servo", is_flag=True, help="Switch the servo lag off.")
@click.option("--no-random-error", is_flag=True, help="Switch the bounded random error off.")
@click.option("--no-noise", is_flag=True, help="No photogrammetric measurement noise.")
@click.option("--noise-floor-mm", type=float, cls=LibraryDefault, default_from=_EFFECTS + "noise_floor_mm",
              help="Measurement noise: constant part (standard uncertainty).")
@click.option("--noise-per-m-mm", type=float, cls=LibraryDefault, default_from=_EFFECTS + "noise_per_m_mm",
              help="Measurement noise: part per metre of distance to the camera.")
@click.option("--layout", "layout_path", type=click.Path(dir_okay=False),
              help="Target layout TOML.  [default: sample_data/layouts/default.toml]")
@click.option("--camera-distance-mm", type=float, cls=LibraryDefault,
              default_from="metro.kinematics:CameraSetup.distance_mm")
@click.option("--occlude", multiple=True, metavar="ID:FIRST-LAST",
              help="Hide a target in frames FIRST..LAST (0-based, inclusive); repeatable.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output directory.")
@click.option("--formats", default="all", show_default=True, metavar="all|none|F1,F2",
              help="Exports: points, points-per-epoch, qualisys-tsv, vicon-csv, c3d (targets); "
                   "qualisys-6d-tsv, optitrack-csv, tracker-csv (6-DoF body poses, Motive also markers).")
def simulate(robot_path: str | None, errors_path: str | None, preset: str, layout_path: str | None,
             camera_distance_mm: float, occlude: tuple[str, ...], seed: int, out_dir: str,
             formats: str, **options: Any) -> None:
    """Simulate a lab run: commands, real robot, camera, and the files a lab run produces.

    Commanded poses -> nominal IK -> actuator effects -> real-geometry FK -> targets
    seen by the camera -> noise.  Writes commands.csv (with l1_mm..l6_mm),
    truth.csv (actual poses), layout.toml, simulation.json (every parameter and the
    seed) and the target exports.  Nothing is written when an input is invalid.
    """
    from metro import core, kinematics

    try:
        from metro.metrology import ALL_FORMATS, write_simulated_run
    except ImportError:
        ALL_FORMATS, write_simulated_run = (), None  # noqa: N806 - ingestion layer not installed
    chosen = _parse_formats(formats, ALL_FORMATS)
    occlusions = _parse_occlusions(occlude)
    samples = kinematics.sample_data_dir()
    robot = kinematics.StewartPlatform.from_toml(robot_path or samples / "robots" / "lab_hexapod.toml")
    errors = kinematics.GeometricErrors.from_toml(errors_path) if errors_path else None
    layout = kinematics.TargetLayout.from_toml(layout_path or samples / "layouts" / "default.toml")
    spec = kinematics.TrajectorySpec(**{f.name: options.pop(f.name)
                                        for f in dataclasses.fields(kinematics.TrajectorySpec)})
    commanded, info = kinematics.trajectory_from_spec(spec, robot)
    effects = _effects(preset, **options)
    camera = kinematics.CameraSetup(distance_mm=camera_distance_mm)
    with Bar("simulate", 2, "stage") as bar:
        bar.set(0, note=f"simulating {len(commanded)} samples")
        result = kinematics.simulate(robot, commanded, errors=errors, effects=effects, layout=layout,
                                     camera=camera, seed=seed, occlusions=occlusions,
                                     trajectory_info=info)
        bar.set(1, note=f"writing the commands, truth and {len(chosen)} export format(s)")
        with core.atomic_directory(out_dir) as staging:
            if write_simulated_run is None:
                written = kinematics.write_ground_truth(result, staging)
            else:
                written = write_simulated_run(result, staging, chosen)
        bar.update()
    names = sorted({p.name for p in written.values()})
    summary = result.summary()
    worst = summary["max_abs_error"]
    click.echo(f"simulated {summary['samples']} samples ({summary['duration_s']:g} s) of "
               f"{info['kind']} on {robot.name}; max |pose error| "
               f"x {worst['x_mm']:.4f}, y {worst['y_mm']:.4f}, z {worst['z_mm']:.4f} mm, "
               f"alpha {worst['alpha_deg']:.4f}, beta {worst['beta_deg']:.4f}, "
               f"gamma {worst['gamma_deg']:.4f} deg")
    if write_simulated_run is None:
        click.echo("target exports skipped: metrology.write_simulated_run is not available")
    click.echo(f"wrote {len(names)} outputs to {out_dir}: {', '.join(names)}")
