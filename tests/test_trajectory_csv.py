"""Trajectory.to_csv: the text pandas writes with ``float_format="%.9g"``, block by block."""

from __future__ import annotations

import numpy as np
import pandas as pd

from metro.kinematics import Trajectory, _trajectory


def test_to_csv_writes_what_pandas_writes_with_the_same_float_format(tmp_path, monkeypatch):
    """Every value %.9g (non-finite, signed zero, tiny, large), across block boundaries, legs included."""
    rng = np.random.default_rng(3)
    time_s = np.arange(23) / 100.0
    poses = rng.normal(0.0, 50.0, (23, 6))
    poses[2, 0], poses[3, 1], poses[4, 2], poses[5, 3] = np.nan, np.inf, -np.inf, -0.0
    poses[6, 4], poses[7, 5] = 1e-300, 123456789012.345
    legs = {f"l{i + 1}_mm": rng.normal(500.0, 10.0, 23) for i in range(6)}
    trajectory = Trajectory.__new__(Trajectory)          # non-finite poses: past the constructor's check
    object.__setattr__(trajectory, "time_s", time_s)
    object.__setattr__(trajectory, "poses", poses)
    monkeypatch.setattr(_trajectory, "_CSV_BLOCK_ROWS", 5)   # 4 whole blocks and a remainder
    for extra in (None, legs):
        path = tmp_path / "command.csv"
        trajectory.to_csv(path, extra=extra)
        columns = {"time_s": time_s, **{c: poses[:, j] for j, c in enumerate(
            ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg"))}, **(extra or {})}
        expected = pd.DataFrame(columns).to_csv(index=False, float_format="%.9g", na_rep="nan",
                                              lineterminator="\n")
        assert path.read_text(encoding="utf-8") == expected
