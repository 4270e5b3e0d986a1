"""The compiled CSV writer (data/csv_text.py): ``repr``'s digits, pandas' text, values that read back exactly.

pandas' default float parser is not correctly rounded (it misreads about a third of full-precision
doubles by one ulp, its own ``to_csv`` output included); ``float_precision="round_trip"`` and the
pyarrow engine read the shortest digits back exactly, so those are the readers the round trip uses.
"""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from contactbench.data.csv_text import float_text, write_csv

EXTREMES = [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, -5e-324, 2.2250738585072014e-308,
            2.225073858507201e-308, 1.7976931348623157e308, 1e16, 9999999999999998.0, 1e15, 123456789012345680.0,
            1e-4, 1e-5, 0.00012, 1e22, 1e23, 2.0**63, 0.1, 0.3, 1 / 3, 5e-5, 123.0, -1.5e-7, 4.35]
FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
CHECK = settings(max_examples=300, deadline=None, derandomize=True)
#: a file written and read twice per example
FILES = settings(CHECK, max_examples=100)


def bits(values: np.ndarray) -> np.ndarray:
    """IEEE bits, every NaN as one pattern: equal bits are equal values, -0.0 told from 0.0."""
    values = np.asarray(values, np.float64)
    return np.where(np.isnan(values), np.nan, values).view(np.int64)


def test_digits_are_repr_for_edge_and_random_bit_patterns():
    rng = np.random.default_rng(11)
    values = np.concatenate([EXTREMES, rng.integers(0, 2**64, 50_000, dtype=np.uint64).view(np.float64),
                             rng.normal(size=20_000) * 10.0 ** rng.integers(-320, 300, 20_000),
                             np.round(rng.normal(size=20_000), 5)])
    assert float_text(values) == ["" if math.isnan(v) else repr(v) for v in values.tolist()]


@CHECK
@given(st.lists(FLOATS, min_size=1, max_size=50))
def test_digits_are_repr(values):
    assert float_text(np.array(values)) == ["" if math.isnan(v) else repr(v) for v in values]


@FILES
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 40), st.integers(1, 4)), elements=FLOATS),
       st.integers(1, 17))
def test_csv_reads_back_to_the_very_arrays(tmp_path_factory, values, rows):
    path = tmp_path_factory.mktemp("csv") / "table.csv"
    names = [f"x{k}" for k in range(values.shape[1])]
    flags = values[:, 0] > 0
    counts = np.arange(len(values), dtype=np.int64) * -(2**40)
    assert write_csv([*names, "flag", "count"], [*values.T, flags, counts], path, rows=rows)
    for back in (pd.read_csv(path, float_precision="round_trip"), pd.read_csv(path, engine="pyarrow")):
        for name, column in zip(names, values.T):
            assert back[name].dtype == np.float64
            assert np.array_equal(bits(back[name].to_numpy()), bits(column)), name
        assert back["flag"].dtype == np.bool_ and np.array_equal(back["flag"].to_numpy(), flags)
        assert np.array_equal(back["count"].to_numpy(), counts)


def frames():
    rng = np.random.default_rng(4)
    n = 1_000
    yield pd.DataFrame({"": np.resize(EXTREMES, n)})  # one column: NaN and the empty name are written ""
    yield pd.DataFrame({
        "t": np.arange(n) * 0.005, "x": rng.normal(size=n), "gap": np.where(rng.random(n) < 0.2, np.nan, 1.5),
        "extremes": np.resize(EXTREMES, n), "contact": rng.random(n) < 0.3,
        "gesture": rng.integers(0, 5, n).astype(np.int8), "stamp": rng.integers(-2**63, 2**63 - 1, n),
        "code": rng.integers(0, 2**62, n, dtype=np.uint64), "zero rows": np.zeros(n)})
    yield pd.DataFrame({"a": np.zeros(0), "b": np.zeros(0, np.int64)})


@pytest.mark.parametrize("frame", list(frames()))
def test_text_is_pandas_byte_for_byte(tmp_path, frame):
    assert write_csv(list(frame.columns), [frame[c].to_numpy() for c in frame.columns], tmp_path / "ours.csv",
                     rows=333)
    frame.to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


@pytest.mark.parametrize("names, arrays", [
    (["a", "b"], [np.zeros(3), np.zeros(3, np.float32)]),  # float32: pandas writes float32 digits
    (["a", "b"], [np.zeros(3), np.array(["x", "y", "z"], object)]),
    (["a,b"], [np.zeros(3)]),
    (['say "a"'], [np.zeros(3)]),
    (["a", "b"], [np.zeros(3), np.zeros(2)]),
    (["a"], [np.array([2**63], np.uint64)]),
    (["a"], [np.zeros((3, 2))]),
])
def test_columns_it_does_not_cover_are_refused_before_writing(tmp_path, names, arrays):
    assert not write_csv(names, arrays, tmp_path / "t.csv")
    assert not (tmp_path / "t.csv").exists()
