"""Leaner SX functions for integration and code generation.

The closed loop's right-hand side is built by automatic differentiation through the
backstepping steps, so the same subexpressions (RBF activations, their partials, the
filter terms) appear many times in its SX graph. :func:`lean` rebuilds an SX function
with CasADi's common-subexpression elimination (``casadi.cse``) applied to all of its
outputs together; the values are unchanged (the same operations on the same inputs),
only repeated work is removed. :func:`graph_stats` measures a function's graph, so the
effect can be stated in operations per evaluation.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import casadi as ca

__all__ = ["graph_stats", "lean", "select_outputs"]

#: Instructions that move data rather than compute (inputs, outputs, constants).
_NOT_OPERATIONS = frozenset({ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER})
_OP_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}


def lean(fn: ca.Function) -> ca.Function:
    """``fn`` rebuilt with common-subexpression elimination over all of its outputs.

    Parameters
    ----------
    fn : casadi.Function
        Any function; only SX functions are rebuilt (others are returned as they are).

    Returns
    -------
    casadi.Function
        A function with the same name, input and output names and values, whose graph
        computes each repeated subexpression once.
    """
    if not fn.is_a("SXFunction"):
        return fn
    ins = fn.sx_in()
    outs = ca.cse(fn.call(ins))
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def select_outputs(fn: ca.Function, keep: Sequence[int], name: str | None = None) -> ca.Function:
    """The SX function computing only the outputs ``keep`` of ``fn`` (lean).

    Parameters
    ----------
    fn : casadi.Function
        An SX function.
    keep : sequence of int
        Indices of the outputs to keep, in the order wanted.
    name : str, optional
        Name of the new function (default: ``fn``'s).

    Returns
    -------
    casadi.Function
        Same inputs as ``fn``; outputs ``fn``'s outputs ``keep``. Operations needed
        only by the dropped outputs are not in its graph.
    """
    if not fn.is_a("SXFunction"):
        raise TypeError(f"select_outputs needs an SX function, got {fn.class_name()}")
    idx = [int(i) for i in keep]
    for i in idx:
        if not 0 <= i < fn.n_out():
            raise IndexError(f"output {i} out of range for {fn.n_out()} outputs")
    ins = fn.sx_in()
    full = fn.call(ins)
    outs = ca.cse([full[i] for i in idx]) if idx else []
    return ca.Function(name or fn.name(), ins, outs, fn.name_in(), [fn.name_out(i) for i in idx])


def graph_stats(fn: ca.Function) -> dict[str, Any]:
    """Size of an SX function's graph.

    Parameters
    ----------
    fn : casadi.Function
        An SX function.

    Returns
    -------
    dict
        ``n_instructions`` and ``n_nodes`` (CasADi's counts), ``operations`` (the
        instructions that compute: all but inputs, outputs and constants, i.e. the work
        of one evaluation) and ``by_op`` (operation name -> count, largest first).
    """
    if not fn.is_a("SXFunction"):
        raise TypeError(f"graph_stats needs an SX function, got {fn.class_name()}")
    ops = Counter(fn.instruction_id(k) for k in range(fn.n_instructions()))
    work = {op: c for op, c in ops.items() if op not in _NOT_OPERATIONS}
    by_op = {_OP_NAMES.get(op, str(op)): c for op, c in sorted(work.items(), key=lambda kv: -kv[1])}
    return {
        "n_instructions": int(fn.n_instructions()),
        "n_nodes": int(fn.n_nodes()),
        "operations": int(sum(work.values())),
        "by_op": by_op,
    }
