"""The controller contract: what every controller must satisfy, checked in one call.

:func:`check_controller` is to arftc controllers what Gymnasium's ``check_env`` is
to environments: run it on a new controller (a baseline, an ablation) before
trusting any result obtained with it. It raises ``AssertionError`` naming the
first broken rule.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from .controllers.base import Controller
from .faults import FaultSchedule
from .plant import Plant
from .realtime import StepwiseController
from .reference import Reference
from .simulate.closed_loop import ClosedLoop

__all__ = ["check_controller"]


def _near_initial_states(
    loop: ClosedLoop, x0: np.ndarray, rng: np.random.Generator, n: int
) -> list[np.ndarray]:
    """The initial closed-loop state and small random perturbations of it."""
    X0 = loop.initial_state(x0)
    return [X0] + [X0 + 0.05 * rng.standard_normal(X0.size) for _ in range(n - 1)]


def check_controller(
    make: Any,
    plant: Plant,
    reference: Reference,
    faults: FaultSchedule | None = None,
    *,
    x0: Any = None,
    t: float = 1.0,
    seed: int = 0,
    rtol: float = 1e-6,
) -> None:
    """Check the controller contract for ``make()``, a fresh controller for ``plant``.

    1. **State layout**: named blocks with unique names, sizes that match the symbolic
       state, ``init`` of that size and finite, a derivative of that size, one command
       per actuator, logged blocks that exist.
    2. **Derivative exactness**: the logged ``alpha_i'`` (from the AD partials and the
       true ``y'``) equals a central difference of ``alpha_i`` along the closed-loop
       flow, to ``rtol`` of its scale.
    3. **Determinism**: two controllers built alike have the same right-hand side
       (same serialised structure, same values).
    4. **Configuration**: ``to_config()`` is JSON-serialisable with a ``type``, and equal
       for controllers built alike.
    5. **Sampled use**: :class:`~arftc.realtime.StepwiseController` runs it; its first
       commands equal :meth:`Controller.derivative`'s and stay finite over 20 samples.
    """
    rng = np.random.default_rng(seed)
    ctrl, twin = make(), make()
    assert isinstance(ctrl, Controller), f"{type(ctrl).__name__} is not a Controller"
    x0 = np.zeros(plant.n) if x0 is None else np.asarray(x0, dtype=float)
    yr0 = reference(0.0, ctrl.rho)[:, 0]

    # 1. state layout
    lay = ctrl.layout()
    assert len(set(lay.names)) == len(lay.names), f"duplicate block names {lay.names}"
    e = ctrl.expressions()
    assert e.state_flat.numel() == lay.size, "symbolic state and layout differ in size"
    assert e.derivative.numel() == lay.size, "the derivative has the wrong size"
    assert e.commands.numel() == ctrl.q, "one command per actuator expected"
    s0 = ctrl.init(0.0, float(x0[0]), yr0)
    assert s0.shape == (lay.size,) and np.all(np.isfinite(s0)), "init() is not a finite state"
    for name in ctrl.logged_blocks():
        assert name in lay.names, f"logged block {name!r} is not in the layout"
    ds, v = ctrl.derivative(0.0, float(x0[0]), s0, yr0)
    assert ds.shape == (lay.size,) and v.shape == (ctrl.q,), "derivative() has wrong shapes"
    assert np.all(np.isfinite(ds)) and np.all(np.isfinite(v)), "derivative() is not finite"

    # 2. derivative exactness of the stabilising functions along the flow
    loop = ClosedLoop(plant, ctrl, reference, faults)
    sig_fn, names = loop.outputs
    if "alpha_dot" in names:
        ia, ir = names.index("alpha"), names.index("alpha_dot")
        for X in _near_initial_states(loop, x0, rng, 3):
            P = loop.parameters(t)
            Xdot = np.asarray(loop.rhs(t, X, P)).ravel()
            rate = np.asarray(sig_fn(t, X, P)[ir]).ravel()
            h = 1e-4 / max(1.0, float(np.max(np.abs(Xdot))))

            def alpha_at(k: int, X: Any = X, Xdot: Any = Xdot, P: Any = P, h: float = h) -> Any:
                return np.asarray(sig_fn(t + k * h, X + k * h * Xdot, P)[ia]).ravel()

            stencil = -alpha_at(2) + 8 * alpha_at(1) - 8 * alpha_at(-1) + alpha_at(-2)
            fd = (stencil / (12 * h))[: rate.size]
            scale = max(1.0, float(np.max(np.abs(rate))))
            assert np.max(np.abs(fd - rate)) <= rtol * scale, (
                f"alpha' from the AD partials differs from the flow: {fd} vs {rate}"
            )

    # 3. determinism
    loop2 = ClosedLoop(plant, twin, reference, faults)
    assert loop.structure_key == loop2.structure_key, "two builds differ in structure"
    X = _near_initial_states(loop, x0, rng, 2)[1]
    P = loop.parameters(t)
    np.testing.assert_array_equal(
        np.asarray(loop.rhs(t, X, P)), np.asarray(loop2.rhs(t, X, P)), "builds differ in value"
    )

    # 4. configuration
    cfg = ctrl.to_config()
    assert isinstance(cfg, dict) and "type" in cfg, "to_config() needs a 'type'"
    assert json.dumps(cfg, sort_keys=True) == json.dumps(twin.to_config(), sort_keys=True)

    # 5. sampled use
    step = StepwiseController(make(), reference)
    v0 = step.reset(0.0, float(x0[0]))
    np.testing.assert_allclose(v0, v, rtol=1e-12, atol=1e-12, err_msg="sampled start differs")
    for j in range(1, 21):
        vj = step.step(j * 1e-3, float(x0[0]) + 1e-3 * j)
        assert np.all(np.isfinite(vj)), f"sampled commands not finite at sample {j}"
