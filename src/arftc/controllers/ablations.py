"""Ablations of the ARFTC scheme: named mechanisms that a variant removes.

An ablation variant is an :class:`~arftc.controllers.ARFTC` whose parameters list the
mechanisms it removes, ``ARFTCParameters(ablate=("switching_sigma",))`` (in files and
``--set``: ``controller.ablate = ["switching_sigma"]``). Any combination is allowed; every
other constant and term is kept. The state layout is kept too: a removed adaptation law
leaves its block in the state with derivative zero (frozen at its initial value), so every
variant logs the same blocks and signals, and a result of one variant reads like any other.
The known-sign variant (``"nussbaum"``) adds one block, ``rho_hat``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

from .._fields import CONFIG, Finite, NonNegative, Sign, check_fields, config_of
from .._validation import ConfigError

__all__ = ["ABLATIONS", "Ablation", "KnownSign", "check_ablate"]

#: The mechanisms of the scheme that a variant may remove, with what removing each does.
ABLATIONS: dict[str, str] = {
    "rbf_learning": "RBF weights W frozen at their initial value (W' = 0)",
    "robust_term": "no psihat tanh robust terms; psihat frozen (psihat' = 0)",
    "switching_sigma": "plain integral adaptation of thetahat (no switching-sigma leakage)",
    "dynamic_gain": "constant observer gain l = l(0) (l' = 0)",
    "nussbaum": "known-sign estimate rhohat of 1/kappa_m instead of N(k); k frozen",
    "failure_compensation": "kappa, mu, nu frozen at their initial values",
}

if TYPE_CHECKING:  # a Literal built from the registry is a run-time type only
    Ablation: TypeAlias = str
else:
    Ablation = Literal[tuple(ABLATIONS)]
"""One name of :data:`ABLATIONS` (the type of an ``ablate`` entry in files)."""


def check_ablate(value: object, path: str = "controller.ablate") -> tuple[str, ...]:
    """The validated ablation names in the registry's order (duplicates and unknowns refused)."""
    if isinstance(value, str) or not isinstance(value, (tuple, list)):
        raise ConfigError(path, f"must be a list of names from {list(ABLATIONS)}")
    for i, name in enumerate(value):
        if name not in ABLATIONS:
            raise ConfigError(
                f"{path}[{i}]", f"unknown mechanism {name!r}; known: {list(ABLATIONS)}"
            )
        if name in value[:i]:
            raise ConfigError(f"{path}[{i}]", f"{name!r} is listed twice")
    return tuple(n for n in ABLATIONS if n in value)


@dataclass(frozen=True)
class KnownSign:
    """The step-1 gain of the ``"nussbaum"`` ablation: an estimate of ``1/kappa_m``.

    ``alpha_1 = -rhohat taubar_1`` and ``rhohat' = gamma sgn(kappa_m) z_1 taubar_1`` replace
    ``alpha_1 = N(k) taubar_1`` and ``k' = z_1 taubar_1``: the term
    ``kappa_m rhotilde z_1 taubar_1`` of ``V'`` is cancelled by ``|kappa_m| rhotilde^2 / (2 gamma)``,
    exactly as ``kappa_m N(k) k' + k'`` is handled by Lemma 4 when the sign is unknown. The
    rest of ARFTC's design is unchanged. This variant is told the true sign.

    Parameters
    ----------
    sign : {+1, -1}
        The sign of ``kappa_m`` (the high-frequency gain), given to the controller.
    gamma : float
        Adaptation gain of ``rhohat`` (>= 0).
    rho_hat0 : float
        Initial ``rhohat`` (RAC's default: ``1/(b_1 + b_2) = 0.77`` for the paper's plant).

    References
    ----------
    Eq. (35) (the step it replaces); Krstic, Kanellakopoulos and Kokotovic (1995), sect. 10.
    """

    __pydantic_config__ = CONFIG
    sign: Sign = 1
    gamma: NonNegative = 1.0
    rho_hat0: Finite = 0.77

    def __post_init__(self) -> None:
        check_fields(self, "controller.known_sign")

    def to_config(self) -> dict[str, Any]:
        return config_of(self)
