"""Certificate leftovers of #15: the instrument's budget split, orientation AT/RT at the ISO
correspondence points, the ISO cube test of a laser tracker on page 1, number formats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metro import reports
from metro.core import matrices_from_poses
from metro.kinematics import StewartPlatform, TargetLayout
from metro.metrology import InstrumentModel, TargetTable, derive_poses
from metro.reports import path_performance

# ---------------------------------------------------------------------------- 1. budget split


def _targets(robot: StewartPlatform, truth: np.ndarray, layout: TargetLayout, base2cam) -> np.ndarray:
    """Noise-free targets (F, n, 3) in a camera frame for the given platform2base poses."""
    base_k, platform_k = robot.target_frames()
    base2cam = matrices_from_poses(base2cam)[0]
    platform2cam = base2cam @ np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k
    base = np.einsum("ij,nj->ni", base2cam[:3, :3], layout.base_positions_mm) + base2cam[:3, 3]
    platform = (np.einsum("fij,nj->fni", platform2cam[:, :3, :3], layout.platform_positions_mm)
                + platform2cam[:, None, :3, 3])
    return np.concatenate([np.broadcast_to(base, (truth.shape[0], *base.shape)), platform], axis=1)


def _pose_run(robot, distance_mm: float, rng, export_sigma_mm: float | None = None,
              noise_scale: float = 1.0, gate_k: float = 3.0):
    """A circle run of 3 cycles seen from ``distance_mm``; targets without export sigmas unless given."""
    layout = TargetLayout.circle()
    n = 240
    t = np.arange(n) * 0.05
    truth = np.tile(robot.home_pose, (n, 1))
    truth[:, 0] += 20 * np.cos(2 * np.pi * t / 4.0)
    truth[:, 1] += 20 * np.sin(2 * np.pi * t / 4.0)
    xyz = _targets(robot, truth, layout, [150.0, distance_mm, 900.0, -70.0, 5.0, 10.0])
    instrument = InstrumentModel(constant_mm=0.005, per_metre_mm=0.010, name="test camera")
    sigma = instrument.standard_uncertainty_mm(xyz.transpose(2, 0, 1))          # (F, n)
    noisy = xyz + rng.normal(size=xyz.shape) * sigma[..., None] * noise_scale
    table = TargetTable.from_arrays(np.arange(n), t, layout.target_ids, noisy,
                                    sigma_mm=None if export_sigma_mm is None
                                    else np.full(xyz.shape[:2], export_sigma_mm))
    series = derive_poses(table, layout.base_ids, layout.platform_ids, robot=robot, instrument=instrument,
                          gate_k=gate_k)
    commanded = truth
    run = reports.RunInput(name=f"circle at {distance_mm / 1000:g} m", attrs={"trajectory_kind": "circle",
                                                                          "period_s": 4.0},
                           time_s=t, measured=series.poses, commanded=commanded, valid=series.valid,
                           flags=series.flags, covariance=series.covariance,
                           expanded_uncertainty=series.expanded_uncertainty,
                           covariance_parts=series.parameters["covariance_parts"])
    return series, run


def _results(run) -> dict[str, reports.Result]:
    ctx = reports.Context(reports.ReportInputs("x.h5", runs=(run,)), reports.Specification.none())
    return {r.key: r for r in reports.characteristics(ctx)}


def test_instrument_parts_combine_to_the_pose_uncertainty_and_the_distance_term_grows(sample_robot):
    near_series, near = _pose_run(sample_robot, -1500.0, np.random.default_rng(1))
    _, far = _pose_run(sample_robot, -6000.0, np.random.default_rng(1))
    parts = near_series.parameters["covariance_parts"]
    total = np.array(parts["total"])
    # the stored parts are the parts of the same covariance: constant + distance = total (no export sigma)
    np.testing.assert_allclose(np.array(parts["instrument_constant"]) + np.array(parts["instrument_distance"])
                               + np.array(parts["instrument_linear_sum"]), total, rtol=1e-9, atol=1e-15)
    assert np.abs(np.array(parts["export"])).max() < 1e-9 * np.abs(total).max()
    assert parts["mean_target_distance_m"] == pytest.approx(1.6, abs=0.4)
    lines = {}
    for run in (near, far):
        results = _results(run)
        at = results["AT_p_mm"]
        instrument = [c for c in at.contributions if c.name.startswith("instrument")]
        terms = [c.name.split(": ")[1].split()[0] for c in instrument]
        assert terms == ["constant", "distance", "cross"]
        assert all(c.sensitivity == 1.0 and c.kind == "B" for c in instrument)
        # combined in quadrature to the pose's own u in its worst direction (as the single line was)
        cov = run.covariance[run.usable].mean(axis=0)
        u_pose = math.sqrt(np.linalg.eigvalsh(cov[:3, :3]).max())
        assert math.sqrt(sum(c.u ** 2 for c in instrument)) == pytest.approx(u_pose, rel=1e-9)
        fit = [c for c in at.contributions if c.name.startswith("target fit residuals")]
        assert len(fit) == 1
        assert fit[0].name.endswith(", consistent")
        assert fit[0].u == 0.0
        u_c = math.sqrt(u_pose ** 2 + [c.u for c in at.contributions if c.kind == "A"
                                       and c.name.startswith("cycles")][0] ** 2)
        assert at.standard_u == pytest.approx(u_c, rel=1e-9)
        lines[run.name] = {c.name.split(": ")[1].split()[0]: c.u for c in instrument}
    near_u, far_u = lines[near.name], lines[far.name]
    # the constant term a = 5 µm does not depend on the distance; b L = 10 µm/m · L grows with it
    assert far_u["distance"] > 2.5 * near_u["distance"]
    assert far_u["constant"] == pytest.approx(near_u["constant"], rel=0.05)
    assert far_u["distance"] > far_u["constant"]
    # the cross term of the linear sum: 2 u_a u_b for targets at (nearly) one distance
    for u in (near_u, far_u):
        assert u["cross"] == pytest.approx(math.sqrt(2 * u["constant"] * u["distance"]), rel=0.05)


def test_export_sigmas_are_their_own_line_and_excess_fit_scatter_is_counted(sample_robot):
    # the export states 15 µm per coordinate; the targets scatter 1.5 times more (gate opened wide)
    _, run = _pose_run(sample_robot, -1500.0, np.random.default_rng(2), export_sigma_mm=0.015,
                       noise_scale=1.5 * 0.015 / 0.021, gate_k=20.0)
    at = _results(run)["AT_p_mm"]
    names = [c.name for c in at.contributions]
    assert names[0] == "export: per-target uncertainties"
    assert not any(n.startswith("instrument") for n in names)
    fit = next(c for c in at.contributions if c.name.startswith("target fit residuals"))
    assert "more scatter than stated" in fit.name
    s0 = float(fit.name.split("s0 = ")[1].split(",")[0])
    assert int(fit.name.split("ν = ")[1].split(",")[0]) == 240 * 4  # 240 frames, 2 rings of 4: 2·4 − 6 each
    assert s0 == pytest.approx(1.5, abs=0.1)
    # the excess variance (s0² − 1) u² is added on top of the export's line
    export = at.contributions[0]
    assert fit.u == pytest.approx(export.u * math.sqrt(s0 ** 2 - 1.0), rel=0.02)
    assert at.standard_u > export.u * s0 * 0.99


# ---------------------------------------------------------------------------- 3. orientation AT/RT


def test_orientation_path_characteristics_use_the_normal_plane_points(rng):
    """A lagging circle with known orientation errors: the lag counts by time, not in the normal plane."""
    period, rate, lag_s, cycles = 2.0, 500.0, 0.05, 5
    t = np.arange(int(cycles * period * rate)) / rate
    omega = 2 * np.pi / period

    def path(time_s):
        poses = np.zeros((time_s.size, 6))
        poses[:, 0], poses[:, 1] = 20 * np.cos(omega * time_s), 20 * np.sin(omega * time_s)
        poses[:, 3] = 2.0 * np.sin(omega * time_s)          # alpha follows the path: 2 deg
        return poses

    commanded = path(t)
    measured = path(t - lag_s)                              # the same path, 50 ms late
    phase = omega * (t - lag_s)                             # where on the path the robot is
    shift_beta = rng.normal(0.0, 0.003, cycles)             # beta: a shift per cycle
    cycle_of = np.minimum((t // period).astype(int), cycles - 1)
    measured[:, 3] += 0.01                                  # alpha: a constant 0.01 deg
    measured[:, 4] += shift_beta[cycle_of]
    measured[:, 5] += 0.02 * np.cos(phase)                  # gamma: an error that depends on the path point
    perf = path_performance(t, measured, commanded, attrs={"period_s": period})
    assert perf.orientation_pairing == "normal plane"
    assert perf.at_p_normal_mm == pytest.approx(0.0, abs=1e-6)
    tol = 1e-4  # linear interpolation between frames 2 ms apart
    assert perf.at_orientation_deg[0] == pytest.approx(0.01, abs=tol)
    assert perf.at_orientation_deg[1] == pytest.approx(abs(shift_beta.mean()), abs=tol)
    assert perf.at_orientation_deg[2] == pytest.approx(0.02, abs=tol)
    assert perf.rt_orientation_deg[1] == pytest.approx(3 * shift_beta.std(ddof=1), abs=tol)
    assert perf.rt_orientation_deg[0] == pytest.approx(0.0, abs=tol)
    # paired by time, the lag of 50 ms would read as 2 deg · omega · 50 ms ≈ 0.31 deg of alpha error
    by_time = 2.0 * abs(np.sin(omega * (t - lag_s)) - np.sin(omega * t)).max()
    assert by_time > 0.15 > perf.at_orientation_deg[0]
    # a path whose position does not move has no normal plane: paired by time, and said so
    still = np.zeros((t.size, 6))
    still[:, 3] = 2.0 * np.sin(omega * t)
    turning = still.copy()
    turning[:, 3] += 0.01
    alone = path_performance(t, turning, still, attrs={"period_s": period})
    assert alone.orientation_pairing == "time"
    assert alone.at_orientation_deg[0] == pytest.approx(0.01, abs=1e-9)


# ---------------------------------------------------------------------------- 2. the tracker cube test

REAL = __import__("pathlib").Path(__file__).resolve().parent.parent.parent / "shared" / "real-data"
CUBES = REAL / "tracker" / "ipa_Series_D_measurements_iso_cubes.csv"


@pytest.mark.skipif(not CUBES.is_file(), reason="real-data not available")
def test_tracker_cube_test_gives_ap_rp_with_u_and_cycles_on_page_1(tmp_path):
    import shutil
    import subprocess

    from click.testing import CliRunner

    from metro import metrology
    from metro.cli.main import metro

    campaign = tmp_path / "c.h5"
    for args in (("ingest", CUBES, "-o", campaign, "--run", "cubes", "--platform-body", "probe",
                  "--target-id", "probe", "--commands", CUBES),
                 ("pose", campaign, "--run", "cubes", "--register"),
                 ("report", campaign, "-o", tmp_path / "r", "--format", "pdf")):
        result = CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)
        assert result.exit_code == 0, result.output
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext not installed")
    page1 = subprocess.run(["pdftotext", "-f", "1", "-l", "1", "-layout", str(tmp_path / "r.pdf"), "-"],
                           check=True, capture_output=True, text=True).stdout
    # independent: the goal poses of the CSV (m, rad) grouped by hand, the registered errors per row
    text = CUBES.read_text(encoding="utf-8").replace("\x00", "")
    header, *rows = [line.split(";") for line in text.splitlines() if line.strip()]
    goal = np.array([[float(r[header.index(f"Goal {k}")].replace(",", ".")) for k in
                      ("x", "y", "z", "roll", "pitch", "yaw")] for r in rows])
    goal = goal * ([1000.0] * 3 + [180.0 / np.pi] * 3)               # m, rad -> mm, deg
    tolerance = np.array([0.2] * 3 + [0.02] * 3)
    data = metrology.Campaign(campaign).read_run("cubes")
    error = data.errors.error[:, :3]
    assert len(goal) == len(error) == 632
    groups: list[list[int]] = []
    for i, g in enumerate(goal):  # same pose: every coordinate within 0.2 mm, every angle within 0.02 deg
        for members in groups:
            if np.all(np.abs(goal[members] - g) <= tolerance, axis=1).any():
                members.append(i)
                break
        else:
            groups.append([i])
    repeated = [m for m in groups if len(m) >= 2]
    ap, rp, n_of = [], [], []
    for members in repeated:
        e = error[members]
        bary = e.mean(axis=0)
        dist = np.linalg.norm(e - bary, axis=1)
        ap.append(np.linalg.norm(bary))
        rp.append(dist.mean() + 3.0 * dist.std(ddof=1))
        n_of.append(len(members))
    import re

    lines = {re.split(r"\s{2,}", line.strip())[0]: line for line in page1.splitlines() if "Pose " in line}

    def cells(label: str) -> tuple[str, float, int, float, int]:
        """unit, value, n, U of a page-1 row (characteristic, unit, limit, n, value, U, decision)."""
        unit, _limit, n, value, u = lines[label].split(label, 1)[1].split()[:5]
        decimals = len(value.split(".")[1]) if "." in value else 0
        assert decimals == (len(u.split(".")[1]) if "." in u else 0)   # value to U's decimal place
        return unit, float(value), int(n), float(u), decimals

    for label, values in (("Pose accuracy (AP_p)", ap), ("Pose repeatability (RP_l)", rp)):
        worst = int(np.argmax(values))
        unit, value, n, u, decimals = cells(label)
        assert unit == "mm"
        assert value == pytest.approx(values[worst], abs=0.51 * 10.0 ** -decimals), (label, value)
        assert n == n_of[worst]                                 # cycles n
        assert 0.0 < u < 0.2                                    # U (k = 2), mm, stated
    for axis, dof in zip("abc", "αβγ", strict=True):
        for kind in ("accuracy", "repeatability"):
            unit, value, _, u, _ = cells(f"Pose {kind}, orientation {dof} ({kind[0].upper()}P_{axis})")
            # the log's goal orientations sit at beta = 90 deg: deviations and U as small rotations,
            # about 0.1 deg and a few thousandths (the probe's own standard deviations), not Euler artefacts
            assert unit == "deg"
            assert value < 0.2
            assert 0.0 < u < 0.05
    # the instrument's own poses: no target accuracy model is claimed for them
    assert "5 µm + 10 µm/m" not in page1
    assert "uncertainties from the export" in " ".join(page1.split())
    assert "Method ISO 9283:1998 pose accuracy AP and repeatability RP (7.2)" in " ".join(page1.split())


# ---------------------------------------------------------------------------- 4. number formats


def test_condition_number_and_times_read_as_a_reviewer_expects():
    assert reports.format_value(6451.1843, "significant") == "6.45 × 10³"
    assert reports.format_value(57.5, "significant") == "57.5"
    # private on purpose: the formatting rules themselves; the report shows them only inside rendered pages
    from metro.reports._format import iso_datetime, units_text

    assert iso_datetime("2026-12-16 23:54 UTC") == iso_datetime("2026-12-16T23:54:37Z") == "2026-12-16T23:54Z"
    assert units_text("MoveInspect XR (5 um + 10 um/m), drum") == "MoveInspect XR (5 µm + 10 µm/m), drum"
    report = reports.build_report_from_inputs(reports.example_inputs(n_runs=1, with_model=False),
                                              created_utc="2026-12-16 00:00 UTC")
    text = " ".join(str(b) for s in report.sections for b in s.blocks)
    assert "('Report created', '2026-12-16T00:00Z')" in text     # provenance; every page's footer says it too
    assert " um" not in text.replace("uum", "")


def test_a_predicted_residual_zero_by_construction_is_not_a_row():
    import dataclasses

    inputs = reports.example_inputs(n_runs=1, with_model=False)
    run = inputs.runs[0]
    t = run.time_s
    residual = np.zeros((t.size, 6))
    small = residual.copy()
    small[:, 0] = 0.02
    inputs = dataclasses.replace(inputs, predicted_compensation=(
        reports.PredictedCompensation(run.name, "iterative", t, residual),
        reports.PredictedCompensation(run.name, "dual-loop", t, small)))
    report = reports.build_report_from_inputs(inputs, created_utc="2026-12-16 00:00 UTC")
    table = next(t for t in report.tables if t.key == "predicted-compensation")
    assert [row[1] for row in table.rows] == ["dual-loop"]
    assert table.rows[0][-1] == "0.02000"
    assert "Not listed: iterative" in table.notes


def test_registration_carries_the_pose_covariance_through_its_transforms():
    # private on purpose: the covariance carried through a registration, stored only inside register_run's
    # write
    from metro.workflows._register import _registered_covariance

    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-100, 100, (20, 3)), rng.uniform(-20, 20, (20, 3))])
    a = rng.normal(size=(20, 6, 6)) * [0.01, 0.02, 0.03, 0.001, 0.002, 0.003]
    cov = a @ a.transpose(0, 2, 1)
    same = _registered_covariance(poses, cov, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(same, cov, rtol=1e-5, atol=1e-12)
    shifted = _registered_covariance(poses, cov, np.array([500.0, -20.0, 30.0, 0, 0, 0]), np.zeros(6))
    np.testing.assert_allclose(shifted, cov, rtol=1e-5, atol=1e-12)
    # the instrument turned by 90 deg about z: x and y of the position swap (y = x', x = -y')
    turned = _registered_covariance(poses, cov, np.array([0, 0, 0, 0, 0, 90.0]), np.zeros(6))
    np.testing.assert_allclose(turned[:, 0, 0], cov[:, 1, 1], rtol=1e-5)
    np.testing.assert_allclose(turned[:, 1, 1], cov[:, 0, 0], rtol=1e-5)
    np.testing.assert_allclose(turned[:, 2, 2], cov[:, 2, 2], rtol=1e-5)
    poses[3] = np.nan
    assert np.isnan(_registered_covariance(poses, cov, np.zeros(6), np.zeros(6))[3]).all()
