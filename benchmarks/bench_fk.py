"""Forward-kinematics throughput: batched solver vs a per-pose scipy least_squares loop.

N random reachable poses of the sample robot (uniform in x, y +-60 mm, z 560-640 mm,
angles +-6 deg, kept where every leg is within the stroke).  The batched solver runs
on all N from the home pose (and, second, from warm guesses 1 mm / 0.1 deg off); the
baseline, ``scipy.optimize.least_squares`` with the analytic Jacobian called once per
pose from home, is timed on a random subset of those poses and its rate stated as such.
Goal (issue #2): >= 1,000,000 poses/s and >= 500x the loop.  Rates are the best of
several repeats (the machine is shared: a single run can be much slower).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from kinematics import StewartPlatform

ROBOT = Path(__file__).resolve().parent.parent / "sample_data" / "robots" / "lab_hexapod.toml"


def _poses(robot: StewartPlatform, rng: np.random.Generator, n: int) -> np.ndarray:
    out = []
    while sum(len(p) for p in out) < n:
        m = 2 * n
        cand = np.column_stack([rng.uniform(-60, 60, m), rng.uniform(-60, 60, m),
                                rng.uniform(560, 640, m), rng.uniform(-6, 6, (m, 3))])
        out.append(cand[robot.within_stroke(robot.inverse(cand))])
    return np.concatenate(out)[:n]


def _best_rate(fn, n: int, repeats: int) -> tuple[float, object]:
    best, result = 0.0, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = max(best, n / (time.perf_counter() - start))
    return best, result


def main(quick: bool = False) -> None:
    robot = StewartPlatform.from_toml(ROBOT)
    rng = np.random.default_rng(2026)
    n = 20_000 if quick else 100_000
    n_loop = 200 if quick else 1_000
    poses = _poses(robot, rng, n)
    lengths = robot.inverse(poses)
    print(f"robot {robot.name}; {n} random reachable poses; {os.cpu_count()} CPU(s)")

    for label, initial in (("from home", robot.home_pose),
                           ("warm (1 mm / 0.1 deg off)",
                            poses + rng.normal(0, [1, 1, 1, 0.1, 0.1, 0.1], poses.shape))):
        rate, result = _best_rate(lambda initial=initial: robot.forward(lengths, initial=initial),
                                  n, repeats=2 if quick else 5)
        error = np.abs(result.poses - poses)
        print(f"batched forward, {label}: {rate:,.0f} poses/s; converged {result.converged.mean():.2%}; "
              f"max error {error[:, :3].max():.2e} mm, {error[:, 3:].max():.2e} deg; "
              f"iterations mean {result.iterations.mean():.2f}, max {result.iterations.max()}")
        if label == "from home":
            batched_rate = rate
    threads = os.cpu_count() or 1
    threaded_rate, _ = _best_rate(lambda: robot.forward(lengths, workers=threads), n,
                                  repeats=2 if quick else 5)
    print(f"batched forward, from home, {threads} threads: {threaded_rate:,.0f} poses/s")

    subset = rng.choice(n, n_loop, replace=False)

    def loop() -> np.ndarray:
        out = np.empty((n_loop, 6))
        for k, row in enumerate(subset):
            target = lengths[row]
            fit = least_squares(lambda q, target=target: robot.inverse(q)[0] - target,
                                robot.home_pose, jac=lambda q: robot.jacobian(q)[0], method="lm",
                                xtol=1e-14, ftol=1e-14, gtol=1e-14)
            out[k] = fit.x
        return out

    loop_rate, loop_poses = _best_rate(loop, n_loop, repeats=1)
    loop_error = np.abs(loop_poses - poses[subset]).max()
    print(f"baseline: scipy least_squares (lm, analytic Jacobian) per pose: {loop_rate:,.0f} poses/s "
          f"(timed on a random subset of {n_loop} of the poses; max error {loop_error:.2e})")
    best = max(batched_rate, threaded_rate)
    print(f"ratio batched / loop: {batched_rate / loop_rate:,.0f}x (1 thread, the default), "
          f"{threaded_rate / loop_rate:,.0f}x with {threads} threads (goal >= 500x); "
          f"batched goal >= 1,000,000 poses/s: {'met' if best >= 1e6 else 'not met'} "
          f"(best {best:,.0f} poses/s)")


if __name__ == "__main__":
    main()
