"""Field types and check_fields: each range is declared once, on its field, for Python too."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from arftc._fields import _adapters, check_fields
from arftc._validation import ConfigError
from arftc.blocks import DynamicGain, Nussbaum, SwitchingSigma
from arftc.controllers import CONTROLLER_TYPES, ARFTCParameters
from arftc.controllers.ablations import KnownSign
from arftc.faults import FAULT_TYPES, Healthy
from arftc.faults.intermittent import Intermittent
from arftc.faults.sign_reversal import SignReversal
from arftc.plant import Plant
from arftc.reference import (
    REFERENCE_TYPES,
    ExpressionReference,
    Polynomial,
    SmoothSteps,
    SumOfSinusoids,
)
from arftc.simulate.implementation import Implementation
from arftc.simulate.integrate import SimulationOptions

CHECKED = [
    *(c.__dataclass_fields__["params"].default_factory for c in CONTROLLER_TYPES.values()),
    SwitchingSigma,
    Nussbaum,
    DynamicGain,
    KnownSign,
    Plant,
]
FAULTS = [c for c in FAULT_TYPES.values() if c is not Healthy]
REFERENCES = [c for c in REFERENCE_TYPES.values() if c is not ExpressionReference]  # (a callable)
REQUIRED: dict[type, dict[str, Any]] = {
    c: {"actuator": 0, "onset": 1.0} for c in [*FAULTS, Healthy]
}
REQUIRED[Intermittent] |= {"end": 2.0}
REQUIRED[Plant] = {"n": 2, "rho": 2, "q": 1, "b": [[1.0]]}
REQUIRED[SignReversal] |= {"outside_class": True}
REQUIRED |= {
    SumOfSinusoids: {"amplitudes": (1.0,), "omegas": (1.0,)},
    SmoothSteps: {"times": (1.0,), "heights": (1.0,)},
    Polynomial: {"coefficients": (1.0,)},
}
ALL = [*CHECKED, *FAULTS, Healthy, *REFERENCES, SimulationOptions, Implementation]
CANDIDATES = (-1.0, 0.0, 1.5, math.nan, math.inf, True, "x", [1.0, -1.0])


def _refused_by_annotation() -> list[tuple[type, str, Any]]:
    """Every (class, field, value) the field's annotation refuses (the classes' defaults)."""
    out = []
    for cls in dict.fromkeys(ALL):
        skip = getattr(cls, "unchecked", ())
        for name, adapter in _adapters(cls).items():
            for bad in CANDIDATES:
                if name in skip:
                    continue
                try:
                    adapter.validate_python(bad)
                except ValidationError:
                    out.append((cls, name, bad))
    return out


@pytest.mark.parametrize(
    "cls", dict.fromkeys([*CHECKED, *FAULTS, Healthy]), ids=lambda c: c.__name__
)
def test_what_an_annotation_refuses_the_constructor_refuses(cls):
    for c, name, bad in _refused_by_annotation():
        if c is cls:
            with pytest.raises(ConfigError) as info:
                cls(**{**REQUIRED.get(cls, {}), name: bad})
            assert info.value.field.split("[")[0].endswith(name), (name, bad, info.value.field)


def test_the_cases_above_cover_every_class_and_many_fields():
    found = _refused_by_annotation()  # (a failed lookup would make the test above vacuous)
    assert {c for c, _, _ in found} == set(ALL)
    assert len({(c, n) for c, n, _ in found}) >= 90


@pytest.mark.parametrize("cls", dict.fromkeys(ALL), ids=lambda c: c.__name__)
def test_defaults_pass_and_values_are_normalised(cls):
    obj = cls(**REQUIRED.get(cls, {}))
    before = dataclasses.asdict(obj)
    check_fields(obj, "x", skip=getattr(cls, "unchecked", ()))  # idempotent on valid values
    assert dataclasses.asdict(obj) == before


def test_a_boolean_is_no_number_nor_sign():
    with pytest.raises(ConfigError, match="expected a number, got a boolean"):
        SwitchingSigma(M=True)
    with pytest.raises(ConfigError, match="sign: expected a number, got a boolean"):
        KnownSign(sign=True)
    assert KnownSign(gamma=2).gamma == 2.0  # an integer is a number


def test_lists_rows_and_tables_become_what_a_file_gives():
    prm = ARFTCParameters(
        c=[1, 12], Gamma=np.ones((1, 3)), sigma={"M": 3.0}, theta_hat0={"mu": [1]}
    )
    assert prm.c == (1.0, 12.0) and all(type(v) is float for v in prm.c)
    assert prm.Gamma == (1.0, 1.0, 1.0)  # a 1 x n row (MATLAB, .mat files) is a vector
    assert prm.sigma == SwitchingSigma(M=3.0)
    assert prm.theta_hat0 == {"mu": (1.0,)}
    with pytest.raises(ConfigError) as info:
        ARFTCParameters(Gamma=np.ones((2, 2)))  # a matrix is not
    assert info.value.field.startswith("controller.Gamma")


def test_the_entry_and_the_nested_key_are_named():
    cls = ARFTCParameters
    cases = {
        "controller.c[1]": {"c": [1.0, -2.0]},
        "controller.sigma.M": {"sigma": {"M": -3.0}},
        "controller.theta_hat0.lambda": {"theta_hat0": {"lambda": 1.0}},
        "controller.damping": {"damping": "x"},
    }
    for field, kw in cases.items():
        with pytest.raises(ConfigError) as info:
            cls(**kw)
        assert info.value.field == field
    with pytest.raises(ConfigError) as info:
        cls(sigma={"M": 1.0, "typo": 2})
    assert (info.value.field, info.value.reason) == ("controller.sigma.typo", "unknown key")


def test_a_skipped_field_may_hold_what_no_file_can():
    dg = DynamicGain(gamma=lambda y: y**2)
    assert float(dg.gamma_of(2.0)) == 4.0


def test_bounds_and_values_in_messages_are_printed_as_numbers_read():
    # :g printed an integer of 7 digits or more in exponent form (1e+06), and cut a float to
    # six digits (1234567.5 as 1.23457e+06, which reads as an integer)
    cases = {
        (SimulationOptions, "rk_substeps", 1_000_000): "must be <= 1000, got 1000000",
        (Implementation, "delay", 10_000_000_000): "must be <= 100000, got 10000000000",
        (SimulationOptions, "max_num_steps", -10_000_000): "must be >= 1, got -10000000",
        (SimulationOptions, "dt", -1234567.5): "must be > 0, got -1234567.5",
        (SimulationOptions, "rtol", -1.0): "must be > 0, got -1",  # as before: :g where exact
        (SimulationOptions, "atol", -1e-300): "must be > 0, got -1e-300",
    }
    for (cls, name, value), why in cases.items():
        with pytest.raises(ConfigError) as info:
            cls(**{name: value})
        assert info.value.reason == why
