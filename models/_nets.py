"""The sequence networks (torch ``nn.Module``) and an exact NumPy forward pass.

``SequenceNet`` is the paper's CNN-GRU (Table 2) when ``conv_filters = (6, 3)`` and
its GRU baseline when ``conv_filters = ()``: Conv1d layers over time (same padding,
ReLU), a one-layer GRU, and a fully connected layer on the last hidden state.

:func:`numpy_forward` evaluates the same network from its weights with NumPy in
float64; it is what predictors use at inference (no autograd or dispatcher
overhead: one small window in a few microseconds, large batches in cache-sized
chunks).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

OUTPUTS = 6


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
    """

    def __init__(self, in_channels: int, conv_filters: Sequence[int], kernel_size: int,
                 gru_units: int) -> None:
        super().__init__()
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


def numpy_weights(net: SequenceNet) -> dict[str, np.ndarray]:
    """Copy a network's parameters into float64 NumPy arrays keyed like its state dict.

    Parameters
    ----------
    net : SequenceNet

    Returns
    -------
    dict of str to numpy.ndarray
    """
    return {k: v.detach().cpu().double().numpy().copy() for k, v in net.state_dict().items()}


class NumpyNet:
    """A :class:`SequenceNet` evaluated with NumPy: exact, no autograd, low overhead.

    The weights are prepared once (one matrix per kernel tap, the GRU's r/z hidden
    biases folded into the input projection, sigmoids rewritten as tanh);
    evaluation runs time-major on cache-sized chunks with in-place ufuncs, so a
    single window costs a few dozen small NumPy calls and large batches stream
    through L2.

    Parameters
    ----------
    weights : dict of str to numpy.ndarray
        From :func:`numpy_weights` (or any state dict converted to arrays).
    dtype : numpy dtype
        Arithmetic precision (float64 by default; float32 halves memory traffic).
    """

    def __init__(self, weights: dict[str, np.ndarray], dtype: type = np.float64) -> None:
        self.dtype = np.dtype(dtype)
        cast = {k: np.asarray(v, dtype=self.dtype) for k, v in weights.items()}
        self.conv: list[tuple[np.ndarray, np.ndarray]] = []
        index = 0
        while f"conv.{index}.weight" in cast:
            # (F, C, K) -> (K, C, F): one (C, F) matrix per kernel tap
            self.conv.append((np.ascontiguousarray(cast[f"conv.{index}.weight"].transpose(2, 1, 0)),
                              cast[f"conv.{index}.bias"]))
            index += 2                                                    # conv, relu, conv, relu
        hidden = cast["gru.weight_hh_l0"].shape[1]
        self.hidden = hidden
        # sigmoid(a) = (1 + tanh(a / 2)) / 2: the r and z columns are pre-halved so the
        # gates need one tanh (several times faster than scipy's expit).
        half = np.ones(3 * hidden, dtype=self.dtype)
        half[:2 * hidden] = 0.5
        self.w_ih = np.ascontiguousarray(cast["gru.weight_ih_l0"].T) * half        # (I, 3H)
        self.w_hh = np.ascontiguousarray(cast["gru.weight_hh_l0"].T) * half        # (H, 3H)
        b_in = cast["gru.bias_ih_l0"].copy()
        b_in[:2 * hidden] += cast["gru.bias_hh_l0"][:2 * hidden]         # r, z biases add up
        self.b_in = b_in * half
        self.b_hn = cast["gru.bias_hh_l0"][2 * hidden:].copy()           # n bias is gated by r
        self.w_out = np.ascontiguousarray(cast["head.weight"].T)          # (H, 6)
        self.b_out = cast["head.bias"]

    def __call__(self, windows: np.ndarray, chunk: int = 2048, workers: int = 1) -> np.ndarray:
        """Evaluate windows (B, T, C) -> (B, 6).

        Parameters
        ----------
        windows : numpy.ndarray, shape (B, T, C)
            Normalised input windows.
        chunk : int
            Windows evaluated together.
        workers : int
            Threads sharing the chunks (NumPy releases the GIL inside its kernels);
            results do not depend on it.

        Returns
        -------
        numpy.ndarray, shape (B, 6)
        """
        windows = np.asarray(windows)
        out = np.empty((windows.shape[0], OUTPUTS), dtype=self.dtype)
        starts = range(0, windows.shape[0], chunk)

        def run(start: int) -> None:
            out[start:start + chunk] = self._chunk(windows[start:start + chunk])

        if workers > 1 and len(starts) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(run, starts))
        else:
            for start in starts:
                run(start)
        return out

    def _chunk(self, windows: np.ndarray) -> np.ndarray:
        steps, batch = windows.shape[1], windows.shape[0]
        x = np.ascontiguousarray(windows.transpose(1, 0, 2), dtype=self.dtype)   # -> (T, b, C)
        for taps, bias in self.conv:
            centre = taps.shape[0] // 2
            y = x @ taps[centre]                                          # -> (T, b, F)
            for k in range(taps.shape[0]):
                shift = k - centre                                        # zero ("same") padding
                if shift < 0:
                    y[-shift:] += x[:steps + shift] @ taps[k]
                elif shift > 0:
                    y[:steps - shift] += x[shift:] @ taps[k]
            y += bias
            x = np.maximum(y, 0.0, out=y)
        hidden = self.hidden
        gates_in = x @ self.w_ih                                          # -> (T, b, 3H)
        gates_in += self.b_in
        h = np.zeros((batch, hidden), dtype=self.dtype)
        for t in range(steps):
            gates_h = h @ self.w_hh                                       # -> (b, 3H)
            rz = gates_in[t, :, :2 * hidden] + gates_h[:, :2 * hidden]
            np.tanh(rz, out=rz)
            rz *= 0.5
            rz += 0.5                                                     # sigmoid of r, z
            n = gates_h[:, 2 * hidden:] + self.b_hn
            n *= rz[:, :hidden]
            n += gates_in[t, :, 2 * hidden:]
            np.tanh(n, out=n)
            h -= n
            h *= rz[:, hidden:]
            h += n                                                        # (1 - z) n + z h
        out = h @ self.w_out
        out += self.b_out
        return out


def numpy_forward(weights: dict[str, np.ndarray], windows: np.ndarray,
                  chunk: int = 2048) -> np.ndarray:
    """Evaluate a :class:`SequenceNet` from its weights with NumPy (float64).

    Parameters
    ----------
    weights : dict of str to numpy.ndarray
        From :func:`numpy_weights`.
    windows : numpy.ndarray, shape (B, T, C)
        Normalised input windows.
    chunk : int
        Windows evaluated together; chunks keep the GRU state in cache.

    Returns
    -------
    numpy.ndarray, shape (B, 6)
    """
    return NumpyNet(weights)(windows, chunk=chunk)
