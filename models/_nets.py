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
from scipy.special import expit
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


def _conv_layers(weights: dict[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    layers = []
    index = 0
    while f"conv.{index}.weight" in weights:
        kernel = weights[f"conv.{index}.weight"]                     # (F, C, K)
        filters, channels, width = kernel.shape
        # rows ordered (k, c) to match the unfolded input below
        layers.append((kernel.transpose(2, 1, 0).reshape(width * channels, filters),
                       weights[f"conv.{index}.bias"]))
        index += 2                                                   # conv, relu, conv, relu
    return layers


def numpy_forward(weights: dict[str, np.ndarray], windows: np.ndarray,
                  chunk: int = 4096) -> np.ndarray:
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
    windows = np.asarray(windows, dtype=float)
    conv = _conv_layers(weights)
    w_ih, w_hh = weights["gru.weight_ih_l0"].T, weights["gru.weight_hh_l0"].T  # (I, 3H), (H, 3H)
    b_ih, b_hh = weights["gru.bias_ih_l0"], weights["gru.bias_hh_l0"]
    w_out, b_out = weights["head.weight"].T, weights["head.bias"]
    hidden = w_hh.shape[0]
    out = np.empty((windows.shape[0], OUTPUTS))
    for start in range(0, windows.shape[0], chunk):
        x = windows[start:start + chunk]                                # (b, T, C)
        b, steps, _ = x.shape
        for kernel, bias in conv:
            width = kernel.shape[0] // x.shape[2]
            pad = width // 2
            padded = np.pad(x, ((0, 0), (pad, pad), (0, 0)))            # (b, T + 2p, C)
            unfolded = np.concatenate([padded[:, k:k + steps] for k in range(width)], axis=2)
            x = np.maximum(unfolded @ kernel + bias, 0.0)               # (b, T, F)
        gates_in = x @ w_ih + b_ih                                      # (b, T, 3H)
        h = np.zeros((b, hidden))
        for t in range(steps):
            gates_h = h @ w_hh + b_hh                                   # (b, 3H)
            rz = expit(gates_in[:, t, :2 * hidden] + gates_h[:, :2 * hidden])
            n = np.tanh(gates_in[:, t, 2 * hidden:] + rz[:, :hidden] * gates_h[:, 2 * hidden:])
            h = n + rz[:, hidden:] * (h - n)                            # (b, H)
        out[start:start + b] = h @ w_out + b_out
    return out
