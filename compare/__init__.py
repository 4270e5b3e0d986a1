"""The comparison harness: detector registry, metrics, evaluation, protocols, runs, reports and the CLI."""

from contactbench.data._lazy import lazy_exports

_NAMES = {
    "contact_metrics": "metrics", "gesture_metrics": "metrics", "pool": "metrics", "macro_average": "metrics",
    "evaluate": "evaluate", "leave_one_out": "evaluate", "summarise": "evaluate", "score_recording": "evaluate",
    "make": "registry", "names": "registry",
    "load_protocol": "protocols", "Protocol": "protocols",
    "RunConfig": "harness", "run": "harness", "load_results": "harness", "load_run": "harness",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
