"""A CasADi function called through preallocated buffers, for loops of many small calls.

A plain ``fn(*args)`` call from Python converts every NumPy argument to a ``DM`` and every
result back: for the paper's controller (170 states) that is about 100 us a call, against
56 us for the evaluation itself (8 us compiled). :class:`Buffered` binds NumPy arrays to the
function's inputs and outputs once (``casadi.Function.buffer``) and copies the arguments in
and the results out, so a call costs the evaluation and a few copies.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = ["Buffered"]


class Buffered:
    """``fn`` called through buffers bound once; ``__call__`` returns fresh arrays.

    Parameters
    ----------
    fn : casadi.Function
        Any function with dense inputs and outputs (an integrator included).

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x", 2)
    >>> f = Buffered(ca.Function("f", [x], [2 * x, ca.sum1(x)]))
    >>> f([1.0, 2.0])
    (array([2., 4.]), array([3.]))
    """

    def __init__(self, fn: ca.Function) -> None:
        sparse = [fn.name_in(i) for i in range(fn.n_in()) if not fn.sparsity_in(i).is_dense()]
        sparse += [fn.name_out(i) for i in range(fn.n_out()) if not fn.sparsity_out(i).is_dense()]
        if sparse:
            raise ValueError(f"{fn.name()}: {', '.join(sparse)} not dense (Buffered needs dense)")
        self.fn = fn
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        # (CasADi's stubs declare a size argument that its binding refuses: it reads the size)
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: Any) -> tuple[np.ndarray, ...]:
        """Evaluate at ``args`` (numbers or array-likes, one per input; missing trailing
        inputs are zero); one flat array per output. A matrix is read and returned in
        column-major order, as CasADi stores it.

        Raises
        ------
        ValueError
            If an argument's size is not its input's, or there are too many arguments.
        RuntimeError
            If the evaluation fails (e.g. an integrator's error test).
        """
        if len(args) > len(self._in):
            raise ValueError(f"{self.fn.name()}: {len(args)} arguments for {len(self._in)} inputs")
        for i, (dst, a) in enumerate(zip(self._in, args, strict=False)):
            src = np.asarray(a, dtype=float).ravel(order="F")
            if src.size != dst.size:
                raise ValueError(
                    f"{self.fn.name()}: input {self.fn.name_in(i)!r} takes {dst.size} "
                    f"values, got {src.size}"
                )
            dst[:] = src
        for dst in self._in[len(args) :]:
            dst[:] = 0.0
        self._eval()
        if self._buf.ret() != 0:
            raise RuntimeError(f"{self.fn.name()}: evaluation failed")
        return tuple(a.copy() for a in self._out)
