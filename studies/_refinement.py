"""The closed-loop refinement study behind ``metro reproduce refinement`` (docs/compensation.md).

A simulated robot that differs from every model of it is driven through the lab's
own file path, iteration after iteration::

    command CSV -> kinematics.simulate -> metrology.write_simulated_run (C3D export)
      -> workflows.ingest_run (+ poses, errors against the executed command)
      -> workflows.refine_run (next command CSV, lineage in the campaign) -> ...

Plant ("today's robot"): the paper's Table 1 geometric errors plus further joint
and length errors (normal, 0.05 mm) that no model saw, servo lag (30 1/s, 10 ms
dead time), backlash (0.02 mm per leg) and an actuator gain error (5e-4).
Model ("what the lab learned earlier"): a learned error predictor (linear: pose,
velocity, quadratic features) trained on sine-x and circle-xy runs (30 mm) of the
robot as it was then: Table 1 errors only, no dynamics.

For each trajectory (circle xy and a multi-axis figure-eight, 40 mm, 0.1 Hz,
10 cycles of 40 samples) the study measures:

* ``none``: the uncompensated desired trajectory (ILC iteration 0);
* ``iterative (model)``: model-based ``iterative`` compensation, run and measured once;
* ``iterative (model of today's robot)``: the same with a predictor trained on two
  runs of the study's robot itself (a reference: the model a lab would have after
  re-identifying; not what the goal compares with);
* ILC iterations 1..N from the uncompensated command (``metro refine``, gain 1).

Scores: the *true* position error (noise-free simulated pose minus desired,
Euclidean x, y, z) over the steady state (cycles 2..10), and the *measured*
error RMS over all samples as ``metro refine`` reports it, beside the
measurement noise floor: the RMS of the position noise stated by the pose
uncertainty (``sqrt(mean trace(cov_xyz))`` over the run's frames, linear
propagation of the instrument figure 5 um + 10 um/m).  A last run repeats the
circle with a deliberately unstable gain (2.5) to show the divergence warning.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from metro import metrology, models
from metro.core import atomic_path
from metro.kinematics import (
    GeometricErrors,
    NonGeometricEffects,
    StewartPlatform,
    Trajectory,
    circle_trajectory,
    figure_eight_trajectory,
    sample_data_dir,
    simulate,
    sine_trajectory,
)
from metro.models import CompensationError
from metro.workflows import RunFiles, ingest_run, refine_run
from metro.workflows._refine import _noise_floor_mm, _on_time_base

TRAJECTORIES: tuple[str, ...] = ("circle", "eight")
AMPLITUDE_MM = 40.0
FREQUENCY_HZ = 0.1
SETTLE_CYCLES = 1
PLANT_EFFECTS = {"servo_gain_per_s": 30.0, "dead_time_s": 0.01, "backlash_mm": 0.02,
                 "leg_gain_error": 5e-4}
EXTRA_GEOMETRIC_SIGMA_MM = 0.05
UNSTABLE_GAIN = 2.5
GOAL_TRUE_MEAN_MM = 0.04


@dataclass(frozen=True)
class RefinementRow:
    """One measured run of the study.

    Attributes
    ----------
    trajectory : str
        ``circle`` or ``eight``.
    method : str
        ``none``, ``iterative (model)``, ``iterative (model of today's robot)``, ``ILC``
        or ``ILC (gain 2.5)``.
    iteration : int
        ILC iteration the run executed (0: the desired trajectory; -1 for the model).
    true_mean_mm, true_max_mm : float
        True position error, steady state.
    measured_rms_mm : float
        Measured position error RMS (all valid samples).
    noise_floor_mm : float or None
        RMS position noise of the measurement.
    status : str
        ``metro refine``'s verdict on this measured iteration.
    """

    trajectory: str
    method: str
    iteration: int
    true_mean_mm: float
    true_max_mm: float
    measured_rms_mm: float
    noise_floor_mm: float | None
    status: str


@dataclass(frozen=True)
class RefinementStudy:
    """All rows and settings of the study."""

    rows: list[RefinementRow]
    parameters: dict = field(default_factory=dict)

    def goals(self) -> dict[str, bool]:
        """Whether each goal of issue #16 holds on these rows."""
        out = {}
        for traj in dict.fromkeys(r.trajectory for r in self.rows):
            ilc = {r.iteration: r for r in self.rows if r.trajectory == traj and r.method == "ILC"}
            model = [r for r in self.rows if r.trajectory == traj and r.method == "iterative (model)"]
            # the goal compares with the model the lab has (trained before the robot changed)
            third = ilc.get(3)
            if third is None:
                continue
            out[f"{traj}: true mean <= {GOAL_TRUE_MEAN_MM} mm after 3 refinements"] = \
                third.true_mean_mm <= GOAL_TRUE_MEAN_MM
            if model:
                out[f"{traj}: below model-based iterative"] = third.true_mean_mm < model[0].true_mean_mm
            out[f"{traj}: never diverges"] = not any(r.status == "diverging" for r in ilc.values())
            out[f"{traj}: measured error at the noise floor"] = third.status == "at noise floor"
        unstable = [r for r in self.rows if r.method.startswith("ILC (gain")]
        if unstable:
            out["too-high gain detected as diverging"] = any(r.status == "diverging" for r in unstable)
        return out

    def markdown(self) -> str:
        """Return the convergence tables (one per trajectory) and the goals as markdown."""
        lines = ["True position error (noise-free simulated pose - desired, steady state, cycles "
                 f"{SETTLE_CYCLES + 1}..) and measured error RMS (all samples, as `metro refine` "
                 "reports it) per measured run, mm.", ""]
        for traj in dict.fromkeys(r.trajectory for r in self.rows):
            label = {"circle": f"circle xy, r = {AMPLITUDE_MM:g} mm",
                     "eight": f"figure-eight xy, A = {AMPLITUDE_MM:g} mm, with rotations"}[traj]
            lines += [f"#### {label}", "",
                      "| command | iteration | true mean | true max | measured RMS | noise floor RMS "
                      "| verdict |", "|---|---|---|---|---|---|---|"]
            for r in [r for r in self.rows if r.trajectory == traj]:
                floor = "—" if r.noise_floor_mm is None else f"{r.noise_floor_mm:.4f}"
                it = "—" if r.iteration < 0 else str(r.iteration)
                lines.append(f"| {r.method} | {it} | {r.true_mean_mm:.4f} | {r.true_max_mm:.4f} | "
                             f"{r.measured_rms_mm:.4f} | {floor} | {r.status} |")
            lines.append("")
        lines += ["Goals:", ""] + [f"- {'met' if ok else 'NOT met'}: {g}" for g, ok in self.goals().items()]
        lines += ["", "Settings: " + json.dumps(self.parameters, sort_keys=True), ""]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return {"parameters": self.parameters, "rows": [r.__dict__ for r in self.rows],
                "goals": self.goals()}


def plant_setup(table1: GeometricErrors, seed: int = 0) -> tuple[GeometricErrors, NonGeometricEffects]:
    """Return the study's robot: Table 1 + unseen geometric errors, lag, backlash, gain error.

    Parameters
    ----------
    table1 : GeometricErrors
    seed : int
        Seeds the unseen geometric errors.

    Returns
    -------
    errors : GeometricErrors
    effects : NonGeometricEffects
    """
    extra = GeometricErrors.random(np.random.default_rng(10_000 + seed), EXTRA_GEOMETRIC_SIGMA_MM,
                                   EXTRA_GEOMETRIC_SIGMA_MM)
    errors = GeometricErrors(delta_a_mm=table1.delta_a_mm + extra.delta_a_mm,
                             delta_b_mm=table1.delta_b_mm + extra.delta_b_mm,
                             delta_l_mm=table1.delta_l_mm + extra.delta_l_mm,
                             source=f"{table1.source} + unseen joint/length errors "
                                    f"(sigma {EXTRA_GEOMETRIC_SIGMA_MM} mm)")
    return errors, NonGeometricEffects(**PLANT_EFFECTS)


class _Lab:
    """A simulated robot measured through files into one campaign."""

    def __init__(self, robot: StewartPlatform, robot_path: Path, errors: GeometricErrors,
                 effects: NonGeometricEffects, workdir: Path, campaign: Path) -> None:
        self.robot, self.robot_path = robot, robot_path
        self.errors, self.effects = errors, effects
        self.workdir, self.campaign = workdir, campaign

    def run(self, name: str, command_csv: Path, seed: int) -> np.ndarray:
        """Execute a command file, measure it into the campaign; return the true poses (N, 6)."""
        from metro.metrology import PoseOptions, write_simulated_run

        command = Trajectory.from_csv(command_csv)
        result = simulate(self.robot, command, errors=self.errors, effects=self.effects, seed=seed)
        out = self.workdir / name
        files = write_simulated_run(result, out, formats=("c3d",))
        ingest_run(self.campaign, files["c3d"], name, pose=PoseOptions(),
                   files=RunFiles(commands=command_csv, layout=out / "layout.toml", robot=self.robot_path))
        return result.actual


def _true_error(desired: Trajectory, actual: np.ndarray) -> tuple[float, float]:
    scored = desired.time_s >= desired.time_s[0] + SETTLE_CYCLES / FREQUENCY_HZ
    err = np.linalg.norm((actual - desired.poses)[scored, :3], axis=1)
    return float(err.mean()), float(err.max())


def _measured(campaign: Path, run: str, desired_csv: Path) -> tuple[float, float | None]:
    """Measured position error RMS of a run against the desired trajectory, and the noise floor."""
    data = metrology.Campaign(campaign).read_run(run, parts=("poses", "errors"))
    desired = Trajectory.from_csv(desired_csv)
    measured = _on_time_base(desired.time_s, data.errors.time_s + data.errors.offset_s,
                             data.errors.measured, data.errors.valid)
    floor = _noise_floor_mm(data.poses, data.poses.valid)
    stats = models.ErrorStats.from_error(desired.poses - measured, floor)
    return stats.rms_position_mm, floor


def _train_model(lab: _Lab, cycles: int, seed: int) -> object:
    rows = []
    for k, traj in enumerate((sine_trajectory("x", 30.0, cycles=cycles, center=lab.robot),
                              circle_trajectory("xy", 30.0, cycles=cycles, center=lab.robot))):
        path = lab.workdir / f"train{k}.csv"
        traj.to_csv(path)
        lab.run(f"train{k}", path, seed + 900 + k)
        rows.append(f"train{k}")
    camp = metrology.Campaign(lab.campaign)
    config = models.ModelConfig.for_kind("linear", base_features="pose+velocity+quadratic")
    return models.train([camp.read_run(n) for n in rows], config, seed=0)


def run_study(robot_path: str | Path | None = None, errors_path: str | Path | None = None,
              iterations: int = 4, seed: int = 0, cycles: int = 10,
              progress: object | None = None) -> RefinementStudy:
    """Run the closed-loop refinement study.

    Parameters
    ----------
    robot_path, errors_path : str or Path, optional
        Nominal robot and Table 1 errors (default: ``sample_data``).
    iterations : int
        Measured ILC refinements per trajectory (>= 3 for the goals).
    seed : int
    cycles : int
        Cycles per run.
    progress : callable, optional
        Called with one line of text per measured run.

    Returns
    -------
    RefinementStudy
    """
    say = progress or (lambda _line: None)
    samples = sample_data_dir()
    robot_path = Path(robot_path or samples / "robots" / "lab_hexapod.toml")
    robot = StewartPlatform.from_toml(robot_path)
    table1 = GeometricErrors.from_toml(errors_path or samples / "errors" / "paper_table1.toml")
    errors, effects = plant_setup(table1, seed)
    rows: list[RefinementRow] = []
    with tempfile.TemporaryDirectory(prefix="metro-refine-") as tmp:
        work = Path(tmp)
        campaign = work / "refinement.h5"
        then = _Lab(robot, robot_path, table1, NonGeometricEffects(), work / "then", work / "then.h5")
        model = _train_model(then, cycles, seed)
        say("trained the error model on the robot as it was (Table 1 errors, no dynamics)")
        lab = _Lab(robot, robot_path, errors, effects, work / "now", campaign)
        today = _train_model(_Lab(robot, robot_path, errors, effects, work / "today", work / "today.h5"),
                             cycles, seed + 1)
        say("trained a second error model on today's robot (for reference)")
        models_by = {"iterative (model)": model, "iterative (model of today's robot)": today}
        desired_by = {"circle": circle_trajectory("xy", AMPLITUDE_MM, FREQUENCY_HZ, cycles, center=robot),
                      "eight": figure_eight_trajectory("xy", AMPLITUDE_MM, FREQUENCY_HZ, cycles,
                                                       center=robot, rotation_deg=(1.5, 0.0, 2.0))}
        plans = [(traj, "ILC", 1.0, iterations) for traj in TRAJECTORIES]
        plans.append(("circle", f"ILC (gain {UNSTABLE_GAIN:g})", UNSTABLE_GAIN, 3))
        for p_index, (traj, method, gain, count) in enumerate(plans):
            desired = desired_by[traj]
            tag = traj if gain == 1.0 else f"{traj}_gain{UNSTABLE_GAIN:g}".replace(".", "p")
            desired_csv = work / f"{tag}.csv"
            desired.to_csv(desired_csv)
            base_seed = seed + 100 * (p_index + 1)
            for m_index, (label, used) in enumerate(models_by.items() if gain == 1.0 else ()):
                comp = models.compensate("iterative", desired.time_s, desired.poses, model=used, robot=robot)
                comp_csv = work / f"{tag}_model{m_index}.csv"
                comp.write_csv(comp_csv)
                actual = lab.run(f"{tag}_model{m_index}", comp_csv, base_seed + 50 + m_index)
                mean, worst = _true_error(desired, actual)
                rms, floor = _measured(campaign, f"{tag}_model{m_index}", desired_csv)
                rows.append(RefinementRow(traj, label, -1, mean, worst, rms, floor,
                                          "model converged" if comp.converged else "model not converged"))
                say(f"{traj}: {label}, true mean {mean:.4f} mm")
            command_csv = desired_csv
            for k in range(count + 1):
                run = f"{tag}_it{k}"
                actual = lab.run(run, command_csv, base_seed + k)
                mean, worst = _true_error(desired, actual)
                next_csv = work / f"{tag}_it{k + 1}.csv"
                out = refine_run(campaign, run, desired_csv, next_csv,
                                 config=models.RefineConfig(gain=gain), robot=robot_path)
                res = out.result
                label = "none" if k == 0 and gain == 1.0 else method
                rows.append(RefinementRow(traj, label, k, mean, worst, res.stats.rms_position_mm,
                                          res.stats.noise_floor_mm, res.status))
                say(f"{traj} {method} iteration {k}: true mean {mean:.4f} mm, measured RMS "
                    f"{res.stats.rms_position_mm:.4f} mm ({res.status})")
                command_csv = next_csv
    parameters = {"robot": robot.name, "seed": seed, "cycles": cycles, "samples_per_cycle": 40,
                  "frequency_hz": FREQUENCY_HZ, "amplitude_mm": AMPLITUDE_MM, "iterations": iterations,
                  "plant": {"geometric": f"Table 1 + normal {EXTRA_GEOMETRIC_SIGMA_MM} mm joint and length "
                                         "errors", **PLANT_EFFECTS},
                  "model": "linear (pose+velocity+quadratic), trained on sine x and circle xy 30 mm of "
                           "Table 1 errors without dynamics",
                  "ilc": {"gain": 1.0, "unstable_gain": UNSTABLE_GAIN,
                          "q_filter": "Butterworth 2, zero phase, cut-off fs/8 (0.5 Hz)",
                          "cycle_average": True},
                  "export_format": "c3d",
                  "noise_floor": "sqrt(mean over frames of trace(cov_xyz)) of the measured poses"}
    return RefinementStudy(rows=rows, parameters=parameters)


BEGIN_MARK = "<!-- BEGIN refinement -->"
END_MARK = "<!-- END refinement -->"


def write_study(study: RefinementStudy, out_dir: str | Path,
                results_md: str | Path | None = None) -> list[Path]:
    """Write ``refinement_tables.md`` and ``refinement_study.json``; optionally fill a results block.

    Parameters
    ----------
    study : RefinementStudy
    out_dir : str or Path
    results_md : str or Path, optional
        Markdown file with a ``<!-- BEGIN refinement -->`` ... ``<!-- END refinement -->``
        block; only the block is replaced.

    Returns
    -------
    list of Path
    """
    out_dir = Path(out_dir)
    doc = None
    if results_md is not None:
        results_md = Path(results_md)
        doc = results_md.read_text(encoding="utf-8")
        if doc.find(BEGIN_MARK) < 0 or doc.find(END_MARK) < doc.find(BEGIN_MARK):
            raise CompensationError(f"{results_md}: no {BEGIN_MARK} ... {END_MARK} block")
    out_dir.mkdir(parents=True, exist_ok=True)
    text = study.markdown()
    written = []
    for name, content in (("refinement_tables.md", text),
                          ("refinement_study.json", json.dumps(study.as_dict(), indent=2) + "\n")):
        with atomic_path(out_dir / name) as tmp:
            tmp.write_text(content, encoding="utf-8")
        written.append(out_dir / name)
    if doc is not None:
        start, end = doc.find(BEGIN_MARK), doc.find(END_MARK)
        block = ("## Closing the loop: iterative learning from measured runs (output of "
                 "`metro reproduce refinement`)\n\nMethod: docs/compensation.md, "
                 "\"Iterative learning\".\n\n" + text)
        with atomic_path(results_md) as tmp:
            tmp.write_text(doc[:start + len(BEGIN_MARK)] + "\n" + block + "\n" + doc[end:], encoding="utf-8")
        written.append(results_md)
    return written
