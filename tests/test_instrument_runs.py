"""Instrument poses as a run's poses (metro ingest --platform-body); registration (metro pose --register)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro import metrology, reports
from metro.cli.main import metro
from metro.core import matrices_from_poses, poses_from_matrices

REPO = Path(__file__).resolve().parent.parent
REAL = REPO.parent / "shared" / "real-data"
MOTIVE = REAL / "optitrack" / "hmv-s16_sample_optitrack_take.csv"
CUBES = REAL / "tracker" / "ipa_Series_D_measurements_iso_cubes.csv"
PROBE = "TMC 30-B #5320"  # the simulator's reflector / 6-DoF probe name


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.output


def _ok(*args: str) -> str:
    code, out = _run(*args)
    assert code == 0, out
    return out


def _rotation_of_pose(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """R = Rz(gamma) Ry(beta) Rx(alpha), written out (degrees)."""
    a, b, g = (math.radians(v) for v in (alpha, beta, gamma))
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _rotation_of_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


# ---------------------------------------------------------------------------- the real Motive take


@pytest.mark.skipif(not MOTIVE.is_file(), reason="real-data not available")
def test_motive_rigid_body_ingested_as_poses_and_exported_as_in_the_file(tmp_path):
    campaign, out = tmp_path / "c.h5", tmp_path / "poses.csv"
    printed = _ok("ingest", MOTIVE, "-o", campaign, "--run", "take", "--platform-body", "Rigid Body 1")
    assert "platform2instrument" in printed
    _ok("export", campaign, "--run", "take", "--what", "poses", "-o", out)
    # independent reading: the settings row, 5 header rows, then Frame,Time,qx,qy,qz,qw,x,y,z (metres)
    rows = list(csv.reader(MOTIVE.open(encoding="utf-8")))
    settings = dict(zip(rows[0][::2], rows[0][1::2], strict=False))
    assert settings["Length Units"] == "Meters"
    types, names, kinds, axes = rows[2], rows[3], rows[5], rows[6]
    cols = [c for c in range(len(axes)) if types[c] == "Rigid Body" and names[c] == "Rigid Body 1"]
    rot = [c for c in cols if kinds[c] == "Rotation"]
    pos = [c for c in cols if kinds[c] == "Position"]
    assert [axes[c] for c in rot] == ["X", "Y", "Z", "W"]
    data = [r for r in rows[7:] if r and r[0].strip()]
    exported = _csv_rows(out)
    assert len(exported) == len(data) == 250
    for line, row in zip(exported, data, strict=True):
        assert int(line["frame"]) == int(row[0])
        assert float(line["time_s"]) == pytest.approx(float(row[1]), abs=1e-9)
        for k, axis in enumerate("xyz"):
            assert float(line[f"{axis}_mm"]) == pytest.approx(1000.0 * float(row[pos[k]]), abs=1e-6)
        expected = _rotation_of_quaternion(*(float(row[c]) for c in rot))
        got = _rotation_of_pose(*(float(line[f"{a}_deg"]) for a in ("alpha", "beta", "gamma")))
        assert np.abs(got - expected).max() < 1e-9
        assert line["flags"] == "0"
    attrs = metrology.Campaign(campaign).read_run("take").attrs
    assert attrs["provenance"]["parameters"]["platform_body"] == "Rigid Body 1"
    assert attrs["pose_provenance"]["parameters"]["pose_kind"] == "platform2instrument"
    assert "no pose uncertainty" in attrs["pose_provenance"]["parameters"]["uncertainty_assumption"]


@pytest.mark.skipif(not MOTIVE.is_file(), reason="real-data not available")
def test_bad_body_inputs_are_one_line_errors_and_leave_the_campaign_unchanged(tmp_path):
    campaign = tmp_path / "c.h5"
    _ok("ingest", MOTIVE, "-o", campaign, "--run", "take", "--platform-body", "Rigid Body 1")
    before = campaign.read_bytes()
    cases = [
        (("ingest", MOTIVE, "-o", campaign, "--run", "b", "--platform-body", "Plate"),
         "no body 'Plate'; the export holds 'Rigid Body 1'"),
        (("ingest", REAL / "vicon" / "pyomeca_markers.csv", "-o", campaign, "--run", "b",
          "--platform-body", "Plate"), "holds no instrument poses"),
        (("ingest", MOTIVE, "-o", campaign, "--run", "b", "--base-body", "Rigid Body 1"),
         "--base-body applies with --platform-body only"),
        (("ingest", MOTIVE, "-o", campaign, "--run", "b", "--platform-body", "Rigid Body 1", "--pose"),
         "give one of them"),
        (("pose", campaign, "--run", "take", "--register"), "no commanded poses"),
        (("pose", campaign, "--run", "take"), "holds the instrument's body poses, no targets to fit"),
    ]
    for args, message in cases:
        code, out = _run(*args)
        assert code != 0, args
        assert message in out, out
        assert "Traceback" not in out
        lines = [line for line in out.splitlines() if line.strip()]
        assert len(lines) == 1 or lines[0].startswith("Usage"), out
        assert campaign.read_bytes() == before


# ---------------------------------------------------------------------------- simulator output


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sim")
    out = folder / "sim"
    _ok("simulate", "-o", out, "--cycles", "1", "--samples-per-cycle", "30", "--axis", "alpha")
    return out


@pytest.mark.parametrize("name", ["bodies_qualisys_6d.tsv", "bodies_optitrack.csv"])
def test_simulated_body_exports_give_the_true_platform2base(simulated, tmp_path, name):
    campaign, out = tmp_path / "c.h5", tmp_path / "poses.csv"
    printed = _ok("ingest", simulated / name, "-o", campaign, "--run", "r", "--platform-body", "platform",
                  "--base-body", "base", "--commands", simulated / "commands.csv")
    assert "platform2base" in printed
    _ok("export", campaign, "--run", "r", "--what", "poses", "-o", out)
    truth = _csv_rows(simulated / "truth.csv")
    exported = _csv_rows(out)
    assert len(exported) == len(truth)
    cols = ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg")
    got = np.array([[float(r[c]) for c in cols] for r in exported])
    want = np.array([[float(r[c]) for c in cols] for r in truth])
    # the simulator writes the body poses without instrument noise, rounded to 9 (QTM) / 12 (Motive) digits
    assert np.abs(got[:, :3] - want[:, :3]).max() < 1e-6
    assert np.abs(got[:, 3:] - want[:, 3:]).max() < 1e-5
    data = metrology.Campaign(campaign).read_run("r")
    assert data.targets is None
    assert data.errors is not None
    assert data.errors.valid.all()
    assert data.attrs["pose_provenance"]["parameters"]["base_body"] == "base"


def test_simulated_tracker_probe_stores_poses_and_conditions(simulated, tmp_path):
    campaign = tmp_path / "c.h5"
    _ok("ingest", simulated / "probe_tracker.csv", "-o", campaign, "--run", "r", "--platform-body", PROBE)
    attrs = metrology.Campaign(campaign).read_run("r").attrs
    assert attrs["pose_provenance"]["parameters"]["pose_kind"] == "platform2instrument"
    conditions = attrs["conditions"]
    assert conditions["temperature_c"]["unit"] == "°C"
    assert conditions["pressure_hpa"]["unit"] == "hPa"
    assert conditions["humidity_percent"]["unit"] == "%"
    # the same numbers as the export's column, read here
    rows = list(csv.reader(simulated.joinpath("probe_tracker.csv").open(encoding="latin-1")))
    column = next(i for i, h in enumerate(rows[0]) if h.startswith("Temperature"))
    values = [float(r[column]) for r in rows[1:] if r]
    assert conditions["temperature_c"]["min"] == pytest.approx(min(values))
    assert conditions["temperature_c"]["max"] == pytest.approx(max(values))


# ---------------------------------------------------------------------------- registration


def _known_transform_run(tmp_path: Path) -> Path:
    """A simulated run over poses rotating about all three axes (registration needs two)."""
    rng = np.random.default_rng(3)
    n = 40
    poses = np.column_stack([rng.uniform(-15, 15, (n, 3)), rng.uniform(-3, 3, (n, 3))])
    poses[:, 2] += 600.0  # the sample hexapod's home height
    trajectory = tmp_path / "trajectory.csv"
    with trajectory.open("w", encoding="utf-8") as handle:
        handle.write("time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg\n")
        for k, row in enumerate(poses):
            handle.write(",".join([f"{0.5 * k:g}", *(f"{v:.6f}" for v in row)]) + "\n")
    out = tmp_path / "sim"
    _ok("simulate", "-o", out, "--trajectory", trajectory)
    return out


def test_register_recovers_the_simulators_transforms(tmp_path):
    sim = _known_transform_run(tmp_path)
    campaign = tmp_path / "c.h5"
    _ok("ingest", sim / "probe_tracker.csv", "-o", campaign, "--run", "r", "--platform-body", PROBE,
        "--commands", sim / "commands.csv")
    printed = _ok("pose", campaign, "--run", "r", "--register")
    assert "instrument-to-base (u, k = 1): x " in printed
    assert "registration residual" in printed
    data = metrology.Campaign(campaign).read_run("r")
    registration = data.attrs["pose_provenance"]["parameters"]["registration"]
    keys = ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg")
    # the known transforms: where the simulator put the base body (the instrument frame's origin is
    # the base body's frame) and the platform body, read from the 6D export
    bodies = metrology.read_instrument_poses(sim / "bodies_qualisys_6d.tsv")
    base2instrument = matrices_from_poses(bodies["base"].poses[:1])[0]
    expected_i2b = poses_from_matrices(np.linalg.inv(base2instrument)[None])[0]
    got_i2b = np.array([registration["instrument2base"][k] for k in keys])
    # the probe log rounds to 6 digits (mm, quaternion), the only noise of this noise-free simulation
    assert np.abs(got_i2b[:3] - expected_i2b[:3]).max() < 1e-3
    assert np.abs(got_i2b[3:] - expected_i2b[3:]).max() < 1e-3
    truth = np.array([[float(r[k]) for k in keys] for r in _csv_rows(sim / "truth.csv")])
    platform_in_base = np.linalg.inv(base2instrument) @ matrices_from_poses(bodies["platform"].poses)
    expected_b2p = poses_from_matrices(np.linalg.inv(matrices_from_poses(truth)) @ platform_in_base)
    got_b2p = np.array([registration["body2platform"][k] for k in keys])
    assert np.abs(expected_b2p - expected_b2p[0]).max() < 1e-6  # fixed over the run
    assert np.abs(got_b2p - expected_b2p[0]).max() < 1e-3
    assert registration["residual_rms_mm"] < 1e-3
    assert data.attrs["pose_provenance"]["parameters"]["pose_kind"] == "platform2base"
    assert np.abs(data.poses.poses - truth).max() < 1e-3
    assert np.nanmax(np.abs(data.errors.error)) < 1e-3
    code, out = _run("pose", campaign, "--run", "r", "--register")
    assert code != 0
    assert "already registered" in out


def test_register_with_noise_recovers_within_its_uncertainty():
    rng = np.random.default_rng(11)
    n = 80
    commanded = np.column_stack([rng.uniform(-200, 200, (n, 3)), rng.uniform(-20, 20, (n, 3))])
    i2b = np.array([1500.0, -300.0, 200.0, 5.0, -3.0, 120.0])
    b2p = np.array([10.0, 20.0, 150.0, 1.0, 2.0, 178.0])
    base2instrument = np.linalg.inv(matrices_from_poses(i2b[None]))
    body2platform = matrices_from_poses(b2p[None])
    measured = poses_from_matrices(base2instrument @ matrices_from_poses(commanded) @ body2platform)
    noise = np.array([0.02] * 3 + [0.002] * 3)
    measured = measured + rng.normal(0.0, noise, measured.shape)
    measured[5] = np.nan  # a frame not tracked is skipped
    result = metrology.register_to_robot(measured, commanded)
    assert result.n_frames == n - 1
    assert np.isnan(result.registered[5]).all()
    for got, want, sigma in ((result.instrument2base, i2b, result.instrument2base_sigma),
                             (result.body2platform, b2p, result.body2platform_sigma)):
        assert (np.abs(got - want) < 4.0 * sigma).all(), (got - want, sigma)
        assert (sigma < 10 * noise).all()
    # position residual RMS ~ the noise of the measured positions (plus the rotations' lever arm)
    assert 0.5 * math.sqrt(3) * 0.02 < result.residual_rms_mm < 3.0 * math.sqrt(3) * 0.02
    assert result.start_rms_mm < 1.0  # the closed form is already close


def test_register_refuses_what_it_cannot_solve():
    commanded = np.zeros((10, 6))
    commanded[:, 0] = np.arange(10.0)
    with pytest.raises(metrology.MetrologyError, match="do not rotate about two different axes"):
        metrology.register_to_robot(commanded, commanded)
    with pytest.raises(metrology.MetrologyError, match="at least 3 needed"):
        metrology.register_to_robot(commanded[:2], commanded[:2])


@pytest.mark.skipif(not CUBES.is_file(), reason="real-data not available")
def test_register_the_ur10_tracker_log_to_its_goal_poses(tmp_path):
    campaign = tmp_path / "c.h5"
    _ok("ingest", CUBES, "-o", campaign, "--run", "cubes", "--platform-body", "probe", "--target-id", "probe",
        "--commands", CUBES)
    printed = _ok("pose", campaign, "--run", "cubes", "--register")
    data = metrology.Campaign(campaign).read_run("cubes")
    registration = data.attrs["pose_provenance"]["parameters"]["registration"]
    # measured on this log: 0.753 mm and 0.109 deg RMS over 632 frames (the UR10's pose accuracy)
    assert registration["n_frames"] == 632
    assert 0.5 < registration["residual_rms_mm"] < 1.0
    assert registration["residual_rms_deg"] < 0.2
    assert f"RMS {registration['residual_rms_mm']:.4f} mm" in printed
    # the stored errors are the residuals of the registration
    error = data.errors.error[data.errors.valid]
    assert math.sqrt(np.mean(np.sum(error[:, :3] ** 2, axis=1))) == pytest.approx(
        registration["residual_rms_mm"], rel=1e-6)
    # the probe sits ~158 mm along the tool axis
    assert abs(registration["body2platform"]["z_mm"]) > 100.0
    assert data.attrs["conditions"]["temperature_c"]["unit"] == "°C"


# ---------------------------------------------------------------------------- conditions on the certificate


def test_certificate_shows_the_runs_logged_conditions_when_metadata_has_none():
    runs = reports.example_inputs(2).runs
    logged = [{"temperature_c": {"min": 20.1, "max": 20.4, "mean": 20.2, "unit": "°C"}},
              {"temperature_c": {"min": 20.3, "max": 20.9, "mean": 20.5, "unit": "°C"},
               "pressure_hpa": {"min": 1013.25, "max": 1013.25, "mean": 1013.25, "unit": "hPa"}}]
    runs = tuple(dataclasses.replace(r, attrs={**r.attrs, "conditions": c}) for r, c in zip(runs, logged,
                                                                                             strict=False))
    report = reports.build_report_from_inputs(reports.ReportInputs("x.h5", runs=runs),
                                              created_utc="2026-12-16 00:00 UTC")
    items = dict(report.section("certificate").key_values)
    assert items["Air temperature"] == "20.1 to 20.9 °C (logged by the instrument, 2 run(s))"
    assert items["Air pressure"] == "1013 hPa (logged by the instrument, 1 run(s))"
    assert items["Relative humidity"] == "not stated"


def test_body_pose_runs_train_evaluate_compensate_and_report(tmp_path):
    errors_toml = REPO / "sample_data" / "errors" / "paper_table1.toml"
    campaign = tmp_path / "c.h5"
    for axis in ("x", "y"):
        sim = tmp_path / f"sim_{axis}"
        _ok("simulate", "-o", sim, "--errors", errors_toml, "--axis", axis, "--cycles", "2")
        _ok("ingest", sim / "bodies_optitrack.csv", "-o", campaign, "--run", axis,
            "--platform-body", "platform", "--base-body", "base", "--commands", sim / "commands.csv",
            "--truth", sim / "truth.csv")
    data = metrology.Campaign(campaign).read_run("y")
    # the body-pose errors are the simulated robot's true errors (truth - commands)
    assert np.nanmax(np.abs(data.errors.error - (data.truth.poses - data.commands.poses))) < 1e-5
    model = tmp_path / "m.pt"
    _ok("train", campaign, "--runs", "x", "--model", "linear", "-o", model)
    metrics = tmp_path / "metrics.json"
    _ok("evaluate", model, campaign, "--runs", "y", "--json", metrics)
    assert "y" in json.loads(metrics.read_text(encoding="utf-8"))["runs"]
    _ok("compensate", model, "--method", "iterative", "--trajectory", tmp_path / "sim_y" / "commands.csv",
        "-o", tmp_path / "compensated.csv")
    _ok("report", campaign, "--model", model, "-o", tmp_path / "report", "--format", "html")
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "Air temperature</th><td>not stated" in html  # Motive exports log no conditions


def test_register_refuses_a_run_with_base_targets(simulated, tmp_path):
    campaign = tmp_path / "c.h5"
    _ok("ingest", simulated / "targets_points.csv", "-o", campaign, "--run", "r", "--layout",
        simulated / "layout.toml", "--commands", simulated / "commands.csv")
    before = campaign.read_bytes()
    code, out = _run("pose", campaign, "--run", "r", "--register")
    assert code != 0
    assert out.strip().count("\n") == 0
    assert "the run has targets, whose base targets give its poses against the base" in out
    assert campaign.read_bytes() == before


@pytest.mark.skipif(not CUBES.is_file(), reason="real-data not available")
def test_single_target_log_as_targets_with_target_id_keeps_its_conditions(tmp_path):
    campaign = tmp_path / "c.h5"
    printed = _ok("ingest", CUBES, "-o", campaign, "--run", "cubes", "--target-id", "probe")
    assert "632 target rows, 632 frames, 1 targets (tracker-csv)" in printed
    data = metrology.Campaign(campaign).read_run("cubes")
    assert list(data.targets.target_ids) == ["probe"]
    text = CUBES.read_text(encoding="utf-8").replace("\x00", "")
    header, *rows = [line.split(";") for line in text.splitlines() if line.strip()]
    column = header.index("measurement_temperature")
    values = [float(r[column].replace(",", ".")) for r in rows]
    logged = data.attrs["conditions"]["temperature_c"]
    assert (logged["min"], logged["max"], logged["unit"]) == (pytest.approx(min(values)),
                                                              pytest.approx(max(values)), "°C")
