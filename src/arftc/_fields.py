"""Field types shared by the configurable dataclasses (a bottom module: pydantic only).

The domain dataclasses declare their parameters with these annotations; pydantic reads
them to validate configuration files and to write their JSON Schema, so each constraint
is written once, next to the parameter it constrains.
"""

from typing import Annotated, Any, Union

from pydantic import ConfigDict, Discriminator, Field, Tag
from typing_extensions import TypedDict

__all__ = ["CONFIG", "Expr", "Finite", "NonNegative", "PerStep", "Positive", "ThetaInit"]

CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True)
"""``__pydantic_config__`` of every configurable dataclass: unknown keys and inf/nan refused."""

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


def _shape(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "array"
    return "table" if isinstance(v, dict) else "number"


def num_or_list(item: Any) -> Any:
    """One number (used for every entry) or an array of them."""
    return Annotated[
        Union[Annotated[item, Tag("number")], Annotated[tuple[item, ...], Tag("array")]],  # noqa: UP007
        Discriminator(_shape),
    ]


PerStep = num_or_list(Positive)
"""A per-step design constant: one value for every step, or rho values."""

Expr = Annotated[
    Union[Annotated[Finite, Tag("number")], Annotated[str, Tag("string")]],  # noqa: UP007
    Discriminator(lambda v: "string" if isinstance(v, str) else "number"),
]
"""A number or an expression string (parsed by :mod:`arftc.expressions`, never evaluated)."""


class ThetaBlocks(TypedDict, total=False):
    """Initial values of the blocks of theta, each a number or a list."""

    __pydantic_config__ = CONFIG  # type: ignore[misc]
    W: num_or_list(Finite)  # type: ignore[valid-type]
    kappa: num_or_list(Finite)  # type: ignore[valid-type]
    mu: num_or_list(Finite)  # type: ignore[valid-type]
    nu: num_or_list(Finite)  # type: ignore[valid-type]


ThetaInit = Annotated[
    Union[Annotated[tuple[Finite, ...], Tag("array")], Annotated[ThetaBlocks, Tag("table")]],  # noqa: UP007
    Discriminator(_shape),
]
"""``theta_hat0``: the full vector or a table of blocks ``{W, kappa, mu, nu}``."""
