"""Every gallery scenario runs to completion, bounded, within the tracking bound it documents."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arftc.scenarios.gallery import GALLERY


@pytest.mark.parametrize(
    "sid",
    # the negative-gain twin runs ~40 s (the Nussbaum gain's sign sweep), 20 s compiled: slow
    [pytest.param(s, marks=pytest.mark.slow) if "negative" in s else s for s in GALLERY],
)
def test_gallery_scenario_meets_its_bound(sid):
    sc = GALLERY[sid]()
    assert sc.id == sid
    if "negative" in sid:  # compiled (test_jit checks that path agrees): the same max |z1|
        sc = replace(sc, options=replace(sc.options, jit=True))
    r = sc.run()
    assert r.ok, r.failure
    assert r.t[-1] == pytest.approx(sc.options.t_final)
    for name, v in r.signals.items():
        assert np.all(np.isfinite(v)), name
    bound = sc.extra["bound"]
    late = r.t >= bound["t_from"]
    assert np.max(np.abs(r.z1[late])) <= bound["max_abs_z1"]
    assert np.min(r["l"]) >= 1.0 - 1e-9
    assert set(np.unique(r["fault_mode"][-1])) >= {1.0, 2.0}  # both failures happened
