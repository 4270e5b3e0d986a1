"""Decisions out: every detector's decisions over a recording, as files the lab's tools open.

Per recording ``<out>/<name>.mcap`` holds the recording's own topics plus one topic
per detector, ``/contactbench/detections/<detector>`` (contact, gesture, score and
the per-joint residual at every sample), with the source's absolute stamps, so
Foxglove plots them over the signals (`foxglove_layout`). ``<name>.parquet`` and
``<name>.csv`` hold the same as a table: the recording's columns
(`Recording.to_pandas`) and ``<detector>.contact``, ``.gesture``, ``.score`` per detector.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from contactbench.compare.evaluate import conform_rate
from contactbench.data.detector import Detector
from contactbench.data.errors import ContactbenchError, OutputExistsError
from contactbench.data.recording import Recording, safe_name
from contactbench.data.robots import DEFAULT_ROBOT, robot_spec

SIGNAL_TOPICS = {
    "tau_J (Nm)": ("/franka_robot_state_broadcaster/measured_joint_states", "effort"),
    "tau_ext, robot's estimate (Nm)": ("/franka_robot_state_broadcaster/external_joint_torques", "effort"),
    "q (rad)": ("/franka_robot_state_broadcaster/measured_joint_states", "position"),
}

#: Rows per Parquet row group: pyarrow's default, so that the file is the one ``DataFrame.to_parquet`` writes
PARQUET_GROUP = 1024 * 1024


def write_detections(
    detectors: dict[str, Detector], recordings: list[Recording], out: str | os.PathLike, *, tables: bool = True,
    force: bool = False, resample: bool = False, progress: Callable[[Iterable], Iterable] | None = None,
) -> list[Path]:
    """Run every fitted detector on every recording and write the files; returns the paths written."""
    from contactbench.data.mcap_io import write_mcap

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ContactbenchError(f"--out {out}: exists and is not a folder")
    rates = {d.get_tag("sample_rate") for d in detectors.values()} - {None}
    if len(rates) > 1:
        raise ContactbenchError(f"the detectors expect different rates ({', '.join(f'{r:g} Hz' for r in rates)}); "
                                "run them in separate calls")
    suffixes = (".mcap", ".parquet", ".csv") if tables else (".mcap",)
    # a recording's name comes from its file: it names an output only as one safe path component
    stems = [safe_name(r.name) for r in recordings]
    twice = sorted({stem for stem in stems if stems.count(stem) > 1})
    if twice:
        raise ContactbenchError(f"two recordings would write {out / twice[0]}.* (recordings of the same name in "
                                "different folders); detect them in separate calls with different --out folders")
    targets = [out / f"{stem}{s}" for stem in stems for s in suffixes]
    clash = [p for p in targets if p.exists()]
    if clash and not force:
        raise OutputExistsError(f"{clash[0]}: already exists (use --force to overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for recording in progress(recordings) if progress else recordings:
        for detector in detectors.values():
            [recording] = conform_rate(detector, [recording], resample=resample)
        decisions = {name: detector.process(recording) for name, detector in detectors.items()}
        stem = safe_name(recording.name)
        written.append(write_mcap(recording, out / f"{stem}.mcap", force=True, detections=decisions))
        if tables:
            columns = recording.table_columns()
            for name, result in decisions.items():
                columns.update({f"{name}.{c}": values for c, values in result.table_columns().items()})
            written += [_atomic_table(columns, out / f"{stem}.parquet"), _atomic_table(columns, out / f"{stem}.csv")]
    return written


def _atomic_table(columns: dict[str, np.ndarray], path: Path) -> Path:
    """``pandas.DataFrame(columns)``'s ``to_parquet`` or ``to_csv`` (``index=False``) file, without the DataFrame:
    the Parquet from Arrow arrays with the schema pandas gives, the CSV by `contactbench.data.csv_text`."""
    from contactbench.data.atomic import atomic_output
    from contactbench.data.csv_text import write_csv

    with atomic_output(path, force=True) as tmp:
        if path.suffix == ".parquet":
            import pandas as pd
            import pyarrow as pa
            import pyarrow.parquet as pq

            schema = pa.Schema.from_pandas(pd.DataFrame({k: v[:1] for k, v in columns.items()}), preserve_index=False)
            rows = len(next(iter(columns.values())))
            with pq.ParquetWriter(tmp, schema) as writer:  # one row group at a time: Arrow copies one group
                for lo in range(0, rows, PARQUET_GROUP):
                    writer.write_table(pa.Table.from_arrays([pa.array(v[lo : lo + PARQUET_GROUP])
                                                             for v in columns.values()], schema=schema))
        elif not write_csv(list(columns), list(columns.values()), tmp):
            import pandas as pd

            pd.DataFrame(columns).to_csv(tmp, index=False)
    return path


def foxglove_layout(detectors: Iterable[str] | None = None, robot: str = DEFAULT_ROBOT) -> str:
    """A Foxglove layout (JSON text): tau_J, tau_ext, residuals and decisions against the labels, one plot each.

    Parameters
    ----------
    detectors : iterable of str, optional
        Registry names whose decisions it plots (default: every registered detector).
    robot : str
        Robot-table name (`contactbench.data.robots`): one series per joint of it.
    """
    from contactbench.compare import registry

    n_joints = robot_spec(robot).n_joints
    names = list(detectors) if detectors is not None else registry.names()
    plots = {}
    for k, (title, (topic, field)) in enumerate(SIGNAL_TOPICS.items(), start=1):
        plots[f"Plot!signals{k}"] = _plot(title, [(f"{topic}.{field}[{j}]", f"joint {j + 1}") for j in range(n_joints)])
    plots["Plot!residual"] = _plot("observer residuals (Nm, bias-free)", [
        (f"/contactbench/detections/{name}.channels[{j}]", f"{name} {j + 1}")
        for name in names[:3] for j in range(n_joints)])
    plots["Plot!decisions"] = _plot("labels and decisions (contact 0/1)", [
        ("/contactbench/labels.contact", "label: contact"), ("/contactbench/labels.gesture", "label: gesture"),
        *((f"/contactbench/detections/{name}.contact", name) for name in names)])
    plots["Plot!gestures"] = _plot(
        "gestures (0 NC, 1 ST, 2 P, 3 G, 4 DT)",
        [
            ("/contactbench/labels.gesture", "label"),
            *((f"/contactbench/detections/{name}.gesture", name) for name in names),
        ],
    )
    isolating = [name for name in names if registry.entry(name).load().get_tag("isolates")]
    if isolating:
        plots["Plot!links"] = _plot("touched body (truth; named by isolating detectors; -1 none)", [
            ("/contactbench/sim_truth.link", "truth (simulated)"),
            *((f"/contactbench/detections/{name}.link", name) for name in isolating)])
    order = list(plots)
    layout: dict | str = order[-1]
    for key in reversed(order[:-1]):
        layout = {
            "direction": "column",
            "first": key,
            "second": layout,
            "splitPercentage": 100 / (len(order) - order.index(key)),
        }
    return json.dumps({"configById": plots, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
                       "layout": layout}, indent=2) + "\n"


def _plot(title: str, series: list[tuple[str, str]]) -> dict:
    return {
        "title": title, "isSynced": True, "showLegend": True, "legendDisplay": "floating", "showXAxisLabels": True,
        "showYAxisLabels": True, "xAxisVal": "timestamp",
        "paths": [{"value": path, "label": label, "enabled": True, "timestampMethod": "headerStamp"}
                  for path, label in series],
    }
