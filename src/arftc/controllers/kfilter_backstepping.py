"""The skeleton both controllers share: adaptive backstepping on the K-filters, any rho.

One template for output-feedback adaptive backstepping with K-filters (eqs. 13-18,
31-53): ``z_1 = y - y_r``, ``z_i = v_{m,i} - alpha_{i-1} (- offset)``, a step-1 law of
the subclass, then for ``i = 2..rho`` the common terms of ``alpha_i`` (coupling,
damping, filter, regressor, the known part of ``alpha_{i-1}'`` by AD, the theta
tuning-function cross terms) plus the subclass's own terms, and
``u* = alpha_rho - v_{m,rho+1} (+ subclass terms)``. Subclasses fill in the
template methods; each named term passes through :meth:`Controller._term`.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Annotated, Any, ClassVar

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import (
    CONFIG,
    Finite,
    NonNegative,
    PerStep,
    Sign,
    ThetaInit,
    check_fields,
    config_of,
)
from .._limits import memory_mib
from ..blocks.kfilters import KFilters
from ..blocks.rbf import RBFNetwork
from ..core.layout import StateLayout
from ..core.memo import BUILDS
from ..core.parameters import RuntimeParameters, symbolic_copy
from ..plant import KnownModel
from ._common import (
    alpha_rates,
    build_filters,
    gamma_diagonal,
    initial_state,
    per_step,
    theta_vector,
)
from .backstepping import assert_independent, known_rate, partial
from .base import Controller, ControllerExpressions

__all__ = [
    "AdaptiveParameters",
    "BuildContext",
    "KFilterBackstepping",
    "KFilterParameters",
    "KnownSignParameters",
]


@dataclass(frozen=True)
class KFilterParameters:
    """Design constants of every controller on the skeleton below (each declared once here).

    Parameters
    ----------
    c : float or sequence
        ``c_i > 0``, step gains (eqs. 35, 43, 48), one value or ``rho`` values.
    d : float or sequence
        ``d_i > 0``, damping of the observer error (``d_1 z_1``; ``d_i (d alpha/dy)^2 z_i``).
    q : sequence of float, optional
        K-filter gain with ``A - q c^T`` Hurwitz; default: the coefficients of
        ``(s + 1)^n`` (the paper's example sets ``q = (1, 1)``).
    theta_hat0 : dict or sequence, optional
        Initial ``thetahat``: a full vector, or a dict of block values
        (``{"kappa": [1.0]}``); zeros elsewhere.
    zero_initial_errors : bool
        Start the ``v_m`` filter so that ``z_2(0) = ... = z_rho(0) = 0``.
    """

    __pydantic_config__ = CONFIG
    c: PerStep = (1.0, 12.0)
    d: PerStep = 0.5
    q: tuple[Finite, ...] | None = None
    theta_hat0: ThetaInit | None = None
    zero_initial_errors: bool = True

    def __post_init__(self) -> None:
        check_fields(self, "controller")

    def to_config(self) -> dict[str, Any]:
        return config_of(self)


@dataclass(frozen=True)
class AdaptiveParameters(KFilterParameters):
    """:class:`KFilterParameters` and the adaptation gains of ``thetahat``.

    Parameters
    ----------
    gamma_W, gamma_kappa, gamma_mu, gamma_nu : float
        Diagonal adaptation gains ``Gamma`` for the blocks of theta (eq. 33).
    Gamma : sequence of float, optional
        Full diagonal of ``Gamma`` (overrides the block gains).
    """

    gamma_W: NonNegative = 0.5
    gamma_kappa: NonNegative = 1.0
    gamma_mu: NonNegative = 55.0
    gamma_nu: NonNegative = 55.0
    Gamma: tuple[NonNegative, ...] | None = None


@dataclass(frozen=True)
class KnownSignParameters(KFilterParameters):
    """:class:`KFilterParameters` of a law told the sign of ``kappa_m``, whose observer gain
    is constant (the RAC and fixed-gain baselines).

    Parameters
    ----------
    sign : {+1, -1}
        The KNOWN sign of ``kappa_m`` (the high-frequency gain).
    l : float
        Constant observer gain ``l >= 1`` (``L = diag(l, ..., l^n)``).
    """

    sign: Sign = 1
    l: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 3.0


@dataclass(eq=False)
class BuildContext:
    """The symbols and partial results of one symbolic build (build time only)."""

    s: dict[str, ca.SX]
    t: ca.SX
    y: ca.SX
    yr: ca.SX
    theta: ca.SX
    omega0: ca.SX
    omega: ca.SX
    omegabar: ca.SX
    km: int
    G: ca.SX
    vm: ca.SX
    z: list[ca.SX] = field(default_factory=list)
    alpha: list[ca.SX] = field(default_factory=list)
    dady: list[ca.SX] = field(default_factory=list)
    tau: Any = None
    p: dict[str, Any] = field(default_factory=dict)  # design constants, as runtime parameters
    extra: dict[str, Any] = field(default_factory=dict)  # the subclass's own build state
    signals: dict[str, ca.SX] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class KFilterBackstepping(Controller):
    """Abstract base: K-filter adaptive backstepping with AD partials, any relative degree.

    Parameters
    ----------
    model : KnownModel
        The designer's knowledge of the plant (never the true f, b, d).
    rbf : sequence of RBFNetwork or None
        One network per ``f_i``.
    params : KFilterParameters
        The subclass's design constants (:class:`AdaptiveParameters` when ``adaptive``).
    stuck_basis : sequence
        Known signals of time-varying stuck failures (eq. 3), strings in ``t`` or callables.

    Notes
    -----
    The symbolic law is built once per *value*: controllers of the same class with equal
    fields share one build (:mod:`arftc.core.memo`; a campaign's runs). A subclass whose
    law depends on anything but its class and its fields (state set outside the fields,
    a global) must keep that in a field, or run with ``ARFTC_BUILD_MEMO=0``.

    References
    ----------
    Eqs. (31)-(53); reading guide sects. 5, 7 and 8.
    """

    name: ClassVar[str]
    logged: ClassVar[tuple[str, ...]] = ("theta_hat", "l", "xi")
    adaptive: ClassVar[bool] = True  # False: thetahat constant, Gamma structurally zero

    model: KnownModel
    rbf: Sequence[RBFNetwork | None]
    params: KFilterParameters
    stuck_basis: tuple[Any, ...] = ()
    filters: KFilters = field(init=False, repr=False)

    def __post_init__(self) -> None:
        own = type(self).__dataclass_fields__["params"].default_factory
        params = own if isinstance(own, type) else KFilterParameters
        if not isinstance(self.params, params):  # (a wrong one fails deep inside the build)
            raise TypeError(
                f"{type(self).__name__}: params must be {params.__name__}, "
                f"got {type(self.params).__name__}"
            )
        if isinstance(self.rbf, (str, RBFNetwork)) or not hasattr(self.rbf, "__iter__"):
            raise TypeError(
                f"{type(self).__name__}: rbf must be a sequence of RBFNetwork or None, one per "
                f"f_i, got {type(self.rbf).__name__}"
            )
        rho = self.model.rho
        flt = build_filters(self.model, self.rbf, self.stuck_basis, self.params.q)
        total = sum(r.size for r in flt.rbf if r is not None)  # the law's size, before its build
        what = f"the controller ({total} RBF centres, n = {self.model.n}, rho = {rho})"
        memory_mib("controller.rbf", 4096.0 * total * self.model.n * rho, what)
        object.__setattr__(self, "filters", flt)
        object.__setattr__(self, "_c", per_step("c", self.params.c, rho))
        object.__setattr__(self, "_d", per_step("d", self.params.d, rho))
        gamma = gamma_diagonal(flt, self.params) if self.adaptive else np.zeros(0)
        object.__setattr__(self, "_Gamma", gamma)
        object.__setattr__(
            self, "_theta0", theta_vector(flt, self.params.theta_hat0, "controller.theta_hat0")
        )

    # -- template methods -----------------------------------------------------------
    @abc.abstractmethod
    def _extra_blocks(self) -> tuple[tuple[str, tuple[int, int]], ...]:
        """State blocks after ``theta_hat`` (estimates and gains of the law)."""

    def _runtime(self, ps: RuntimeParameters) -> dict[str, Any]:
        """The subclass's design constants, lifted to runtime parameters (into ``ctx.p``)."""
        return {}

    @abc.abstractmethod
    def _step1(self, ctx: BuildContext) -> ca.SX:
        """``alpha_1``; sets ``ctx.tau`` (the unscaled theta tuning function ``tau_1``)."""

    @abc.abstractmethod
    def _estimate_rates(self, ctx: BuildContext) -> dict[str, ca.SX]:
        """Rates of ``theta_hat`` and the extra blocks, from the current tuning functions."""

    def _z_offset(self, ctx: BuildContext, i: int) -> Any:
        """What ``z_i`` subtracts besides ``alpha_{i-1}`` (0 by default)."""
        return 0.0

    def _step_terms(self, ctx: BuildContext, i: int, zi: ca.SX, dady: ca.SX) -> dict[str, Any]:
        """The subclass's own signed terms of ``alpha_i`` (may update its tuning functions)."""
        return {}

    def _damping_weight(self, ctx: BuildContext) -> Any:
        """A factor of the damping gains ``d_i`` (None: none, the constant reading)."""
        return None

    def _u_star_terms(self, ctx: BuildContext) -> Any:
        """Terms the subclass adds to ``u*`` (0 by default)."""
        return 0.0

    @abc.abstractmethod
    def _initial_values(self) -> dict[str, Any]:
        """Initial values of the extra blocks."""

    def _initial_offset(self, i: int, yr0: np.ndarray) -> float:
        """``v_{m,i}(0) - alpha_{i-1}(0)`` with ``zero_initial_errors`` (0 by default)."""
        return 0.0

    # -- the controller interface ---------------------------------------------------
    @property
    def rho(self) -> int:
        return self.model.rho

    @property
    def q(self) -> int:
        return self.model.q

    def theta_slices(self) -> dict[str, slice]:
        """Blocks of ``thetahat``: ``W``, ``kappa`` (``kappa_m..kappa_0``), ``mu``, ``nu``."""
        return self.filters.theta_slices()

    def layout(self) -> StateLayout:
        theta = (("theta_hat", (self.filters.n_theta, 1)),)
        return StateLayout(self.filters.layout().blocks + theta + self._extra_blocks())

    def logged_blocks(self) -> tuple[str, ...]:
        return self.logged

    @cached_property
    def _expr(self) -> ControllerExpressions:
        # equal controllers (a campaign's runs) share one build: it is a function of the
        # fields and the class only
        e = BUILDS.get("controller", self, self._build)
        e.param_values.setflags(write=False)
        return e

    def expressions(self) -> ControllerExpressions:
        return self._expr

    def _lift(self, ps: RuntimeParameters) -> tuple[KFilters, dict[str, Any]]:
        """Every design constant that enters the law, as a runtime parameter.

        Structural choices (sizes, laws, kinds, flags, expressions) stay constants; the
        named coefficients of the known functions (``[parameters]``) are lifted too.
        """
        rbf = tuple(
            None if r is None else ps.lift(r, f"rbf[{i}]", ("centers", "widths"))
            for i, r in enumerate(self.filters.rbf)
        )
        model = self.filters.model.lifted(ps)
        flt = ps.lift(symbolic_copy(self.filters, rbf=rbf, model=model), "", {"q_gain": "q"})
        p = {
            "c": ps.vector("c", self._c),  # type: ignore[attr-defined]
            "d": ps.vector("d", self._d),  # type: ignore[attr-defined]
            "Gamma": ps.vector("Gamma", self._Gamma)  # type: ignore[attr-defined]
            if self.adaptive
            else ca.SX.zeros(flt.n_theta),
        }
        p.update(self._runtime(ps))
        return flt, p

    def _build(self) -> ControllerExpressions:
        ps = RuntimeParameters("controller")
        flt, p = self._lift(ps)
        model = flt.model  # its known coefficients are runtime parameters too
        n, m, rho = model.n, model.m, model.rho
        c, d = p["c"], p["d"]
        layout = self.layout()
        s = layout.symbols()
        t, y = ca.SX.sym("t"), ca.SX.sym("y")
        yr = ca.SX.sym("yr", rho + 1)
        l = s["l"]
        omega0, omega = flt.regressor(s, y)
        km = flt.kappa_m_index
        vm = s["v_kappa"][:, 0]
        ctx = BuildContext(
            s=s,
            t=t,
            y=y,
            yr=yr,
            theta=s["theta_hat"],
            omega0=omega0,
            omega=omega,
            omegabar=ca.vertcat(omega[:km], 0, omega[km + 1 :]),
            km=km,
            G=p["Gamma"],
            vm=vm,
            p=p,
        )
        T = self._term
        filt0 = flt.derivative(s, y, l, 0.0, t)  # u* enters no alpha_{i-1}: checked below
        Fvm = ca.mtimes(model.F(y), vm)
        u_rows = [s["v_kappa"][model.input_row(m - j), j] for j in range(m + 1)]

        ctx.z.append(y - yr[0])
        ctx.alpha.append(self._step1(ctx))
        sizes = [ca.n_nodes(ctx.alpha[-1])]  # the graph of each alpha_i, for the memory check
        dtheta: list[ca.SX] = []  # d alpha_{i-1} / d thetahat, per earlier step
        for i in range(2, rho + 1):
            a_prev = ctx.alpha[-1]
            assert_independent(a_prev, u_rows, f"alpha_{i - 1}")
            zi = vm[i - 1] - self._z_offset(ctx, i) - a_prev
            dady = partial(a_prev, y)
            ctx.dady.append(dady)
            ctx.tau = ctx.tau + T(f"tau{i}.regressor", -omega * dady * zi)
            own = self._step_terms(ctx, i, zi, dady)
            rates = dict(filt0)
            rates.update(self._estimate_rates(ctx))
            B = known_rate(a_prev, s, rates, yr[: i + 1], t)
            coupling = ctx.theta[km] * ctx.z[0] if i == 2 else ctx.z[-1]
            # tuning-function cross terms from the earlier steps' estimate derivatives
            cross_theta = ca.SX(0.0)
            for j, dth in enumerate(dtheta):
                cross_theta -= ctx.z[j + 1] * ca.mtimes(dth, ctx.G * omega) * dady
            dtheta.append(partial(a_prev, ctx.theta))
            row = i - 1
            dw = self._damping_weight(ctx)
            d_i = d[i - 1] if dw is None else d[i - 1] * dw
            terms = {
                "coupling": -coupling,
                "damping": -(c[i - 1] + d_i * dady**2) * zi,
                "filter_q": flt.q_gain[row] * l ** (row + 1) * vm[0],
                "filter_F": -Fvm[row],
                "regressor": dady * (omega0 + ca.dot(omega, ctx.theta)),
                "known_rate": B,
                **own,
                "tuning_theta": cross_theta,
            }
            ctx.z.append(zi)
            ctx.alpha.append(sum(T(f"alpha{i}.{k}", v) for k, v in terms.items()))
            sizes.append(ca.n_nodes(ctx.alpha[-1]))
            _check_graph(sizes, rho, layout.size)
        u_star = (
            ctx.alpha[-1]
            - T("u_star.next_filter", vm[rho] if rho < n else ca.SX(0.0))
            + self._u_star_terms(ctx)
        )

        rates = dict(flt.derivative(s, y, l, u_star, t))
        rates.update(self._estimate_rates(ctx))
        beta = model.beta(y)
        signals = {
            "z": ca.vertcat(*ctx.z),
            "alpha": ca.vertcat(*ctx.alpha),
            "u_star": u_star,
            "xhat": flt.state_estimate(s, ctx.theta),
            **ctx.signals,
        }
        if ctx.dady:
            signals["dalpha_dy"] = ca.vertcat(*ctx.dady)
        return ControllerExpressions(
            t=t,
            y=y,
            yr=yr,
            state=s,
            state_flat=layout.flatten(s),
            derivative=layout.flatten(rates),
            u_star=u_star,
            commands=ca.vertcat(*[u_star / beta[k] for k in range(model.q)]),
            signals=signals,
            alpha_rates=alpha_rates(ctx.alpha, y, s, rates, yr, t),
            params=ps.symbols,
            param_values=ps.values,
            param_names=ps.names,
        )

    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """Initial state: zero filters, the configured estimates and gains.

        With ``zero_initial_errors`` the ``v_m`` filter starts so that ``z_2(0) = ... = 0``.
        """
        values = {"theta_hat": self._theta0, **self._initial_values()}  # type: ignore[attr-defined]
        match = self.expressions() if self.params.zero_initial_errors else None
        yr = np.asarray(yr0, dtype=float).ravel()
        return initial_state(
            self.layout(), values, match, t0, y0, yr, lambda i: self._initial_offset(i, yr)
        )

    def to_config(self) -> dict[str, Any]:
        """The parameters, with ``theta_hat0`` and the filters' values resolved (a block of
        equal values as one number)."""
        th = self._theta0  # type: ignore[attr-defined]
        blocks = {k: th[s] for k, s in self.theta_slices().items() if s.stop > s.start}
        theta = {k: float(b[0]) if np.all(b == b[0]) else b.tolist() for k, b in blocks.items()}
        cfg = {**self.params.to_config(), "theta_hat0": theta, **self.filters.to_config()}
        return {"type": self.name, **cfg}


GRAPH_BYTES = (330.0, 40.0)
"""Bytes per node of the controller's expression graph: to build it, and per node and state
for the integrator's derivatives (measured, rho = 3..6 with 1 to 25 centres: 19 to 36)."""


def _check_graph(sizes: list[int], rho: int, states: int) -> None:
    """Refuse a law whose graph will outgrow the memory limit, from the steps built so far.

    Each step differentiates the last ``alpha`` along every state, so the graph grows about
    4.6, 7.6, 11.2 and 13.4 times over steps 3 to 6 (measured): the next steps are projected
    from the last step's growth ``g`` as ``g + 3``, ``g + 6``, ... (within 1.1x of the
    measured sizes). ``rho = 6`` took 1.9 GB just to build and over 3 GB to integrate.

    Raises
    ------
    ConfigError
        On ``plant.rho``, before the steps that would exhaust memory are built.
    """
    if len(sizes) < min(3, rho):  # (the growth from step 1 to 2 follows no such pattern)
        return
    g = sizes[-1] / max(sizes[-2], 1)
    nodes = float(sizes[-1])
    for k in range(1, rho - len(sizes) + 1):
        nodes *= g + 3.0 * k
    built, per_state = GRAPH_BYTES
    what = (
        f"the controller's law (rho = {rho} backstepping steps: about {nodes:.3g} expression "
        f"nodes, {states} states)"
    )
    memory_mib("plant.rho", nodes * (built + per_state * states), what)
