"""``unique_rows`` gives ``np.unique(axis=0, return_inverse=True)``'s answer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from marl_spec.arrays import unique_rows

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
