"""Calling a CasADi Function of one column on many rows, without per-call overhead."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["RowCall"]


class RowCall:
    """A CasADi Function of one column evaluated on the rows of arrays in one call.

    The Function is mapped over ``rows`` (inputs in ``shared`` are the same for every
    row) and called through a :meth:`casadi.Function.buffer` on preallocated arrays: a
    fraction of a microsecond, where a call with numpy arguments costs a hundred.

    Parameters
    ----------
    f : casadi.Function
    rows : int
    shared : sequence of int
        Inputs that are not mapped.
    """

    def __init__(self, f, rows: int, shared: Sequence[int] = ()):
        shared = [int(i) for i in shared]
        F = f if rows == 1 else f.map(f"{f.name()}_rows", "serial", rows, shared, [])
        self.buf, self.ev = F.buffer()
        self.ins = [np.zeros(f.nnz_in(i) if (i in shared or rows == 1) else
                             (rows, f.nnz_in(i))) for i in range(f.n_in())]
        self.outs = [np.zeros((rows, f.nnz_out(j))) for j in range(f.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))
        for j, a in enumerate(self.outs):
            self.buf.set_res(j, memoryview(a))

    def __call__(self, *args) -> list[np.ndarray]:
        """Outputs (rows × size each) for inputs given as rows (or shared vectors)."""
        for a, dst in zip(args, self.ins, strict=True):
            dst[...] = np.reshape(a, dst.shape)
        self.ev()
        return [o.copy() for o in self.outs]
