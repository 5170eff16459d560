"""Write tests/data/pose_reference.npz: the pose and uncoded-tracking corpus run on one tree's code.

The reference was made once from the release before the vectorised pose and tracking
work (commit ef1b5b3), so that tests/test_pose_reference.py holds today's code to it:

    git worktree add --detach /tmp/ref ef1b5b3
    PYTHONPATH=/tmp/ref python tools/make_pose_reference.py tests/data/pose_reference.npz

(the corpus module tests/pose_corpus.py is loaded from this checkout; the metro code from
PYTHONPATH).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent


def _corpus():
    spec = importlib.util.spec_from_file_location("pose_corpus", HERE / "tests" / "pose_corpus.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def point_in_epoch(table, result) -> np.ndarray:
    """Per row of ``result``: which point of its epoch in ``table`` it holds (its row within the
    epoch, found by exact coordinates), int8."""
    source = table.data[["frame", "x_mm", "y_mm", "z_mm"]].copy()
    source["point"] = source.groupby("frame").cumcount()
    merged = result.data[["frame", "x_mm", "y_mm", "z_mm"]].merge(source, how="left",
                                                                  on=["frame", "x_mm", "y_mm", "z_mm"])
    if len(merged) != len(result.data) or merged["point"].isna().any():
        raise SystemExit("a result row holds no point of its epoch (or two)")
    return merged["point"].to_numpy(dtype=np.int8)


def main(out: str) -> None:
    from metro.metrology import assign_target_ids, derive_poses

    corpus = _corpus()
    arrays: dict[str, np.ndarray] = {}
    for name, (table, base_ids, platform_ids, kwargs) in corpus.pose_cases().items():
        series = derive_poses(table, base_ids, platform_ids, **kwargs)
        arrays[f"pose/{name}/poses"] = series.poses
        arrays[f"pose/{name}/flags"] = series.flags
        if series.covariance is not None:
            arrays[f"pose/{name}/covariance"] = series.covariance
            arrays[f"pose/{name}/expanded"] = series.expanded_uncertainty
        arrays[f"pose/{name}/warnings"] = np.asarray(corpus.warning_text(series.warnings))
        arrays[f"pose/{name}/parameters"] = np.asarray(json.dumps(series.parameters, sort_keys=True))
    for name, (table, layout) in corpus.uncoded_cases().items():
        result = assign_target_ids(table, layout)
        arrays[f"uncoded/{name}/frame"] = result.data["frame"].to_numpy()
        ids = list(layout.target_ids)  # the kept rows' layout IDs as indices into the layout's list
        arrays[f"uncoded/{name}/target"] = np.asarray([ids.index(t) for t in result.data["target_id"]],
                                                      dtype=np.int8)
        arrays[f"uncoded/{name}/point"] = point_in_epoch(table, result)
        arrays[f"uncoded/{name}/warnings"] = np.asarray(corpus.warning_text(result.warnings))
    np.savez_compressed(out, **arrays)
    print(f"{out}: {len(arrays)} arrays, {Path(out).stat().st_size / 1e3:.0f} kB")


if __name__ == "__main__":
    main(sys.argv[1])
