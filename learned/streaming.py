"""Fast paths of a trained network, chosen by what its module declares (``fast_paths``, `learned.networks`).

A network detector classifies one window per decision. Two properties of a network
make that cheaper than one torch call per window, exactly (to float rounding):

- ``SLIDING`` (`ConvClassifier`): consecutive hop-1 windows share all but their newest
  time slice. A whole recording then runs as one pass over its time axis, chunk by
  chunk (`sliding_probas`, `ConvClassifier.sliding_logits`), and a stream costs one new
  slice per layer per sample (`SlidingStream`, `learned.networks.StreamingConv`).
- ``COMPILED_LSTM`` (`LSTMClassifier`): one window runs through the compiled LSTM cell
  (`learned.kernels.lstm_logits`, float64 weights) instead of a torch call, whose fixed
  cost dominates so small a network; at any hop.

`window_stream` picks a stream's path for a network, hop and representation; None means
the plain path (the detector's `_predict_proba` on each represented window).
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import numpy as np

from contactbench.representations.spectral import NPERSEG
from contactbench.representations.windows import WINDOW

if TYPE_CHECKING:
    from contactbench.learned.networks import StreamingConv

#: Capability: consecutive hop-1 windows share all but their newest time slice.
SLIDING = "sliding"
#: Capability: the module is the one-layer LSTM and linear layer that `learned.kernels.lstm_logits` computes.
COMPILED_LSTM = "compiled-lstm"
#: Every capability a network module may declare.
FAST_PATHS = frozenset({SLIDING, COMPILED_LSTM})
#: Windows per chunk of the hop-1 sliding pass of a convolutional network over a recording.
SLIDING_CHUNK = 2048
#: Axis of time in a ConvClassifier's activations per representation, for hop-1 streaming.
STREAMING_TIME_AXIS = {"stft": 4, "stt": 3, "rt": 2}


def fast_paths(network) -> frozenset[str]:
    """The fast paths a network module declares (none for a module that declares nothing)."""
    return getattr(type(network), "fast_paths", frozenset())


def slides(network, representation: str, hop: int) -> bool:
    """Whether windows ``hop`` samples apart of this network and representation can share their slices."""
    return hop == 1 and SLIDING in fast_paths(network) and representation in STREAMING_TIME_AXIS


def _softmax(logits) -> np.ndarray:
    import torch

    return torch.softmax(logits, dim=1).numpy()


def sliding_probas(network, represent: Callable[[np.ndarray], np.ndarray], representation: str,
                   matrix: np.ndarray, ends: np.ndarray, threads: int) -> np.ndarray:
    """Class probabilities (windows, classes) of the hop-1 windows ending at ``ends``, by one sliding pass.

    Parameters
    ----------
    network : ConvClassifier
    represent : callable
        The detector's representation of a (1, channels, samples) batch.
    matrix : ndarray (N, channels)
        The conditioned channel matrix of the recording.
    ends : ndarray of int
        Consecutive window ends (hop 1).
    threads : int
        torch threads.
    """
    import torch

    torch.set_num_threads(threads)
    axis = STREAMING_TIME_AXIS[representation]
    probas = []
    for begin in range(0, ends.size, SLIDING_CHUNK):
        count = min(SLIDING_CHUNK, ends.size - begin)
        first = int(ends[begin]) - (WINDOW - 1)
        span = matrix[first:first + count + WINDOW - 1].T[None]  # (1, channels, samples of `count` windows)
        if network.hankel:
            sequence, frames = span, WINDOW  # the Hankel path reads raw samples
        else:
            sequence = represent(span)
            frames = sequence.shape[axis - 1] - count + 1  # time slices per window
        logits = network.sliding_logits(torch.from_numpy(np.ascontiguousarray(sequence, dtype=np.float32)),
                                        axis, frames)
        probas.append(_softmax(logits))
    return np.concatenate(probas)


class WindowStream(Protocol):
    """A stream's fast path: the class probabilities (1, classes) of the newest window of the buffer."""

    def proba(self, buffer: deque[np.ndarray], represent: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        ...


def _represented(buffer: deque[np.ndarray], represent: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The buffer's window, represented: (1, ...)."""
    return represent(np.array(buffer).T[None])


class SlidingStream:
    """A convolutional network at hop 1: the first window in full, each later one as its newest slice
    (`learned.networks.StreamingConv`)."""

    def __init__(self, network, representation: str, threads: int):
        self.network, self.representation, self.threads = network, representation, threads
        self._streamer: StreamingConv | None = None

    def proba(self, buffer: deque[np.ndarray], represent: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        import torch

        from contactbench.learned.networks import StreamingConv
        from contactbench.representations.spectral import newest_slice

        if self._streamer is None:
            torch.set_num_threads(self.threads)
            self._streamer = StreamingConv(self.network, STREAMING_TIME_AXIS[self.representation])
            logits = self._streamer.start(torch.from_numpy(_represented(buffer, represent)))
        else:
            recent = np.array(list(itertools.islice(buffer, WINDOW - NPERSEG, WINDOW))).T  # (channels, 16)
            column = newest_slice(self.representation, recent).astype(np.float32)[None]
            logits = self._streamer.push(torch.from_numpy(column))
        return _softmax(logits)


class CompiledLSTMWindow:
    """An `LSTMClassifier` on one window through the compiled cell (`learned.kernels.lstm_logits`)."""

    def __init__(self, network):
        self.network = network
        self._weights: tuple[np.ndarray, ...] | None = None

    def proba(self, buffer: deque[np.ndarray], represent: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        from contactbench.learned.kernels import lstm_logits

        if self._weights is None:  # the weights in float64, once per stream
            lstm, fc = self.network.lstm, self.network.fc
            state = {k: v.detach().double().numpy() for k, v in lstm.state_dict().items()}
            self._weights = (state["weight_ih_l0"], state["weight_hh_l0"], state["bias_ih_l0"] + state["bias_hh_l0"],
                             fc.weight.detach().double().numpy(), fc.bias.detach().double().numpy())
        logits = np.empty(self._weights[3].shape[0])
        lstm_logits(_represented(buffer, represent)[0].astype(np.float64), *self._weights, logits)
        shifted = np.exp(logits - logits.max())
        return (shifted / shifted.sum())[None]


def window_stream(network, representation: str, hop: int, threads: int) -> WindowStream | None:
    """The fast path of one stream of ``network`` (None: the plain path), from its declared ``fast_paths``."""
    if COMPILED_LSTM in fast_paths(network):
        return CompiledLSTMWindow(network)
    if slides(network, representation, hop):
        return SlidingStream(network, representation, threads)
    return None
