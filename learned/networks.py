"""The torch modules behind `learned.models.ARCHITECTURES` (imported only when a network is built).

Two exact reformulations make the paper's Conv3d stacks fast on a CPU; the
parameters (and so checkpoints and parameter counts) are those of plain
``nn.Conv3d`` layers:

- **STT inputs are Hankel.** Column i of a pseudo-spectrogram is x[i:i+16], so
  T[f, i] = x[f + i]. A 3x3 kernel k on a Hankel image gives a Hankel image,
  out[a, b] = sum_s kappa[s] x[a + b + s] with kappa[s] = sum_{u+v=s} k[u, v]
  (s = 0..4), and ReLU keeps it Hankel. So each (d, 3, 3) layer equals a
  (d, 5) convolution over (channel, time) of the raw window with the kernel's
  anti-diagonal sums, and the global max over (a, b) is the max over a + b.
  STT3DCNN's second layer drops from 66 M to 7 M multiply-adds per window.
  (It also means only 5 of every 9 kernel weights matter: an observation about
  the paper's architecture, not a change to it.)
- **Depth slices as channels:** a Conv3d with kernel depth d equals a Conv2d over
  overlapping depth slices stacked as channels. At batch 1 this is 3x faster
  than PyTorch's Conv3d on a CPU. In training batches it pays for the first
  layer (one input channel): there oneDNN's Conv3d weight gradient runs at a
  fraction of the matrix product's rate on AVX2 (46 ms of a 128 ms STFT3DCNN step,
  20 ms as a Conv2d: benchmarks/train_step_profile.py); the deeper layers keep
  Conv3d, which runs near the product's rate there.
"""

from __future__ import annotations

from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

SMALL_BATCH = 8


def _conv3d_as_2d(x: torch.Tensor, conv: nn.Conv3d) -> torch.Tensor:
    """``conv(x)`` computed as one Conv2d over depth slices (exact up to rounding)."""
    batch, channels, depth, height, width = x.shape
    out, _, d, kh, kw = conv.weight.shape
    slices = depth - d + 1
    stacked = x.unfold(2, d, 1).permute(0, 2, 1, 5, 3, 4).reshape(batch * slices, channels * d, height, width)
    y = F.conv2d(stacked, conv.weight.reshape(out, channels * d, kh, kw), conv.bias)
    return y.reshape(batch, slices, out, y.shape[-2], y.shape[-1]).transpose(1, 2)


def _antidiagonal_kernel(conv: nn.Conv3d) -> torch.Tensor:
    """(O, C, d, 5) time kernel equal to a (d, 3, 3) kernel applied to Hankel images."""
    weight = conv.weight  # (O, C, d, 3, 3)
    parts = [sum(weight[..., u, s - u] for u in range(max(0, s - 2), min(2, s) + 1)) for s in range(5)]
    return torch.stack(parts, dim=-1)


class ConvClassifier(nn.Module):
    """Conv3d stack (ReLU, no padding) over (B, D, H, W) as (B, 1, D, H, W), global max pool, linear.

    Parameters
    ----------
    kernels, filters
        Per layer kernel (depth, h, w) and filter count.
    n_classes : int
    hankel : bool
        The input is an STT pseudo-spectrogram: use the exact Hankel shortcut.
    """

    #: Fast paths (`learned.streaming`): hop-1 windows share their slices (`sliding_logits`, `StreamingConv`).
    fast_paths: ClassVar[frozenset[str]] = frozenset({"sliding"})

    def __init__(self, *, kernels: tuple[tuple[int, int, int], ...], filters: tuple[int, ...], n_classes: int,
                 hankel: bool = False):
        super().__init__()
        self.convs = nn.ModuleList()
        channels = 1
        for kernel, count in zip(kernels, filters):
            self.convs.append(nn.Conv3d(channels, count, kernel_size=kernel))
            channels = count
        self.fc = nn.Linear(channels, n_classes)
        self.hankel = hankel and all(k[1:] == (3, 3) for k in kernels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.first_activation(x)
        for conv in self.convs:
            h = self.layer(conv, h)
        return self.fc(h.flatten(2).amax(dim=2))

    def first_activation(self, x: torch.Tensor) -> torch.Tensor:
        """What the first layer reads: (B, 1, D, H, W), or for the Hankel path the raw window (B, 1, channels, 28)."""
        if not self.hankel:
            return x.unsqueeze(1)
        # recover the raw window from the pseudo-spectrogram: x[0..15] is column 0, x[16..27] the last row
        return torch.cat([x[:, :, :, 0], x[:, :, -1, 1:]], dim=2).unsqueeze(1)

    def layer(self, conv: nn.Conv3d, h: torch.Tensor) -> torch.Tensor:
        """One convolution and ReLU by the fastest exact path: the Hankel (d, 5) kernel over raw time,
        depth slices as channels at small batches and for a first layer (one input channel), else Conv3d."""
        if self.hankel:
            return torch.relu(F.conv2d(h, _antidiagonal_kernel(conv), conv.bias))
        as_2d = h.shape[0] <= SMALL_BATCH or conv.in_channels == 1
        return torch.relu(_conv3d_as_2d(h, conv) if as_2d else conv(h))

    def time_extent(self, conv: nn.Conv3d, time_axis: int) -> int:
        """The kernel's extent along time (axis ``time_axis`` of the activations; the Hankel path: 5 raw samples)."""
        return 5 if self.hankel else conv.weight.shape[time_axis]

    def sliding_logits(self, x: torch.Tensor, time_axis: int, frames: int) -> torch.Tensor:
        """Logits (windows, classes) of every run of ``frames`` consecutive time slices of one long input.

        ``x`` (1, ...) is the network's input layout with a time axis longer than one window (for the
        Hankel path: the raw samples, (1, channels, T)). Without padding, each layer maps the long
        input to the activations of all its windows at once, and a window's global max pool is a
        sliding max over the per-slice maxima: every slice is computed once instead of once per window
        (the batch counterpart of `StreamingConv`; equal to `forward` per window up to float rounding).
        """
        axis = 3 if self.hankel else time_axis
        with torch.inference_mode():
            h, span = x.unsqueeze(1), frames  # the Hankel path: (1, 1, channels, T) raw samples
            for conv in self.convs:
                h = self.layer(conv, h)
                span -= self.time_extent(conv, axis) - 1
            other = tuple(d for d in range(2, h.dim()) if d != axis)
            maxima = h.amax(dim=other) if other else h  # (1, filters, slices)
            pooled = F.max_pool1d(maxima, kernel_size=span, stride=1)  # (1, filters, windows)
            return self.fc(pooled[0].transpose(0, 1))

    def plain_forward(self, x: torch.Tensor) -> torch.Tensor:
        """The textbook Conv3d path, for checking the shortcuts."""
        h = x.unsqueeze(1)
        for conv in self.convs:
            h = torch.relu(conv(h))
        return self.fc(h.amax(dim=(2, 3, 4)))


class LSTMClassifier(nn.Module):
    """One LSTM layer over the joints (``input_size`` = 112 features each); the last step feeds a linear layer."""

    #: Fast paths (`learned.streaming`): one window through the compiled cell `learned.kernels.lstm_logits`.
    fast_paths: ClassVar[frozenset[str]] = frozenset({"compiled-lstm"})

    def __init__(self, *, input_size: int, hidden: int, n_classes: int):
        super().__init__()
        self.lstm = nn.LSTM(input_size=input_size, hidden_size=hidden, num_layers=1, batch_first=True)
        self.fc = nn.Linear(hidden, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return self.fc(out[:, -1, :])


class StreamingConv:
    """A `ConvClassifier` evaluated window after window at hop 1, one new time slice at a time.

    Consecutive windows at hop 1 share all but their newest slice along time (an STFT frame,
    or a raw sample for STT and RT). A convolution without padding maps slices to slices
    that depend only on the kernel's extent along time, so the next window's activations are
    the previous ones shifted by one slice plus one new slice per layer, and the global max
    pool is the max over the per-slice maxima of the last window. Each layer's new slice is
    one convolution over the spatial axes, its last ``extent`` input slices stacked as
    channels (time-major, the kernel rearranged to match). `start` runs the full network on
    a first window; `push` then costs one output slice per layer. Equal to ``net(x)`` up to
    float rounding (tested to 1e-5).

    Parameters
    ----------
    net : ConvClassifier
    time_axis : int
        Axis of time in the network's 5-D activations (B, C, D, H, W): 4 for STFT frames,
        2 for the raw stack; the Hankel STT path always streams its raw samples.
    """

    def __init__(self, net: ConvClassifier, time_axis: int):
        self.net = net
        with torch.no_grad():
            if net.hankel:  # activations (B, C, depth, time); kernels (O, C, d, 5)
                self.axis = 3
                weights = [(_antidiagonal_kernel(conv), conv.bias) for conv in net.convs]
            else:
                self.axis = time_axis
                weights = [(conv.weight, conv.bias) for conv in net.convs]
            self.extents = [net.time_extent(conv, self.axis) for conv in net.convs]
            self.kernels = []
            for weight, bias in weights:
                moved = weight.movedim(self.axis, 1)  # (O, extent, C, rest...)
                self.kernels.append((moved.reshape(moved.shape[0], -1, *moved.shape[3:]).contiguous(),
                                     bias.detach().clone()))
        self.conv = F.conv1d if len(self.kernels[0][0].shape) == 3 else F.conv2d

    def _slices(self, h: torch.Tensor, count: int) -> list[torch.Tensor]:
        size = h.shape[self.axis]
        return [h.select(self.axis, i).contiguous() for i in range(size - count, size)]

    def start(self, x: torch.Tensor) -> torch.Tensor:
        """Logits of a first window ``x`` (1, ...) in the network's input layout; keeps its activations."""
        with torch.inference_mode():
            h = self.net.first_activation(x)
            self.inputs = []
            for conv, extent in zip(self.net.convs, self.extents):
                self.inputs.append(self._slices(h, extent - 1))
                h = self.net.layer(conv, h)
            self.maxima = [s.flatten(2).amax(dim=2) for s in self._slices(h, h.shape[self.axis])]
            return self.net.fc(torch.stack(self.maxima).amax(dim=0))

    def push(self, column: torch.Tensor) -> torch.Tensor:
        """Logits of the next window from its newest input slice, (1, C, spatial...) without the time axis."""
        with torch.inference_mode():
            h = column
            for k, (kernel, bias) in enumerate(self.kernels):
                self.inputs[k].append(h)
                h = torch.relu(self.conv(torch.cat(self.inputs[k], dim=1), kernel, bias))
                del self.inputs[k][0]
            self.maxima.append(h.flatten(2).amax(dim=2))
            del self.maxima[0]
            return self.net.fc(torch.stack(self.maxima).amax(dim=0))
