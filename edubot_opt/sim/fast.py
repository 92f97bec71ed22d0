"""Low-overhead numeric evaluation of CasADi functions.

A plain ``Function`` call from Python costs tens of microseconds (conversion to
``DM``); an ODE solver calls the right-hand side thousands of times. CasADi's
``Function.buffer()`` evaluates into preallocated NumPy arrays in well under a
microsecond, which is what makes a CasADi right-hand side faster inside
``scipy.integrate.solve_ivp`` than a hand-written NumPy one.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class FastFunction:
    """Evaluate a dense CasADi ``Function`` with one vector output into NumPy buffers.

    Parameters
    ----------
    f
        Function with dense vector inputs and a single dense vector output.
    """

    def __init__(self, f: ca.Function) -> None:
        if f.n_out() != 1:
            raise ValueError(f"FastFunction needs exactly one output, {f.name()} has {f.n_out()}")
        self.f = f
        self._args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._res = np.zeros(f.nnz_out(0))
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self._res))

    def set(self, i: int, value) -> None:
        """Set input ``i`` (kept until changed)."""
        self._args[i][:] = value

    def unary(self):
        """Closure ``f(x)`` evaluating with input 0 set to ``x`` (other inputs as stored).

        Skips the argument loop of :meth:`__call__`, for the solver's innermost
        calls. Returns a view of the result buffer: copy it before the next call.
        """
        arg0, res, evaluate = self._args[0], self._res, self._eval

        def f(x):
            arg0[:] = x
            evaluate()
            return res

        return f

    def __call__(self, *args) -> np.ndarray:
        """Evaluate with the given inputs (``None`` keeps the stored one); returns a view."""
        for i, a in enumerate(args):
            if a is not None:
                self._args[i][:] = a
        self._eval()
        return self._res
