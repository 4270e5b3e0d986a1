"""The networks of Song et al. 2025, as their public code builds them (docs/paper_notes.md §3).

Every CNN is a Conv3d stack over (1, channels, H, W) inputs — a kernel as deep as
the input spans all of it (28 channels on the Panda), so the "2D" models are true
2D convolutions with the channels as input — with ReLU, no padding, no BatchNorm or
dropout, a global max pool and one linear layer. The LSTM runs over the joints (112
features each). Shapes below are the Panda's (n = 7); a kernel depth of 28 there
means "the whole depth" (``FULL``), so the same architecture fits any joint count.

==============  ============  ===========================  ==================  ==========
name            input         kernels                      code name           params (4 classes, n = 7)
==============  ============  ===========================  ==================  ==========
stft2dcnn       (28, 9, 13)   (28,3,3) -> (1,3,3)          2L3DCNN, BoundNone  8,820
stft3dcnn       (28, 9, 13)   (7,3,3) -> (1,3,3)  "7+1"    (paper's Table II)  5,796
stft3dcnn-4+7   (28, 9, 13)   (4,3,3) -> (7,3,3)  "4+7"    STFT3DCNN           33,012
stt2dcnn        (28, 16, 13)  (28,3,3) -> (1,3,3)          T2L3DCNN            8,820
stt3dcnn        (28, 16, 13)  (4,3,3) -> (7,3,3)  "4+7"    STT3DCNN            33,012
stt3dcnn-7+1    (28, 16, 13)  (7,3,3) -> (1,3,3)           (EXP3 variant)      5,796
rt2dcnn         (28, 7, 4)    (28,3,3), 32 filters         1L3DTCNN            8,228
rt3dcnn         (28, 7, 4)    (5,3,3) -> (5,1,1)           2L3DTCNN            3,460
lstm            (7, 112)      LSTM(112, 50), last step     RNNSequence         33,004
==============  ============  ===========================  ==================  ==========

Where the paper's text and its code differ the text wins and the code's choice is an
option: the paper's Tables I-II and EXP3 text make STFT3DCNN the 7+1 network and
STT3DCNN the 4+7 one; the code's STFT3DCNN (eval folder "...ESBN4+7") is
``stft3dcnn-4+7``. Table I gives RT3DCNN a (5,3,3) second layer, which cannot fit
the 2-wide feature axis left after the first layer; the code's (5,1,1) is used.
"""

from __future__ import annotations

from dataclasses import dataclass

from contactbench.data.errors import DetectorError

#: Kernel depth that spans the whole input depth (all 4 n channels, or all 28 samples of an RT window).
FULL = 0


@dataclass(frozen=True)
class Architecture:
    """How to build one network: representation, conv kernels (depth, h, w; depth `FULL` = all) and filters."""

    representation: str
    kernels: tuple[tuple[int, int, int], ...] = ()
    filters: tuple[int, ...] = ()
    hidden: int = 0  # LSTM hidden size

    @property
    def is_lstm(self) -> bool:
        return self.hidden > 0


ARCHITECTURES: dict[str, Architecture] = {
    "stft2dcnn": Architecture("stft", ((FULL, 3, 3), (1, 3, 3)), (16, 32)),
    "stft3dcnn": Architecture("stft", ((7, 3, 3), (1, 3, 3)), (16, 32)),
    "stft3dcnn-4+7": Architecture("stft", ((4, 3, 3), (7, 3, 3)), (16, 32)),
    "stt2dcnn": Architecture("stt", ((FULL, 3, 3), (1, 3, 3)), (16, 32)),
    "stt3dcnn": Architecture("stt", ((4, 3, 3), (7, 3, 3)), (16, 32)),
    "stt3dcnn-7+1": Architecture("stt", ((7, 3, 3), (1, 3, 3)), (16, 32)),
    "rt2dcnn": Architecture("rt", ((FULL, 3, 3),), (32,)),
    "rt3dcnn": Architecture("rt", ((5, 3, 3), (5, 1, 1)), (16, 32)),
    "lstm": Architecture("lstm", hidden=50),
}

#: CPU seconds of one exp2 job at 10 epochs (fit and scoring, built-in dataset, 2-core AVX2 machine, float32):
#: only which job `compare run` starts first depends on them (`NetworkDetector.expected_cost`)
TEN_EPOCH_SECONDS = {
    "stft2dcnn": 18.0, "stft3dcnn": 121.0, "stft3dcnn-4+7": 348.0, "stt2dcnn": 9.0, "stt3dcnn": 86.0,
    "stt3dcnn-7+1": 40.0, "rt2dcnn": 5.0, "rt3dcnn": 28.5, "lstm": 9.0,
}

#: Trainable parameters of the 4-class networks, by hand from the paper's code (docs/paper_notes.md §3);
#: the 7+1 networks by the same arithmetic: 16 (7 9 + 1) + 32 (16 9 + 1) + 4 (32 + 1).
PAPER_PARAMETERS = {
    "stft2dcnn": 8_820, "stt2dcnn": 8_820, "stft3dcnn-4+7": 33_012, "stt3dcnn": 33_012,
    "stft3dcnn": 5_796, "stt3dcnn-7+1": 5_796, "rt2dcnn": 8_228, "rt3dcnn": 3_460, "lstm": 33_004,
}


def build_network(name: str, n_classes: int, n_joints: int):
    """A fresh torch module for an architecture on an ``n_joints`` robot (seed torch first for reproducible weights)."""
    from contactbench.learned.networks import ConvClassifier, LSTMClassifier
    from contactbench.representations.spectral import shapes

    if name not in ARCHITECTURES:
        raise DetectorError(f"unknown network {name!r} (known: {', '.join(ARCHITECTURES)})")
    arch = ARCHITECTURES[name]
    shape = shapes(n_joints)[arch.representation]
    if arch.is_lstm:
        return LSTMClassifier(input_size=shape[1], hidden=arch.hidden, n_classes=n_classes)
    depth = shape[0]
    kernels = []
    for d, h, w in arch.kernels:
        d = depth if d == FULL else d
        if d > depth:
            raise DetectorError(
                f"network {name!r}: a kernel of depth {d} does not fit {depth} channels ({n_joints} joints)"
            )
        kernels.append((d, h, w))
        depth = depth - d + 1
    return ConvClassifier(kernels=tuple(kernels), filters=arch.filters, n_classes=n_classes,
                          hankel=arch.representation == "stt")


def count_parameters(module) -> int:
    """Trainable parameters of a torch module."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
