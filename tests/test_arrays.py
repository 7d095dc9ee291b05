"""``unique_rows`` gives ``np.unique(axis=0, return_inverse=True)``'s answer, ``unique_bounded``
``np.unique(return_inverse=True)``'s."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from marl_spec.arrays import unique_bounded, unique_rows

_dtypes = st.sampled_from([np.bool_, np.int64, np.float64])


@settings(max_examples=200, deadline=None)
@given(data=st.data(), dtype=_dtypes, rows=st.integers(0, 12), cols=st.integers(1, 4))
def test_unique_rows_matches_numpy(data: st.DataObject, dtype: type, rows: int, cols: int) -> None:
    elements = (
        st.integers(-2, 2)
        if dtype is np.int64
        else (st.sampled_from([-1.5, 0.0, 2.25]) if dtype is np.float64 else st.booleans())
    )
    a = data.draw(hnp.arrays(dtype, (rows, cols), elements=elements))
    uniq, inverse = unique_rows(a)
    want_uniq, want_inverse = np.unique(a, axis=0, return_inverse=True)
    np.testing.assert_array_equal(uniq, want_uniq)
    np.testing.assert_array_equal(inverse, np.asarray(want_inverse).reshape(-1))
    np.testing.assert_array_equal(uniq[inverse], a)


def test_unique_rows_rejects_other_ranks() -> None:
    with pytest.raises(ValueError, match="2-D"):
        unique_rows(np.zeros(3))


@settings(max_examples=200, deadline=None)
@given(keys=st.lists(st.integers(0, 40), max_size=30), spare=st.sampled_from([0, 1, 5000]))
def test_unique_bounded_matches_numpy(keys: list[int], spare: int) -> None:
    a = np.array(keys, dtype=np.int64)
    bound = (int(a.max()) + 1 if len(a) else 1) + spare  # the table, and np.unique past 4 · len + 1024
    uniq, inverse = unique_bounded(a, bound)
    want_uniq, want_inverse = np.unique(a, return_inverse=True)
    np.testing.assert_array_equal(uniq, want_uniq)
    np.testing.assert_array_equal(inverse, want_inverse)
    assert uniq.dtype == np.int64 and inverse.dtype == np.int64 and inverse.shape == a.shape

