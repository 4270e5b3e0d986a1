"""Fit a detector on training recordings, score it on test recordings.

The detector is cloned for every fit, so one configured detector can be scored
under several splits without state leaking between them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from contactbench.compare.localisation import localisation_errors, nameable_bodies
from contactbench.compare.metrics import (
    DEFAULT_ALLOWABLE_DELAY,
    contact_metrics,
    gesture_metrics,
    isolation_metrics,
    macro_average,
    pool,
)
from contactbench.compare.results import RecordingScore
from contactbench.data.detector import Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.recording import Recording, touched_bodies


def conform_rate(detector: Detector, recordings: Sequence[Recording], *, resample: bool = False) -> list[Recording]:
    """The recordings at the rate the detector expects (its ``sample_rate`` tag).

    A recording more than 1 % off is converted when ``resample`` is true, and refused
    otherwise, with an error that names it and says how to convert.
    """
    from contactbench.data.resample import rate_matches
    from contactbench.data.resample import resample as convert

    expected = detector.get_tag("sample_rate")
    out = []
    for recording in recordings:
        if rate_matches(recording.fs, expected):
            out.append(recording)
        elif resample:
            out.append(convert(recording, expected))
        else:
            raise DetectorError(
                f"recording {recording.name!r} ({recording.meta.source or 'no source'}) is at {recording.fs:.1f} Hz, "
                f"{type(detector).__name__} expects {expected:g} Hz: "
                f"add --resample (or import with --rate {expected:g})"
            )
    return out


def _names(recordings: Sequence[Recording], limit: int = 5) -> str:
    names = [r.name for r in recordings]
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit else "")


def check_recordings(
    detector: Detector, sides: Mapping[str, tuple[Sequence[Recording], bool]], *, resample: bool = False,
) -> None:
    """Refuse recordings a detector cannot use, in one error that names every problem at once.

    Parameters
    ----------
    sides : mapping
        Option name (``"--train"``, ``"--data"``) -> (its recordings, whether they must carry contact labels).
    resample : bool
        Recordings at another rate than the detector's ``sample_rate`` tag will be converted (no problem then).

    Raises
    ------
    DetectorError
        Listing, per option, the recordings more than 1 % off the detector's rate and those without labels.
    """
    from contactbench.data.resample import rate_matches

    expected = detector.get_tag("sample_rate")
    problems = []
    for option, (recordings, labels) in sides.items():
        if not resample:
            by_rate: dict[float, list[Recording]] = {}
            for recording in recordings:
                if not rate_matches(recording.fs, expected):
                    by_rate.setdefault(round(recording.fs, 1), []).append(recording)
            for rate, off in by_rate.items():
                problems.append(f"{option}: {_names(off)} at {rate:.1f} Hz, {type(detector).__name__} expects "
                                f"{expected:g} Hz (add --resample, or import with --rate {expected:g})")
        unlabelled = [r for r in recordings if r.contact is None]
        if labels and unlabelled:
            problems.append(f"{option}: {_names(unlabelled)} without labels (label them with `compare label`)")
    if problems:
        raise DetectorError("; ".join(problems))


def score_recording(
    recording: Recording, decisions: Decisions, *, allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
    trained_on: Sequence[str] = (), nameable: Sequence[int] | None = None,
) -> RecordingScore:
    """Contact (and, where both sides have gestures, gesture) counts of one recording.

    ``nameable``: the bodies the detector can name (`compare.localisation.nameable_bodies`; None:
    every body); touches on others are counted apart in the isolation counts.
    """
    if recording.contact is None:
        raise DetectorError(f"recording {recording.name!r}: has no contact labels to score against")
    contact = contact_metrics(recording.contact, decisions.contact, recording.t, allowable_delay=allowable_delay)
    gesture = None
    if recording.gesture is not None and (decisions.gesture >= 0).any():
        gesture = gesture_metrics(
            recording.contact, recording.gesture, decisions.contact, decisions.gesture, recording.t,
            allowable_delay=allowable_delay,
        )
    isolation = None
    # a detector with a link head (nameable set) is scored on every recording, those where it names nothing too
    links = touched_bodies(recording) if decisions.isolates or nameable is not None else None
    if links is not None:
        isolation = isolation_metrics(recording.contact, links[0], decisions.contact, decisions.link, hand=links[1],
                                      nameable=nameable)
    localisation = None
    if recording.truth is not None and "contact_point" in decisions.diagnostics:
        localisation = localisation_errors(recording, decisions)
    return RecordingScore(recording.name, recording.meta.pose, contact, gesture, tuple(trained_on), isolation,
                          localisation)


def evaluate(
    detector: Detector, test: Sequence[Recording], *, train: Sequence[Recording] = (),
    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> list[RecordingScore]:
    """Fit a clone of ``detector`` on ``train`` (if any), then score every test recording."""
    unlabelled = [r.name for r in test if r.contact is None]
    if unlabelled:
        raise DetectorError(f"recordings without labels cannot be scored: {', '.join(unlabelled[:10])} "
                            "(label them with `compare label`, or run `compare detect` on them)")
    model = detector.clone()
    if train:
        overlap = {r.name for r in train} & {r.name for r in test}
        if overlap:
            raise DetectorError(f"recordings {', '.join(sorted(overlap))} are in both the training and the test set")
        model.fit(train)
    elif not model.is_fitted:
        raise DetectorError(f"{type(model).__name__} needs training recordings (--train) before scoring")
    names = tuple(r.name for r in train)
    return [
        score_recording(r, model.process(r), allowable_delay=allowable_delay, trained_on=names,
                        nameable=nameable_bodies(model)) for r in test
    ]


def leave_one_out(
    detector: Detector, recordings: Sequence[Recording], *, allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> list[RecordingScore]:
    """Score each recording by a clone fitted on all the others."""
    if len(recordings) < 2:
        raise DetectorError("leave-one-out needs at least two recordings")
    results = []
    for k, held_out in enumerate(recordings):
        others = [r for j, r in enumerate(recordings) if j != k]
        results.extend(evaluate(detector, [held_out], train=others, allowable_delay=allowable_delay))
    return results


def summarise(results: Sequence[RecordingScore]) -> dict[str, Any]:
    """Macro average over recordings (the paper's) and pooled counts, for contact and gesture."""
    contact = [r.contact for r in results]
    out: dict[str, Any] = {
        "contact": {"macro": macro_average(contact), "pooled": pool(contact).summary()},
        "allowable_delay_s": contact[0].allowable_delay,
        "recordings": len(results),
    }
    gestures = [r.gesture for r in results if r.gesture is not None]
    if gestures:
        out["gesture"] = {"macro": macro_average(gestures), "pooled": pool(gestures).summary()}
    isolations = [r.isolation for r in results if r.isolation is not None]
    if isolations:
        pooled = pool(isolations)
        out["isolation"] = {"pooled": pooled.summary(), "confusion": pooled.confusion.tolist()}
    localised = [r.localisation for r in results if r.localisation is not None]
    if localised:
        out["localisation"] = sum(localised[1:], localised[0]).summary()
    return out
