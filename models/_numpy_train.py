"""A NumPy training engine for :class:`~models._nets.SequenceNet` (CPU fast path).

The paper's protocol is ~11,500 Adam steps on batches of 32 windows through a
network with a few hundred weights.  In PyTorch each step is dominated by
dispatcher and autograd overhead (~2 ms on one core); here the forward pass, the
hand-written backward pass (conv → ReLU → … → GRU → linear, MAE or MSE loss) and
Adam run as a few hundred small NumPy calls on one flat float64 parameter vector.

The engine starts from the torch module's initial weights (same seed → same
initialisation as the torch engine) and reproduces PyTorch's GRU equations and
Adam update; tests check its gradients against autograd.
"""

from __future__ import annotations

import numpy as np
import torch

from ._nets import SequenceNet

_BETA1, _BETA2, _EPS = 0.9, 0.999, 1e-8


class NumpySequenceTrainer:
    """Forward, backward and Adam for one SequenceNet, all in NumPy.

    Parameters
    ----------
    net : SequenceNet
        Supplies the architecture and the initial weights (copied).
    loss : str
        ``"mae"`` or ``"mse"`` (means over batch and the 6 outputs, as torch).
    """

    def __init__(self, net: SequenceNet, loss: str = "mae") -> None:
        state = net.state_dict()
        self.names = list(state)
        self.shapes = [tuple(state[k].shape) for k in self.names]
        sizes = [int(np.prod(s)) for s in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.flat = np.concatenate([state[k].detach().double().numpy().ravel() for k in self.names])
        self.grad = np.zeros_like(self.flat)
        self.params = self._views(self.flat)
        self.grads = self._views(self.grad)
        self.loss = loss
        self.m = np.zeros_like(self.flat)
        self.v = np.zeros_like(self.flat)
        self.steps = 0
        self.conv_names = []
        index = 0
        while f"conv.{index}.weight" in self.params:
            self.conv_names.append((f"conv.{index}.weight", f"conv.{index}.bias"))
            index += 2
        self.hidden = self.shapes[self.names.index("gru.weight_hh_l0")][1]

    def _views(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        return {name: flat[self.offsets[i]:self.offsets[i + 1]].reshape(shape)
                for i, (name, shape) in enumerate(zip(self.names, self.shapes, strict=True))}

    # ------------------------------------------------------------------ forward
    def forward(self, windows: np.ndarray, keep: bool = False) -> tuple[np.ndarray, dict | None]:
        """Network output (B, 6) for windows (B, T, C); ``keep`` stores what backward needs.

        Parameters
        ----------
        windows : numpy.ndarray, shape (B, T, C)
        keep : bool

        Returns
        -------
        output : numpy.ndarray, shape (B, 6)
        cache : dict or None
        """
        p = self.params
        x = np.ascontiguousarray(windows.transpose(1, 0, 2), dtype=float)    # -> (T, B, C)
        steps, batch = x.shape[0], x.shape[1]
        conv_cache = []
        for weight_name, bias_name in self.conv_names:
            taps = p[weight_name]                                            # (F, C, K)
            filters, channels, width = taps.shape
            centre = width // 2
            # 2-D matmuls with contiguous operands: numpy's BLAS path, not its slow stacked loop
            flat_x = x.reshape(steps * batch, channels)
            y = (flat_x @ np.ascontiguousarray(taps[:, :, centre].T)).reshape(steps, batch, filters)
            for k in range(width):
                shift = k - centre
                if shift == 0:
                    continue
                lo, hi = max(0, -shift), steps - max(0, shift)
                part = x[lo + shift:hi + shift].reshape(-1, channels) @ np.ascontiguousarray(taps[:, :, k].T)
                y[lo:hi] += part.reshape(hi - lo, batch, filters)
            y += p[bias_name]
            conv_cache.append((x, y))
            x = np.maximum(y, 0.0)
        hidden = self.hidden
        w_hh_t = np.ascontiguousarray(p["gru.weight_hh_l0"].T)               # (H, 3H)
        gates_in = (x.reshape(steps * batch, -1) @ np.ascontiguousarray(p["gru.weight_ih_l0"].T))
        gates_in = gates_in.reshape(steps, batch, 3 * hidden)                # -> (T, B, 3H)
        gates_in += p["gru.bias_ih_l0"]
        b_hh = p["gru.bias_hh_l0"]
        h = np.zeros((batch, hidden))
        if keep:
            hs = np.empty((steps + 1, batch, hidden))
            hs[0] = h
            rs, zs, ns, ghn = (np.empty((steps, batch, hidden)) for _ in range(4))
        for t in range(steps):
            gates_h = h @ w_hh_t                                             # -> (B, 3H)
            gates_h += b_hh
            rz = gates_in[t, :, :2 * hidden] + gates_h[:, :2 * hidden]
            rz *= 0.5
            np.tanh(rz, out=rz)
            rz += 1.0
            rz *= 0.5                                                        # sigmoid
            r, z = rz[:, :hidden], rz[:, hidden:]
            n = r * gates_h[:, 2 * hidden:]
            n += gates_in[t, :, 2 * hidden:]
            np.tanh(n, out=n)
            h = n + z * (h - n)
            if keep:
                rs[t], zs[t], ns[t], ghn[t] = r, z, n, gates_h[:, 2 * hidden:]
                hs[t + 1] = h
        out = h @ np.ascontiguousarray(p["head.weight"].T) + p["head.bias"]
        if not keep:
            return out, None
        return out, {"conv": conv_cache, "gru_in": x, "h": hs, "r": rs, "z": zs, "n": ns, "ghn": ghn}

    def loss_value(self, output: np.ndarray, targets: np.ndarray) -> float:
        """Loss of outputs against targets (mean over all elements).

        Returns
        -------
        float
        """
        diff = output - targets
        return float(np.mean(np.abs(diff)) if self.loss == "mae" else np.mean(diff * diff))

    # ------------------------------------------------------------------ backward
    def backward(self, output: np.ndarray, targets: np.ndarray, cache: dict) -> None:
        """Fill ``self.grad`` with d(loss)/d(parameters).

        Parameters
        ----------
        output : numpy.ndarray, shape (B, 6)
        targets : numpy.ndarray, shape (B, 6)
        cache : dict
            From ``forward(..., keep=True)``.
        """
        p, g = self.params, self.grads
        diff = output - targets
        d_out = (np.sign(diff) if self.loss == "mae" else 2.0 * diff) / diff.size     # (B, 6)
        hs, rs, zs, ns, ghn = cache["h"], cache["r"], cache["z"], cache["n"], cache["ghn"]
        steps, batch, hidden = rs.shape
        g["head.weight"][...] = d_out.T @ hs[-1]
        g["head.bias"][...] = d_out.sum(axis=0)
        dh = d_out @ p["head.weight"]                                        # (B, H)
        w_hh = np.ascontiguousarray(p["gru.weight_hh_l0"])
        d_gates_in = np.empty((steps, batch, 3 * hidden))
        d_gates_h = np.empty((steps, batch, 3 * hidden))
        for t in range(steps - 1, -1, -1):
            r, z, n = rs[t], zs[t], ns[t]
            d_n = dh * (1.0 - z) * (1.0 - n * n)
            d_z = dh * (hs[t] - n) * z * (1.0 - z)
            d_r = d_n * ghn[t] * r * (1.0 - r)
            d_gates_in[t, :, :hidden] = d_r
            d_gates_in[t, :, hidden:2 * hidden] = d_z
            d_gates_in[t, :, 2 * hidden:] = d_n
            d_gates_h[t, :, :2 * hidden] = d_gates_in[t, :, :2 * hidden]
            d_gates_h[t, :, 2 * hidden:] = d_n * r
            dh = dh * z + d_gates_h[t] @ w_hh
        gru_in = cache["gru_in"]                                             # (T, B, I)
        g["gru.weight_ih_l0"][...] = d_gates_in.reshape(-1, 3 * hidden).T @ gru_in.reshape(
            -1, gru_in.shape[2])
        g["gru.bias_ih_l0"][...] = d_gates_in.sum(axis=(0, 1))
        g["gru.weight_hh_l0"][...] = d_gates_h.reshape(-1, 3 * hidden).T @ hs[:-1].reshape(-1, hidden)
        g["gru.bias_hh_l0"][...] = d_gates_h.sum(axis=(0, 1))
        if not self.conv_names:
            return
        d_x = (d_gates_in.reshape(steps * batch, -1) @ p["gru.weight_ih_l0"]).reshape(
            steps, batch, -1)                                                # (T, B, F_last)
        for layer in range(len(self.conv_names) - 1, -1, -1):
            weight_name, bias_name = self.conv_names[layer]
            x, y = cache["conv"][layer]
            d_y = d_x * (y > 0.0)
            taps = p[weight_name]
            d_taps = g[weight_name]
            width = taps.shape[2]
            centre = width // 2
            g[bias_name][...] = d_y.sum(axis=(0, 1))
            channels = x.shape[2]
            need_input_grad = layer > 0
            d_x = np.zeros_like(x) if need_input_grad else None
            for k in range(width):
                shift = k - centre
                lo, hi = max(0, -shift), steps - max(0, shift)               # output rows with input
                x_part = x[lo + shift:hi + shift].reshape(-1, channels)
                dy_part = d_y[lo:hi]
                d_taps[:, :, k] = dy_part.reshape(-1, d_y.shape[2]).T @ x_part
                if need_input_grad:
                    d_x[lo + shift:hi + shift] += (dy_part.reshape(-1, d_y.shape[2])
                                                   @ np.ascontiguousarray(taps[:, :, k])).reshape(
                        hi - lo, batch, channels)

    # ------------------------------------------------------------------ optimiser
    def adam_step(self, learning_rate: float) -> None:
        """One Adam update of every parameter (PyTorch's defaults: betas 0.9/0.999, eps 1e-8).

        Parameters
        ----------
        learning_rate : float
        """
        self.steps += 1
        self.m *= _BETA1
        self.m += (1.0 - _BETA1) * self.grad
        self.v *= _BETA2
        self.v += (1.0 - _BETA2) * self.grad * self.grad
        correction1 = 1.0 - _BETA1 ** self.steps
        correction2 = 1.0 - _BETA2 ** self.steps
        denominator = np.sqrt(self.v) / np.sqrt(correction2) + _EPS
        self.flat -= (learning_rate / correction1) * self.m / denominator

    def train_step(self, windows: np.ndarray, targets: np.ndarray, learning_rate: float) -> float:
        """Forward, backward and Adam on one batch; returns the batch loss before the update.

        Returns
        -------
        float
        """
        output, cache = self.forward(windows, keep=True)
        self.backward(output, targets, cache)
        self.adam_step(learning_rate)
        return self.loss_value(output, targets)

    def evaluate(self, windows: np.ndarray, targets: np.ndarray) -> float:
        """Loss on windows without updating.

        Returns
        -------
        float
        """
        output, _ = self.forward(windows)
        return self.loss_value(output, targets)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Return the current weights as a float32 state dict of the SequenceNet.

        Returns
        -------
        dict of str to torch.Tensor
        """
        return {k: torch.from_numpy(v.astype(np.float32)) for k, v in self.params.items()}
