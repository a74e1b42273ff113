"""Tests of arftc.campaign.binned: success against each drawn parameter, hand-computed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arftc.campaign.binned import bin_edges, binned_success, curves_markdown, success_curves
from arftc.campaign.draws import Distribution, Draw

Z2 = 1.959964**2


def test_counts_and_wilson_intervals_by_hand():
    """[0, 2): 0.5, 1.5 -> 1 of 2; [2, 4]: 2, 2.5, 3, 4 -> 3 of 4 (4 is in the closed last bin);
    -1, 5 and NaN are outside. Wilson 95 %: 1/2 -> [0.0945, 0.9055], 3/4 -> [0.3006, 0.9544]."""
    x = [0.5, 1.5, 2.0, 2.5, 3.0, 4.0, -1.0, 5.0, math.nan]
    ok = [True, False, True, True, False, True, True, True, True]
    a, b = binned_success(x, ok, [0.0, 2.0, 4.0])
    assert (a.low, a.high, a.n, a.successes) == (0.0, 2.0, 2, 1)
    assert (b.low, b.high, b.n, b.successes) == (2.0, 4.0, 4, 3)
    assert a.rate == 0.5 and b.rate == 0.75
    np.testing.assert_allclose(a.interval, (0.09453, 0.90547), atol=1e-5)
    np.testing.assert_allclose(b.interval, (0.30064, 0.95441), atol=1e-5)
    assert a.centre == 1.0


def test_empty_and_unanimous_bins():
    """0 of 5: [0, z^2 / (5 + z^2)]; 5 of 5: [5 / (5 + z^2), 1]; an empty bin: NaN."""
    none, empty, every = binned_success(
        [0.1] * 5 + [2.5] * 5, [False] * 5 + [True] * 5, [0.0, 1.0, 2.0, 3.0]
    )
    assert (none.n, none.successes, empty.n, every.n, every.successes) == (5, 0, 0, 5, 5)
    np.testing.assert_allclose(none.interval, (0.0, Z2 / (5 + Z2)), rtol=1e-12)
    np.testing.assert_allclose(every.interval, (5 / (5 + Z2), 1.0), rtol=1e-12)
    assert math.isnan(empty.rate) and all(math.isnan(v) for v in empty.interval)


def test_log_edges_and_geometric_centres():
    e = bin_edges(np.array([0.5]), 2, low=0.1, high=10.0, log=True)
    np.testing.assert_allclose(e, [0.1, 1.0, 10.0])
    lo, hi = binned_success([0.2, 0.9, 1.0, 9.0], [True, True, False, False], e, log=True)
    assert (lo.n, lo.successes, hi.n, hi.successes) == (2, 2, 2, 0)
    assert lo.centre == pytest.approx(math.sqrt(0.1))
    np.testing.assert_allclose(bin_edges(np.array([3.0, 1.0, 2.0]), 2), [1.0, 2.0, 3.0])


def test_curves_share_edges_across_variants_and_follow_the_draws():
    draws = (
        Draw("parameters.a", dist=Distribution("loguniform", low=0.1, high=10.0)),
        Draw("plant.b[0][1]", dist=Distribution("choice", values=(0.2, 0.4))),
    )
    rows = {
        "A": [
            {"params": {"parameters.a": 0.5, "plant.b[0][1]": 0.2}, "success": True},
            {"params": {"parameters.a": 5.0, "plant.b[0][1]": 0.4}, "success": False},
            {"params": {"parameters.a": 0.2, "plant.b[0][1]": 0.4}, "success": True},
        ],
        "B": [
            {"params": {"parameters.a": 0.5, "plant.b[0][1]": 0.2}, "success": False},
            {"params": {"parameters.a": 5.0, "plant.b[0][1]": 0.4}, "success": True},
            {"params": {"parameters.a": 0.2, "plant.b[0][1]": 0.4}, "success": True},
        ],
    }
    a, b = success_curves(rows, ["parameters.a", "plant.b[0][1]"], draws, bins=2)
    assert a.log and not a.categorical and a.edges == pytest.approx((0.1, 1.0, 10.0))
    assert [(x.n, x.successes) for x in a.variants["A"]] == [(2, 2), (1, 0)]
    assert [(x.n, x.successes) for x in a.variants["B"]] == [(2, 1), (1, 1)]
    assert b.categorical and b.edges == (0.2, 0.4)  # two values: one bin each
    assert [(x.n, x.successes) for x in b.variants["A"]] == [(1, 1), (2, 1)]
    md = "\n".join(curves_markdown([a, b]))
    assert "| [0.1, 1) | 2/2, 100% [34, 100] | 1/2, 50% [9, 91] |" in md
    assert "| [1, 10] | 0/1, 0% [0, 79] | 1/1, 100% [21, 100] |" in md  # the last bin closed
    assert "### `parameters.a` (2 log-spaced bins on [0.1, 10])" in md
    assert "| 0.4 | 1/2, 50% [9, 91] | 2/2, 100% [34, 100] |" in md
