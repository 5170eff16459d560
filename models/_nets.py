"""The sequence network (torch ``nn.Module``): trained and evaluated in PyTorch.

``SequenceNet`` is the paper's CNN-GRU (Table 2) when ``conv_filters = (6, 3)`` and
its GRU baseline when ``conv_filters = ()``: Conv1d layers over time (same padding,
ReLU), a one-layer GRU, and a fully connected layer on the last hidden state.

The network has a few hundred weights, so its work is far too small to split
across threads: training and inference on the CPU run on one intra-op thread
(:func:`single_thread`; docs/performance.md has the measurements).
"""

from __future__ import annotations

import contextlib
import threading
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch import nn

from ._exceptions import ModelError

OUTPUTS = 6

INFERENCE_CHUNK = 16384
"""Windows per forward call at inference: the GRU's gates of one chunk stay in cache."""

PARALLEL_CHUNK = 4096
"""Smallest chunk shared among threads: a batch below twice this is one call."""

_KEPT = threading.local()
"""Per thread, the input buffer of its last :func:`predict_windows` call (reused for the same shape)."""


def resolve_device(device: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cuda`` without a GPU is an error.

    The one place where a device name becomes a torch device (training, the
    predictor's network), so a missing GPU gives the same one-line error everywhere.

    Parameters
    ----------
    device : str

    Returns
    -------
    torch.device
    """
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise ModelError(f"device 'cuda': no CUDA device is available (torch {torch.__version__}, "
                         f"{'built without CUDA' if torch.version.cuda is None else 'no GPU visible'})")
    return torch.device(device)


@contextlib.contextmanager
def single_thread(device: torch.device | str = "cpu") -> Iterator[None]:
    """Run the block on one intra-op torch thread (CPU only), restoring the setting after.

    Parameters
    ----------
    device : torch.device or str
        Nothing changes for a CUDA device.
    """
    previous = torch.get_num_threads()
    if previous == 1 or torch.device(device).type != "cpu":
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class SequenceNet(nn.Module):
    """Conv1d stack + GRU + linear head: windows (B, T, C) -> pose errors (B, 6).

    Parameters
    ----------
    in_channels : int
        Input channels C per time step.
    conv_filters : sequence of int
        Filters of each Conv1d layer (empty: plain GRU).
    kernel_size : int
        Odd kernel width of every Conv1d layer.
    gru_units : int
        Hidden size H of the GRU.

    Examples
    --------
    >>> net = SequenceNet(6, (6, 3), 3, 6)
    >>> net.predict(np.zeros((4, 10, 6))).shape
    (4, 6)
    """

    def __init__(self, in_channels: int, conv_filters: Sequence[int], kernel_size: int,
                 gru_units: int) -> None:
        super().__init__()
        self.in_channels = in_channels
        layers: list[nn.Module] = []
        channels = in_channels
        for filters in conv_filters:
            layers += [nn.Conv1d(channels, filters, kernel_size, padding=kernel_size // 2), nn.ReLU()]
            channels = filters
        self.conv = nn.Sequential(*layers)
        self.gru = nn.GRU(channels, gru_units, batch_first=True)
        self.head = nn.Linear(gru_units, OUTPUTS)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """Predict the (normalised) error at the last sample of each window.

        Parameters
        ----------
        windows : torch.Tensor, shape (B, T, C)

        Returns
        -------
        torch.Tensor, shape (B, 6)
        """
        features = self.conv(windows.transpose(1, 2)).transpose(1, 2)  # -> (B, T, F)
        _, last = self.gru(features)                                   # -> (1, B, H)
        return self.head(last[0])                                      # -> (B, 6)

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Evaluate windows at inference: eval mode, ``torch.inference_mode``, one thread.

        The windows go through the network in batched calls of :data:`INFERENCE_CHUNK`
        windows (:func:`predict_windows`) on the module's device, in its dtype.
        :class:`~models.Predictor` runs the same function on this module traced and
        frozen (:func:`frozen`).

        Parameters
        ----------
        windows : numpy.ndarray, shape (B, T, C)
            Normalised input windows.

        Returns
        -------
        numpy.ndarray, shape (B, 6), float64
        """
        if self.training:
            self.eval()
        return predict_windows(self, windows, self.head.bias)


def frozen(net: SequenceNet, window: int) -> torch.jit.ScriptModule:
    """Trace and freeze the module for inference on its device: the same ops, the same weights.

    Tracing records the module's own ``forward`` (Conv1d, ``aten::gru``, Linear) once;
    freezing makes the weights constants.  The call then skips the ``nn.Module``
    machinery and the Python of ``nn.GRU.forward`` (about a third of a one-window
    call); the outputs equal the eager module's (tests/test_models.py).  The batch size
    stays free; the trace is specific to the device and dtype of the weights.
    ``torch.jit`` is deprecated in favour of ``torch.compile``, which was measured
    slower here (docs/performance.md), so its warnings are silenced at this one call.
    The tracer's own re-run check (``check_trace``) is off: it compares through
    ``torch.testing.assert_close``, whose first call imports ``torch.distributed.tensor``
    and sympy (0.71 s of every fresh process that predicts, against 0.02 s for the trace
    itself); the equality with the eager module is what the tests check.

    Parameters
    ----------
    net : SequenceNet
    window : int
        Samples per window of the example input.

    Returns
    -------
    torch.jit.ScriptModule
        Callable as ``module(windows)`` with windows (B, T, C) -> (B, 6).
    """
    parameter = net.head.bias
    example = torch.zeros((2, window, net.in_channels), dtype=parameter.dtype, device=parameter.device)
    net.eval()
    with warnings.catch_warnings(), single_thread(parameter.device), torch.inference_mode():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(net, example, check_trace=False))


def predict_windows(module: nn.Module | torch.jit.ScriptModule, windows: np.ndarray,
                    parameter: torch.Tensor, rows: np.ndarray | None = None) -> np.ndarray:
    """Run ``module`` over windows in chunks of :data:`INFERENCE_CHUNK`, one thread each, no autograd.

    Each chunk is copied into an input buffer allocated once per worker (the module's
    dtype, laid out (B, C, T) so the first Conv1d reads it as it is) and the outputs go
    into one preallocated (B, 6) tensor: no per-chunk allocation.  On the CPU the chunks
    are shared among as many threads as the caller's torch intra-op setting
    (``torch.get_num_threads()``; 1 in the batch runner's workers and inside training),
    each running its chunks on one intra-op thread: the network is too small for
    intra-op threads (their barriers spin when the other core is busy), but whole
    chunks run side by side without any synchronisation.  A batch below
    ``2 * PARALLEL_CHUNK`` windows is one call in the calling thread.

    Parameters
    ----------
    module : SequenceNet or its :func:`frozen` form
    windows : numpy.ndarray, shape (N, T, C)
        Normalised input windows (a strided view is fine: nothing is copied whole).
    parameter : torch.Tensor
        A weight of the module: gives its device and dtype.
    rows : numpy.ndarray of int, shape (B,), optional
        Evaluate only these windows (default: all, B = N).

    Returns
    -------
    numpy.ndarray, shape (B, 6), float64
    """
    count = windows.shape[0] if rows is None else rows.shape[0]
    _, window, channels = windows.shape
    dtype = torch.float64 if parameter.dtype == torch.float64 else torch.float32
    device = parameter.device
    if count == 0:
        return np.zeros((0, OUTPUTS))
    on_cpu = device.type == "cpu"
    workers = torch.get_num_threads() if on_cpu else 1
    chunk = min(count, INFERENCE_CHUNK)
    if workers > 1 and count >= 2 * PARALLEL_CHUNK:
        chunk = min(chunk, max(PARALLEL_CHUNK, -(-count // workers)))
    workers = min(workers, -(-count // chunk))
    # one input buffer per worker, made before inference mode (a tensor made inside it costs
    # ~10 us more per call); the calling thread keeps its last one for the next call of the
    # same shape (a one-window prediction then allocates nothing)
    staging_dtype = np.float64 if dtype == torch.float64 else np.float32
    kept = getattr(_KEPT, "buffer", None)
    if kept is not None and kept[0].shape == (chunk, channels, window) and kept[0].dtype == staging_dtype:
        first_staging, first_buffer = kept
    else:
        first_staging = np.empty((chunk, channels, window), staging_dtype)
        first_buffer = torch.from_numpy(first_staging)
        _KEPT.buffer = first_staging, first_buffer
    staging = [first_staging,
               *(np.empty((chunk, channels, window), staging_dtype) for _ in range(workers - 1))]
    buffers = [first_buffer, *(torch.from_numpy(array) for array in staging[1:])]

    def run(first: int) -> torch.Tensor:
        """Chunks ``first``, ``first + workers``, ... through one buffer (the last output when one chunk)."""
        buffer, view = buffers[first], staging[first].transpose(0, 2, 1)   # view: (chunk, T, C)
        result = None
        with torch.inference_mode():                                    # per thread
            for start in range(first * chunk, count, workers * chunk):
                size = min(chunk, count - start)
                part = windows[start:start + size] if rows is None else windows[rows[start:start + size]]
                np.copyto(view if size == chunk else view[:size], part, casting="unsafe")
                batch = buffer if size == chunk else buffer[:size]
                result = module((batch if on_cpu else batch.to(device)).transpose(1, 2))  # (B, T, C)
                if out is not None:
                    out[start:start + size] = result
        return result

    with single_thread(device), torch.inference_mode():
        if count == chunk:                                              # one call: no output buffer
            np.copyto(staging[0].transpose(0, 2, 1), windows if rows is None else windows[rows],
                      casting="unsafe")
            out = module((buffers[0] if on_cpu else buffers[0].to(device)).transpose(1, 2))
        elif workers == 1:
            out = torch.empty((count, OUTPUTS), dtype=dtype, device=device)
            run(0)
        else:
            out = torch.empty((count, OUTPUTS), dtype=dtype, device=device)
            with ThreadPoolExecutor(workers - 1) as pool:
                others = [pool.submit(run, first) for first in range(1, workers)]
                run(0)
                for other in others:
                    other.result()
        return (out if on_cpu else out.cpu()).numpy().astype(np.float64)
