"""Compiled single-window inference (numba) for the streaming path, where a torch call's fixed cost
dominates a small network.

`lstm_logits` is `learned.networks.LSTMClassifier` on one window: PyTorch's LSTM cell (gates in the
order input, forget, cell, output; c' = f c + i g, h' = o tanh(c')) over the joints, then the linear
layer on the last hidden state. Equal to the torch module to float rounding (tested to 1e-5).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(cache=True)
def lstm_logits(x, w_ih, w_hh, bias, w_fc, b_fc, out):
    """Logits of one window: ``x`` (steps, features); weights as torch stores them (float64), ``bias`` =
    b_ih + b_hh (4 hidden); ``out`` (classes,) is written."""
    hidden = w_hh.shape[1]
    h = np.zeros(hidden)
    c = np.zeros(hidden)
    gates = np.empty(4 * hidden)
    for step in range(x.shape[0]):
        for row in range(4 * hidden):
            total = bias[row]
            for j in range(x.shape[1]):
                total += w_ih[row, j] * x[step, j]
            for j in range(hidden):
                total += w_hh[row, j] * h[j]
            gates[row] = total
        for k in range(hidden):
            i = _sigmoid(gates[k])
            f = _sigmoid(gates[hidden + k])
            g = math.tanh(gates[2 * hidden + k])
            o = _sigmoid(gates[3 * hidden + k])
            c[k] = f * c[k] + i * g
            h[k] = o * math.tanh(c[k])
    for row in range(out.shape[0]):
        total = b_fc[row]
        for j in range(hidden):
            total += w_fc[row, j] * h[j]
        out[row] = total
