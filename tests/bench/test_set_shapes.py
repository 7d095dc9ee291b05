"""Box against KL ball (``marl_spec.bench.set_shapes``): both maxima are what their sets allow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_spec.bench.set_shapes import CASES, box_gap, kl_gap, table


@pytest.mark.parametrize("freq", CASES)
@pytest.mark.parametrize("n", [100, 5000])
def test_the_box_is_tighter_than_the_kl_ball_where_a_rare_cell_pays(freq: tuple[float, ...], n: int) -> None:
    v = np.zeros(len(freq))
    v[-1] = 1.0
    box, ball = box_gap(freq, n, v, 1e-4), kl_gap(freq, n, v, 1e-4)
    assert 0.0 < box < ball < 1.0


def test_the_kl_maximum_lies_on_the_ball_and_beats_a_nearby_point_of_it() -> None:
    p, n, delta = np.array([0.9, 0.07, 0.03]), 1000, 1e-4
    v = np.array([0.0, 0.3, 1.0])
    gap = kl_gap(p, n, v, delta)
    eps = (math.log(1 / delta) + 2 * math.log(math.e * (1 + n / 2))) / n
    # a point of the ball moving mass from the first cell to the last: no better than the maximum
    for t in np.linspace(0.0, 0.2, 401):
        q = p + np.array([-t, 0.0, t])
        if q.min() > 0 and float(np.sum(p * np.log(p / q))) <= eps:
            assert q @ v - p @ v <= gap + 1e-9
    assert "| 0.95, 0.05 | 100 |" in table()
