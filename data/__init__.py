"""Recordings, the Detector contract, MCAP and importers, datasets, the robot table and model, the simulator.

Public names (imported on first use)::

    from contactbench.data import Recording, RecordingMeta, Dataset, load_recordings
    from contactbench.data import read_paper_csv, read_gaz_log, read_mcap, write_mcap
    from contactbench.data import ROBOTS, robot_spec, RobotModel, Detector, Decisions
"""

from contactbench.data._lazy import lazy_exports

_NAMES = {
    "Recording": "recording", "RecordingMeta": "recording", "Sample": "recording", "Truth": "recording",
    "GESTURES": "recording", "GESTURE_IDS": "recording",
    "Dataset": "dataset", "DatasetEntry": "dataset", "load_recordings": "dataset", "import_sources": "dataset",
    "read_paper_csv": "importers", "read_gaz_log": "importers",
    "read_mcap": "mcap_io", "write_mcap": "mcap_io",
    "ROBOTS": "robots", "RobotSpec": "robots", "robot_spec": "robots",
    "RobotModel": "robot", "GazFriction": "robot",
    "Detector": "detector", "Decision": "detector", "Decisions": "detector",
    "Params": "params", "clone": "params",
    "ContactbenchError": "errors",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
