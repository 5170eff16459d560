"""`metro record` (NatNet): frame received -> stored latency, and loss, at 120 Hz and 1,000 Hz.

A loopback NatNet server in a separate process (tests/natnet_replay.py) streams a synthetic
NatNet 3.0 session of 8 labelled markers on 2 rigid bodies; :func:`workflows.record_run`
records it. Latency is from each frame's arrival at the recorder's socket to the spool chunk
holding it being on disk (fsynced and renamed; chunks every 0.25 s), so its median is about
half the flush interval by design; the baseline is the flush interval itself. Loss is frames
sent minus frames stored.

With ``--model`` the live view shows the model's predicted error for the coming second: the
prediction along the whole commanded trajectory is made once before the first frame
(:class:`workflows.RecordResult.prediction_s`) and each status line only looks it up. The
second part times that: a CNN-GRU model (a network always evaluated; a recommended model may
have dropped its network) trained here on a synthetic run, its prediction along a 10-minute
100 Hz trajectory, per window, against the flush interval.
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


def measure_prediction(minutes: float) -> dict[str, float]:
    """Train a small CNN-GRU model, then time its prediction along a commanded trajectory."""
    import time

    from metro import models

    def run(name: str, amplitude_mm: float, samples: int) -> models.RunSeries:
        time_s = np.arange(samples) / 100.0
        commanded = np.zeros((samples, 6))
        commanded[:, 0] = amplitude_mm * np.sin(2 * np.pi * 0.1 * time_s)
        error = np.zeros_like(commanded)
        error[:, 0] = 0.002 * commanded[:, 0] + 0.05 * np.sign(np.gradient(commanded[:, 0], time_s))
        return models.RunSeries(name, time_s, commanded, error)

    config = models.ModelConfig.for_kind("cnn-gru", epochs=20, lr_decay_epoch=16)
    predictor = models.train([run(f"s{a}", a, 2000) for a in (10, 30, 50)], config, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.pt"
        models.save_predictor(predictor, path)
        commands = run("c", 40.0, int(minutes * 60 * 100))
        began = time.perf_counter()
        loaded = models.load_predictor(path)
        predicted = loaded.predict(commands.time_s, commands.commanded)
        total_s = time.perf_counter() - began
    return {"samples": float(predicted.shape[0]), "total_s": total_s,
            "per_window_ms": 1e3 * total_s / predicted.shape[0]}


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
    minutes = 1.0 if quick else 10.0
    p = measure_prediction(minutes)
    print(f"--model: prediction along a {minutes:g}-min 100 Hz commanded trajectory before the first frame "
          f"(load + predict): {p['total_s']:.2f} s for {p['samples']:.0f} windows, "
          f"{p['per_window_ms']:.4f} ms per window ({p['per_window_ms'] / flush_ms:.1e} x flush); "
          "each status line then only looks up the coming second")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
