"""Rate conversion of recordings, with an anti-aliasing filter.

Detectors that count samples (the learned ones: a 28-sample window is 140 ms at
200 Hz) declare their rate with the ``sample_rate`` tag; a recording at another
rate is converted here on request (``--rate``, ``--resample``), never silently.

The signals are first put on a uniform grid at their own nominal rate (linear
interpolation across the short transport gaps a bag may hold: the only place where
contactbench fills samples, and only when asked), then converted with
`scipy.signal.resample_poly` (a polyphase FIR low-pass at the new Nyquist rate).
Labels and truth take the value of the nearest original sample.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np

from contactbench.data.errors import RecordingError
from contactbench.data.recording import JOINT_SIGNALS, Recording, Truth

RATE_TOLERANCE = 0.01  # a recording within 1 % of a detector's rate is used as it is
#: Rates a recording may be converted to, Hz: the Franka control loop runs at 1 kHz, the paper records at 200 Hz;
#: no torque-sensing arm logs above 10 kHz, and below 1 Hz no touch is resolved.
RATE_BOUNDS = (1.0, 10_000.0)


def rate_matches(fs: float, expected: float | None) -> bool:
    """Whether a recording at ``fs`` Hz suits a detector that expects ``expected`` Hz (None: any rate)."""
    return expected is None or abs(fs - expected) <= RATE_TOLERANCE * expected


def resample(recording: Recording, rate: float) -> Recording:
    """The recording at ``rate`` Hz (a copy; the same object when it is already within 1 %)."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
            or not RATE_BOUNDS[0] <= rate <= RATE_BOUNDS[1]:
        raise RecordingError(f"recording {recording.name!r}: resampling rate must be {RATE_BOUNDS[0]:g} to "
                             f"{RATE_BOUNDS[1]:g} Hz, got {rate!r}")
    fs = 1.0 / float(np.median(np.diff(recording.t)))
    if rate_matches(fs, rate):
        return recording
    from scipy.signal import resample_poly

    ratio = Fraction(rate / fs).limit_denominator(1000)
    grid = recording.t[0] + np.arange(int(math.floor((recording.t[-1] - recording.t[0]) * fs)) + 1) / fs
    n_out = int(math.floor((grid.size - 1) * ratio)) + 1
    if n_out < 2:
        raise RecordingError(f"recording {recording.name!r}: too short to resample to {rate:g} Hz")
    t_out = recording.t[0] + np.arange(n_out) / rate

    def convert(values: np.ndarray | None) -> np.ndarray | None:
        if values is None:
            return None
        uniform = np.column_stack([np.interp(grid, recording.t, values[:, j]) for j in range(values.shape[1])])
        # pad with the edge values so the filter does not pull the ends towards zero
        pad = 10 * ratio.numerator * ratio.denominator  # pad * ratio = 10 num^2 samples: a whole number
        padded = np.pad(uniform, ((pad, pad), (0, 0)), mode="edge")
        out = resample_poly(padded, ratio.numerator, ratio.denominator, axis=0)
        start = int(round(pad * ratio))
        return out[start:start + n_out]

    nearest = np.clip(np.searchsorted(recording.t, t_out), 1, recording.n_samples - 1)
    nearest -= (t_out - recording.t[nearest - 1]) < (recording.t[nearest] - t_out)

    def pick(values: np.ndarray | None) -> np.ndarray | None:
        return None if values is None else values[nearest]

    truth = None
    if recording.truth is not None:
        truth = Truth(tau_ext=pick(recording.truth.tau_ext), link=pick(recording.truth.link),
                      force=pick(recording.truth.force))
    extra = {**recording.meta.extra, "resampled_from_hz": round(fs, 6)}
    meta = dataclasses.replace(recording.meta, fs=float(rate), extra=extra)
    return Recording(t=t_out, meta=meta, contact=pick(recording.contact), gesture=pick(recording.gesture), truth=truth,
                     **{name: convert(getattr(recording, name)) for name in JOINT_SIGNALS})
