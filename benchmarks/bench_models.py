"""Training and inference of the paper's CNN-GRU at the limit eager PyTorch allows, each beside its baseline.

There is one implementation: the torch ``SequenceNet``, trained by ``models.fit_network``
and evaluated through ``models.Predictor`` (the same module, traced and frozen at first
use).  The baselines are the same network run the plain way, in the same process, with
the same data, interleaved round by round (the development machine is shared: compare
the ratios within one run; the load average is printed):

1. Training, paper protocol (Table 2: 500 epochs, batch 32, Adam, lr 0.01 x0.1 at 4/5,
   MAE) on the 10/30/50 mm sine runs (720 training and 480 validation windows):
   ``fit_network`` against a lean plain one-thread PyTorch loop of the same model and
   data (fused Adam, batches split once per epoch from one tensor, the loss read once
   per epoch, a validation pass per epoch) and a typical DataLoader loop.  Goal: metro
   <= 1.2x the lean loop's CPU time (eager PyTorch's limit: nothing wasted around it).
   The ratios come from interleaved short rounds (best CPU time of each side); the
   whole protocol is then timed once for metro.
2. One window through the public predictor (``Predictor.predict`` of a one-sample
   commanded trajectory: input checks, features, normalisation, the causal window, the
   network, the inverse scaling) against the traced and frozen plain module on a
   prepared (1, T, C) tensor, one thread.  Goal: <= 1.5x.
3. Batched: ``Predictor.predict`` of a 200,000-sample trajectory (windows built from the
   commanded poses) against the traced and frozen module on prepared contiguous windows
   in chunks, over chunk sizes and the caller's thread count, 1 or 2 (the curve; on 2
   threads the module runs either on torch's intra-op threads or as chunks in 2 threads,
   as metro does).  Goals: >= 0.9x the module's throughput at metro's chunk size, and
   >= 1,000,000 windows/s.
4. ``metro compensate`` of a 1-hour trajectory at 100 Hz (360,000 poses, iterative
   method, a CNN-GRU checkpoint): ``workflows.compensate_files`` (read the CSV, load the
   model, compensate, write the CSV) in fresh processes after their imports, on 1 and 2
   torch threads, beside the previous release's tree with ``--against=PATH`` (a checkout,
   e.g. ``git worktree add --detach``), interleaved; and as a fresh command.  Goal: <= 2 s.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))   # benchmarks are loaded as files
from _goals import goal  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def _paper_windows(cycles: int):
    from metro.models import ModelConfig, Normalisation, causal_windows, input_features, split_runs
    from metro.studies import simulate_run

    rng = np.random.default_rng(0)
    runs = [simulate_run(f"sine_{a:g}", "sine", a, False, rng, cycles=cycles) for a in (10.0, 30.0, 50.0)]
    config = ModelConfig.for_kind("cnn-gru")
    split = split_runs(runs, config.validation_fraction)
    features = [input_features(r.time_s, r.commanded, config.inputs) for r in runs]
    x_norm = Normalisation.fit(np.concatenate([f[i] for f, i in zip(features, split.train, strict=True)]))
    y_norm = Normalisation.fit(np.concatenate([r.error[i] for r, i in zip(runs, split.train, strict=True)]))
    windows = [causal_windows(x_norm.apply(f), config.window) for f in features]
    targets = [y_norm.apply(r.error) for r in runs]

    def gather(parts, index):
        return np.concatenate([p[i] for p, i in zip(parts, index, strict=True)])

    return (runs, gather(windows, split.train), gather(targets, split.train),
            gather(windows, split.validation), gather(targets, split.validation))


def _lean_loop(x_train, y_train, x_val, y_val, epochs: int, seed: int) -> None:
    """The plain PyTorch loop at its leanest, one thread: what metro's loop must match."""
    from metro.models import SequenceNet

    torch.manual_seed(seed)
    net = SequenceNet(6, (6, 3), 3, 6)
    optimizer = torch.optim.Adam(net.parameters(), lr=0.01, fused=True)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=max(1, int(0.8 * epochs)), gamma=0.1)
    x, y = torch.tensor(x_train, dtype=torch.float32), torch.tensor(y_train, dtype=torch.float32)
    xv, yv = torch.tensor(x_val, dtype=torch.float32), torch.tensor(y_val, dtype=torch.float32)
    loss_fn = torch.nn.functional.l1_loss
    for _ in range(epochs):
        order = torch.randperm(x.shape[0])
        total = torch.zeros(())
        net.train()
        for xb, yb in zip(x[order].split(32), y[order].split(32), strict=True):
            optimizer.zero_grad(set_to_none=True)
            loss = loss_fn(net(xb), yb)
            loss.backward()
            optimizer.step()
            total += loss.detach() * xb.shape[0]
        float(total)
        scheduler.step()
        net.eval()
        with torch.inference_mode():
            float(loss_fn(net(xv), yv))


def _dataloader_loop(x_train, y_train, x_val, y_val, epochs: int, seed: int) -> None:
    """A typical PyTorch loop: TensorDataset + DataLoader, per-batch ``loss.item()``."""
    from torch.utils.data import DataLoader, TensorDataset

    from metro.models import SequenceNet

    torch.manual_seed(seed)
    net = SequenceNet(6, (6, 3), 3, 6)
    optimizer = torch.optim.Adam(net.parameters(), lr=0.01)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=max(1, int(0.8 * epochs)), gamma=0.1)
    loader = DataLoader(TensorDataset(torch.tensor(x_train, dtype=torch.float32),
                                      torch.tensor(y_train, dtype=torch.float32)),
                        batch_size=32, shuffle=True)
    xv, yv = torch.tensor(x_val, dtype=torch.float32), torch.tensor(y_val, dtype=torch.float32)
    loss_fn = torch.nn.L1Loss()
    for _ in range(epochs):
        net.train()
        for xb, yb in loader:
            optimizer.zero_grad()
            loss = loss_fn(net(xb), yb)
            loss.backward()
            optimizer.step()
            loss.item()
        scheduler.step()
        net.eval()
        with torch.no_grad():
            loss_fn(net(xv), yv).item()


def _one_thread(function):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return function()
    finally:
        torch.set_num_threads(threads)


def _cpu_and_wall(function) -> tuple[float, float]:
    cpu, wall = time.process_time(), time.perf_counter()
    function()
    return time.process_time() - cpu, time.perf_counter() - wall


def _per_call(function, repeats: int) -> float:
    """Best CPU seconds per call of ``repeats`` calls (CPU time: the machine is shared)."""
    start = time.process_time()
    for _ in range(repeats):
        function()
    return (time.process_time() - start) / repeats


def _training(quick: bool) -> None:
    from metro.models import ModelConfig, fit_network

    epochs = 50 if quick else 500
    _, x_train, y_train, x_val, y_val = _paper_windows(cycles=10)
    print(f"training set: {x_train.shape[0]} windows {x_train.shape[1:]}, validation {x_val.shape[0]}; "
          f"batch 32; torch {torch.__version__}, {torch.get_num_threads()} threads by default; {_load()}")
    config = ModelConfig.for_kind("cnn-gru", epochs=epochs, lr_decay_epoch=int(0.8 * epochs), device="cpu")
    short = 5 if quick else 10
    short_config = config.replace(epochs=short, lr_decay_epoch=int(0.8 * short))
    sides = {
        "metro fit_network": lambda: fit_network(short_config, x_train, y_train, x_val, y_val, seed=0),
        "lean plain PyTorch loop, 1 thread (parity baseline)":
            lambda: _one_thread(lambda: _lean_loop(x_train, y_train, x_val, y_val, short, 0)),
        "DataLoader loop, 1 thread":
            lambda: _one_thread(lambda: _dataloader_loop(x_train, y_train, x_val, y_val, short, 0)),
    }
    best = {name: float("inf") for name in sides}
    for round_ in range(6):                       # the first round warms up (first calls, caches)
        for name, side in sides.items():
            cpu = _cpu_and_wall(side)[0] / short
            best[name] = min(best[name], cpu) if round_ else best[name]
    reference = best["lean plain PyTorch loop, 1 thread (parity baseline)"]
    ratio = best["metro fit_network"] / reference
    print(f"train, {short}-epoch rounds, best of 5 interleaved after a warm-up round, CPU per epoch "
          f"({_load()}):")
    for name, cpu in best.items():
        print(f"  {name:54s} {cpu * 1e3:8.1f} ms/epoch   x{cpu / reference:5.2f} the lean loop")
    print(f"  goal metro <= 1.2x the lean loop: {ratio:.2f}x {'met' if ratio <= 1.2 else 'MISSED'}")
    cpu, wall = _cpu_and_wall(lambda: fit_network(config, x_train, y_train, x_val, y_val, seed=0))
    print(f"train, paper protocol {epochs} epochs, metro fit_network: {wall:.1f} s wall, {cpu:.1f} s CPU "
          f"({_load()}); the lean loop at its per-epoch CPU: {reference * epochs:.1f} s CPU")
    loader = best["DataLoader loop, 1 thread"] / reference
    goal("models.training",
         f"training, the paper's CNN-GRU, {epochs} epochs, batch 32, CPU one thread (`bench_models`: CPU per "
         f"epoch, best of 5 interleaved {short}-epoch rounds)",
         f"{best['metro fit_network'] * 1e3:.1f} ms per epoch = **{ratio:.2f}×** the lean loop; the whole "
         f"protocol {wall:.1f} s wall, {cpu:.1f} s CPU",
         f"lean plain one-thread PyTorch loop (fused Adam, batches split once, loss read once per epoch) "
         f"{reference * 1e3:.1f} ms per epoch; a DataLoader loop ×{loader:.2f}",
         "≤ 1.2× the lean loop (eager PyTorch's limit)", ratio <= 1.2)


def _predictor(kind: str, epochs: int):
    from metro.models import ModelConfig, train

    runs = _paper_windows(cycles=10)[0]
    return train(runs, ModelConfig.for_kind(kind, epochs=epochs, lr_decay_epoch=max(1, int(0.8 * epochs)),
                                            device="cpu"), seed=0)


def _inference(quick: bool, predictor) -> None:
    from metro.models import _nets

    net = predictor._net
    module = _nets.frozen(net, predictor.config.window)
    rng = np.random.default_rng(1)
    time_1, command_1 = np.zeros(1), _home() + rng.normal(0.0, 10.0, (1, 6))
    prepared = torch.tensor(np.array(predictor.network_windows(time_1, command_1)), dtype=torch.float32)

    def module_call():
        with torch.inference_mode():
            return module(prepared)

    def eager_call():
        with torch.inference_mode():
            return net(prepared)

    with torch.inference_mode():
        expected = predictor.target_normalisation.invert(module(prepared).double().numpy())
    np.testing.assert_allclose(predictor.predict(time_1, command_1), expected, rtol=0, atol=1e-9)
    repeats = 300 if quick else 2000
    sides = {"traced + frozen module, prepared window (baseline)": module_call,
             "eager module, prepared window": eager_call,
             "metro Predictor.predict, 1-sample trajectory": lambda: predictor.predict(time_1, command_1)}
    best = {name: float("inf") for name in sides}
    threads_default = threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for side in sides.values():
            for _ in range(100):
                side()
        for _ in range(5):
            for name, side in sides.items():
                best[name] = min(best[name], _per_call(side, repeats))
    finally:
        torch.set_num_threads(threads)
    reference = best["traced + frozen module, prepared window (baseline)"]
    print(f"inference, one window ({predictor.kind}), one thread, best CPU per call of 5 interleaved rounds "
          f"({_load()}):")
    for name, seconds in best.items():
        print(f"  {name:54s} {seconds * 1e3:8.3f} ms   x{seconds / reference:5.2f}")
    ratio = best["metro Predictor.predict, 1-sample trajectory"] / reference
    print(f"  goal metro <= 1.5x the traced module: {ratio:.2f}x {'met' if ratio <= 1.5 else 'MISSED'}")
    eager = best["eager module, prepared window"]
    goal("models.one_window",
         "inference, one window through `Predictor.predict` (a one-sample commanded trajectory: checks, "
         "features, window, network, scaling), one thread, best CPU per call of 5 interleaved rounds",
         f"{best['metro Predictor.predict, 1-sample trajectory'] * 1e3:.3f} ms = **{ratio:.2f}×**",
         f"traced and frozen plain module on a prepared window {reference * 1e3:.3f} ms; eager module "
         f"{eager * 1e3:.3f} ms (×{eager / reference:.2f})",
         "≤ 1.5× the traced module", ratio <= 1.5)

    count = 40_000 if quick else 200_000
    time_s = np.arange(count) / 100.0
    commanded = predictor_trajectory(time_s)
    windows = predictor.network_windows(time_s, commanded)
    prepared = torch.as_tensor(np.ascontiguousarray(windows), dtype=torch.float32)

    def module_chunks(chunk):
        with torch.inference_mode():
            for part in prepared.split(chunk):
                module(part)

    def module_in_threads(chunk):
        """The plain module's chunks over 2 threads of one intra-op thread each (what metro does)."""
        def run(first):
            with torch.inference_mode():
                for part in parts[first::2]:
                    module(part)

        parts = prepared.split(chunk)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with ThreadPoolExecutor(1) as pool:
                other = pool.submit(run, 1)
                run(0)
                other.result()
        finally:
            torch.set_num_threads(threads)

    chunks = (4096, 16384, 65536) if quick else (1024, 4096, 8192, 16384, 32768, 65536)
    chosen = _nets.INFERENCE_CHUNK
    print(f"inference, {count:,} windows ({predictor.kind}), windows/s from the best of 3 interleaved rounds "
          f"(1 thread: CPU time; 2 threads: wall time), the caller on 1 or 2 torch threads ({_load()}):")
    print(f"  {'chunk':>7s} {'threads':>7s} {'traced module, prepared':>24s} "
          f"{'module, chunks in threads':>26s} {'metro Predictor.predict':>24s} {'ratio':>6s}")
    print("  (threads: the caller's torch setting; the module on 2 threads uses torch's intra-op threads, "
          "or its chunks in 2 threads of one intra-op thread each, as metro does; ratio: metro / the "
          "better module)")
    rates = {}
    try:
        for threads in (1, 2):
            for chunk in chunks:
                torch.set_num_threads(threads)
                # one thread: CPU time (the steadier figure on a shared machine); two: wall time
                timer = _wall if threads > 1 else (lambda function: _per_call(function, 1))
                best_module = best_metro = best_split = float("inf")
                for _ in range(3):
                    best_module = min(best_module, timer(lambda c=chunk: module_chunks(c)))
                    if threads > 1:
                        best_split = min(best_split, timer(lambda c=chunk: module_in_threads(c)))
                    _nets.INFERENCE_CHUNK = chunk
                    try:
                        best_metro = min(best_metro, timer(lambda: predictor.predict(time_s, commanded)))
                    finally:
                        _nets.INFERENCE_CHUNK = chosen
                split = count / best_split if threads > 1 else float("nan")
                rate = rates[threads, chunk] = (max(count / best_module, split if threads > 1 else 0.0),
                                                count / best_metro)
                print(f"  {chunk:7d} {threads:7d} {count / best_module:24,.0f} {split:26,.0f} "
                      f"{rate[1]:24,.0f} {rate[1] / rate[0]:6.2f}x", flush=True)
    finally:
        torch.set_num_threads(threads_default)
    summary = {}
    for threads in (1, 2):
        top = max(rate[0] for (k, _), rate in rates.items() if k == threads)
        if (threads, chosen) in rates:
            ours = rates[threads, chosen][1]
            summary[threads] = ours, top
            print(f"  {threads} thread(s), metro's chunk {chosen}: {ours:,.0f} windows/s, "
                  f"x{ours / top:.2f} the module's best on {threads} thread(s) ({top:,.0f}): goal >= 0.9x "
                  f"{'met' if ours >= 0.9 * top else 'MISSED'}; >= 1,000,000 windows/s "
                  f"{'met' if ours >= 1e6 else 'MISSED'}")
    if len(summary) == 2:
        (one, one_top), (two, two_top) = summary[1], summary[2]
        parity = min(one / one_top, two / two_top)
        goal("models.batched",
             f"inference, batched: `Predictor.predict` of a {count:,}-sample trajectory (windows built from "
             f"the commanded poses), chunks of {chosen:,}; 1 thread CPU time, 2 threads wall (curve over "
             "chunk sizes in the benchmark's output)",
             f"2 threads: **{two:,.0f} windows/s** (×{two / two_top:.2f}); 1 thread: {one:,.0f} windows/s "
             f"(×{one / one_top:.2f})",
             f"the traced module on prepared contiguous windows, its best chunk: {two_top:,.0f} windows/s "
             f"on 2 threads, {one_top:,.0f} on 1",
             "≥ 0.9× the module; ≥ 1,000,000 windows/s on the machine's cores", parity >= 0.9 and two >= 1e6,
             "; ".join(why for why, missed in (
                 (f"×{one / one_top:.2f} the module on 1 thread", one < 0.9 * one_top),
                 (f"×{two / two_top:.2f} the module on 2 threads", two < 0.9 * two_top),
                 (f"{two:,.0f} windows/s on 2 threads", two < 1e6)) if missed))


def _wall(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def _home() -> np.ndarray:
    from metro.kinematics import StewartPlatform

    return StewartPlatform.from_toml(ROOT / "sample_data" / "robots" / "lab_hexapod.toml").home_pose


def predictor_trajectory(time_s: np.ndarray) -> np.ndarray:
    """A multi-axis figure-eight with rotations about the sample robot's home pose (mm, deg)."""
    poses = np.tile(_home(), (time_s.size, 1))
    phase = 2 * np.pi * 0.05 * time_s
    poses[:, 0] += 40 * np.sin(phase)
    poses[:, 1] += 20 * np.sin(2 * phase)
    poses[:, 2] += 10 * np.sin(0.5 * phase)
    poses[:, 3] += 2 * np.cos(phase)
    poses[:, 5] += 3 * np.sin(phase)
    return poses


_COMPENSATE = """
import sys, time, pandas, torch
torch.set_num_threads(int(sys.argv[1]))
from metro import kinematics, models
from metro.workflows import compensate_files
models.load_predictor, models.compensate, kinematics.Trajectory   # the lazy imports, before the clock
cpu, wall = time.process_time(), time.perf_counter()
result = compensate_files(sys.argv[2], sys.argv[3], "iterative", sys.argv[4])
print(result.iterations, time.perf_counter() - wall, time.process_time() - cpu)
"""


def _compensate_in(tree: Path, threads: int, model: Path, trajectory: Path,
                   out: Path) -> tuple[int, float, float]:
    """``compensate_files`` in a fresh interpreter with ``tree``'s metro: evaluations, wall, CPU."""
    source = tree / "src" if (tree / "src" / "metro").exists() else tree
    env = {**os.environ, "PYTHONPATH": str(source)}
    arguments = [str(threads), str(model), str(trajectory), str(out)]
    done = subprocess.run([sys.executable, "-c", _COMPENSATE, *arguments], env=env, cwd=tree,
                          capture_output=True, text=True, check=True)
    evaluations, wall, cpu = done.stdout.split()[-3:]
    return int(evaluations), float(wall), float(cpu)


def _compensate(quick: bool, predictor) -> None:
    import metro
    from metro.core import POSE_COLUMNS
    from metro.models import save_predictor

    sys.path.insert(0, str(Path(__file__).resolve().parent))   # benchmarks are loaded as files
    from _against import against_tree

    seconds = 360.0 if quick else 3600.0
    time_s = np.arange(int(seconds * 100)) / 100.0
    desired = predictor_trajectory(time_s)
    here = Path(metro.__file__).resolve().parent.parent
    here = here.parent if here.name == "src" else here
    trees = {"this tree": here}
    if against_tree():
        trees["previous release (--against)"] = Path(against_tree()).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        model, trajectory, out = tmp / "model.pt", tmp / "desired.csv", tmp / "command.csv"
        save_predictor(predictor, model)
        header = "time_s," + ",".join(POSE_COLUMNS)
        np.savetxt(trajectory, np.column_stack([time_s, desired]), delimiter=",", header=header,
                   comments="", fmt="%.9g")
        print(f"compensate, {time_s.size:,} poses ({seconds:g} s at 100 Hz), iterative, {predictor.kind} "
              f"checkpoint; compensate_files (read the CSV, load the model, compensate, write the CSV) in a "
              f"fresh process after its imports, best of 2 interleaved rounds ({_load()}):")
        best = {}
        for _ in range(2):
            for name, tree in trees.items():
                for threads in (1, 2):
                    evaluations, wall, cpu = _compensate_in(tree, threads, model, trajectory, out)
                    key = name, threads
                    if key not in best or wall < best[key][1]:
                        best[key] = (evaluations, wall, cpu)
        for (name, threads), (evaluations, wall, cpu) in best.items():
            print(f"  {name:30s} {threads} torch thread(s): {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                  f"{evaluations} model evaluations   goal <= 2 s: {'met' if wall <= 2.0 else 'MISSED'}")
        command = [sys.executable, "-c", "from metro.cli.main import main; main()", "compensate", str(model),
                   "--trajectory", str(trajectory), "--method", "iterative", "-o", str(out)]
        # the fresh command imports the same metro as this process (a checkout or an install)
        env = {**os.environ, "PYTHONPATH": str(Path(metro.__file__).resolve().parent.parent)}
        start = time.perf_counter()
        subprocess.run(command, check=True, env=env, capture_output=True)
        fresh = time.perf_counter() - start
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import torch"], check=True, env=env)
        bare = time.perf_counter() - start
        print(f"  fresh `metro compensate` (this tree): {fresh:.2f} s wall (a bare "
              f"`python -c 'import torch'`: {bare:.2f} s)  ({_load()})")
        evaluations, two, two_cpu = best["this tree", 2]
        one = best["this tree", 1][1]
        previous = best.get(("previous release (--against)", 1))
        goal("models.compensate",
             f"`metro compensate`, {seconds / 3600:g} h at 100 Hz ({time_s.size:,} poses), iterative, "
             "CNN-GRU: `compensate_files` (read the CSV, load the model, compensate, write the CSV) in a "
             "fresh process after its imports, best of 2",
             f"**{two:.2f} s** wall on 2 threads ({two_cpu:.2f} s CPU), {one:.2f} s on 1 thread; "
             f"{evaluations} model evaluations; a fresh `metro compensate` {fresh:.2f} s, of it "
             f"`import torch` {bare:.2f} s",
             f"the previous release (--against), 1 thread: {previous[1]:.2f} s (×{previous[1] / one:.2f})"
             if previous else "none in this run (no --against)",
             "≤ 2 s", two <= 2.0,
             "the network's windows (every evaluation re-predicts the rows that moved) and the "
             "%.9g text of the output CSV")


def main(quick: bool = False) -> None:
    _training(quick)
    predictor = _predictor("cnn-gru", 20 if quick else 100)
    _inference(quick, predictor)
    _compensate(quick, predictor)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
