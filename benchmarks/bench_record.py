"""`metro record` (NatNet): frame received -> stored latency, and loss, at 120 Hz and 1,000 Hz.

A loopback NatNet server in a separate process (tests/natnet_replay.py) streams a synthetic
NatNet 3.0 session of 8 labelled markers on 2 rigid bodies; :func:`workflows.record_run`
records it. Latency is from each frame's arrival at the recorder's socket to the spool chunk
holding it being on disk (fsynced and renamed; chunks every 0.25 s), so its median is about
half the flush interval by design; the baseline is the flush interval itself. Loss is frames
sent minus frames stored.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


_SERVER = """
import sys, time
sys.path.insert(0, sys.argv[4])
from natnet_replay import ReplayServer, synthetic_session
rate_hz, seconds, port = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
session = synthetic_session(int(rate_hz * seconds), rate_hz)
with ReplayServer(session["server_info"], session["model_definitions"], session["frames"], port,
                  rate_hz=rate_hz, frame_rate_reply=session["frame_rate"]) as server:
    print(server.url, flush=True)
    deadline = time.monotonic() + seconds + 30
    while len(server.sent) < len(session["frames"]) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    print(len(server.sent), flush=True)
"""


def measure(rate_hz: float, seconds: float) -> dict[str, float]:
    """Record ``seconds`` of a ``rate_hz`` stream; return latency percentiles (ms) and loss."""
    from natnet_replay import free_udp_port

    from metro import workflows

    port = free_udp_port()
    server = subprocess.Popen(
        [sys.executable, "-c", _SERVER, str(rate_hz), str(seconds), str(port), str(HERE.parent / "tests")],
        stdout=subprocess.PIPE,
        text=True,
    )
    url = server.stdout.readline().strip()
    n_frames = int(rate_hz * seconds)
    with tempfile.TemporaryDirectory() as folder:
        result = workflows.record_run(
            Path(folder) / "bench.h5",
            "bench",
            url,
            workflows.RecordOptions(platform_body="Body1"),
            frames=n_frames,
            duration_s=seconds + 20,
        )
    sent = int(server.stdout.readline())
    server.wait(30)
    latency_ms = 1e3 * result.store_latency_s
    return {
        "rate_hz": rate_hz,
        "sent": sent,
        "stored": result.n_frames,
        "dropped": result.n_dropped,
        "median_ms": float(np.median(latency_ms)),
        "p99_ms": float(np.percentile(latency_ms, 99)),
        "max_ms": float(latency_ms.max()),
    }


def main(quick: bool = False) -> None:
    seconds = 3.0 if quick else 10.0
    flush_ms = 250.0
    print(
        f"frame received -> stored in the spool (fsynced chunk), 8 markers + 2 bodies, {seconds:g} s each; "
        f"baseline: the flush interval {flush_ms:g} ms"
    )
    for rate in (120.0, 1000.0):
        r = measure(rate, seconds)
        print(
            f"{rate:6.0f} Hz: sent {r['sent']}, stored {r['stored']}, lost {r['sent'] - r['stored']}, "
            f"dropped (numbering) {r['dropped']}; latency median {r['median_ms']:.1f} ms "
            f"({r['median_ms'] / flush_ms:.2f} x flush), p99 {r['p99_ms']:.1f} ms "
            f"({r['p99_ms'] / flush_ms:.2f} x flush), max {r['max_ms']:.1f} ms"
        )


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
