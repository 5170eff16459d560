"""The demo campaign (sample_data/campaign) on a Dask cluster of 2 worker processes vs ``--jobs 2``.

Both run ``batch.run_campaign`` from an empty output folder, alternating, best of
``--rounds``; the Dask run uses a ``distributed.LocalCluster`` of 2 single-threaded worker
processes started before the timing (a lab's cluster is up before a campaign). With the
index layout of the campaign store each worker writes its own runs (the index update is
the only serialised step), so the two should take about the same time.
``python benchmarks/bench_dask_demo.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MANIFEST = REPO / "sample_data" / "campaign" / "campaign.toml"


def main() -> None:
    """Time the demo campaign both ways and print the seconds and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    import distributed

    from metro import batch

    best = {"local --jobs 2": float("inf"), "dask, 2 worker processes": float("inf")}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        executors = {"local --jobs 2": batch.LocalExecutor(jobs=2),
                     "dask, 2 worker processes": batch.DaskExecutor(scheduler=cluster.scheduler_address)}
        for _ in range(args.rounds):
            for name, executor in executors.items():
                folder = Path(tempfile.mkdtemp(prefix="bench_dask_"))
                try:
                    start = time.perf_counter()
                    result = batch.run_campaign(MANIFEST, folder / "out", executor=executor)
                    elapsed = time.perf_counter() - start
                finally:
                    shutil.rmtree(folder, ignore_errors=True)
                if not result.ok:
                    raise SystemExit(f"{name}: the campaign failed")
                best[name] = min(best[name], elapsed)
    for name, seconds in best.items():
        print(f"demo campaign, {name:<26} {seconds:7.1f} s")
    ratio = best["dask, 2 worker processes"] / best["local --jobs 2"]
    print(f"dask / local --jobs 2: {ratio:.2f}")


if __name__ == "__main__":
    main()
