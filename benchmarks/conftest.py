"""The benchmarks share the test suite's fixtures (real recordings, small simulated data)."""

import importlib.util
import sys
from pathlib import Path

_TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(_TESTS))
_spec = importlib.util.spec_from_file_location("_test_fixtures", _TESTS / "conftest.py")
_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fixtures)

private_cache = _fixtures.private_cache
real_trials = _fixtures.real_trials
free_motion = _fixtures.free_motion
gesture_contract_data = _fixtures.gesture_contract_data
