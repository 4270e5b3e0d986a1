"""A human-readable description of one recording file (``compare inspect``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contactbench.data.errors import FormatError, printable
from contactbench.data.recording import GESTURES, Recording


def _topic_counts(path: Path) -> dict[str, int]:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        return {}
    counts = summary.statistics.channel_message_counts
    return {channel.topic: counts.get(cid, 0) for cid, channel in sorted(summary.channels.items())}


def load_any(path: Path) -> list[Recording]:
    """The recordings of one source: an MCAP recording, a paper CSV, a Gaz log folder or a bag."""
    from contactbench.data.bags import is_bag
    from contactbench.data.importers import find_sources, is_gaz_folder

    if path.is_dir() and not is_gaz_folder(path) and not is_bag(path):
        raise FormatError(f"{path}: a folder of several recordings; inspect one file")
    [(source, reader)] = find_sources([path])
    return reader(source)


def describe(path: str | Path) -> str:
    """Duration, rate, gaps, joints, signals, topics, label counts and contact events of each recording of a file."""
    path = Path(path)
    text = "\n".join(_describe_one(path, recording) for recording in load_any(path))
    return "\n".join(printable(line) for line in text.splitlines())  # names from files: escapes escaped


def _describe_one(path: Path, recording: Recording) -> str:
    from contactbench.data.bags import gap_count

    dt = np.diff(recording.t)
    extra = recording.meta.extra
    names = extra.get("joint_names")
    lines = [
        f"{path}",
        f"  recording   {recording.name}  (robot {recording.meta.robot}, pose {recording.meta.pose}, "
        f"trial {recording.meta.trial}, source {recording.meta.source or '-'})",
        f"  duration    {recording.duration:.3f} s, {recording.n_samples} samples",
        f"  rate        {recording.fs:.1f} Hz nominal; dt median {np.median(dt) * 1e3:.3f} ms, "
        f"max {dt.max() * 1e3:.3f} ms",
        f"  gaps        {gap_count(recording)} steps over 1.5 periods"
        + (f", {extra['missing_samples']} samples missing" if "missing_samples" in extra else "")
        + (
            f", {extra['incomplete_samples_dropped']} incomplete samples dropped"
            if extra.get("incomplete_samples_dropped")
            else ""
        ),
        f"  joints      {recording.n_joints}" + (f" ({', '.join(names)})" if names else ""),
        "  signals     "
        + ", ".join(
            name
            for name in ("q", "dq", "q_d", "dq_d", "tau_J", "tau_J_d", "tau_ext")
            if getattr(recording, name) is not None
        )
        + (", truth" if recording.truth is not None else ""),
    ]
    if "start_time_ns" in extra and extra["start_time_ns"]:
        lines.append(f"  starts at   {extra['start_time_ns'] / 1e9:.6f} s (epoch stamp of the first sample)")
    if "bag_layout" in extra:
        lines.append(f"  bag layout  {extra['bag_layout']}, namespace {extra.get('namespace', '/')}")
    if path.suffix == ".mcap" and path.is_file():
        lines.append("  topics")
        lines.extend(f"    {topic}  {count} messages" for topic, count in _topic_counts(path).items())
    summary = recording.label_summary()
    if not summary["labelled"]:
        lines.append("  labels      none")
    else:
        events = recording.contact_events()
        lengths = [recording.t[min(e, recording.n_samples - 1)] - recording.t[s] for s, e in events]
        lines.append(
            f"  labels      contact {summary['contact_samples']} samples ({100 * summary['contact_fraction']:.1f} %), "
            f"no contact {recording.n_samples - summary['contact_samples']}"
        )
        lines.append(
            f"  contact events  {len(events)}"
            + (
                f", length median {np.median(lengths):.3f} s (min {min(lengths):.3f}, max {max(lengths):.3f})"
                if events
                else ""
            )
        )
        if recording.gesture is not None:
            per_sample = np.bincount(recording.gesture.astype(int), minlength=len(GESTURES))
            lines.append("  gestures    " + ", ".join(
                f"{GESTURES[g]} {per_sample[g]} samples / {summary['gesture_events'].get(GESTURES[g], 0)} events"
                for g in GESTURES if per_sample[g] or g == 0
            ))
    return "\n".join(lines)
