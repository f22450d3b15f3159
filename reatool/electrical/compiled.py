"""Compiling a one-step CasADi Function into a fast chunked time loop.

A step ``(x, u, p) -> (x_next, y)`` becomes ``chunk(x0, U, p) -> (X, Y)`` over ``n``
steps (``mapaccum``), compiled once with the system C compiler when one is available (the
interpreted graph otherwise) and cached by the caller's structure key.  Long runs call the
chunk repeatedly from Python, so the compiled size does not grow with the run.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

import casadi as ca
import numpy as np

from reatool.numerics import compile_function, compiler_available

__all__ = ["ChunkedLoop", "cached_loop", "clear_cache"]

_CACHE: dict[Hashable, ChunkedLoop] = {}


def _jit_available() -> bool:
    return compiler_available()


class ChunkedLoop:
    """Runs a step Function over many steps in compiled chunks.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, p) -> (x_next, y)``.
    chunk : int
        Steps per compiled call.
    jit : bool, optional
        Compile with the C compiler (default: when one is found).
    """

    def __init__(self, step: ca.Function, chunk: int, jit: bool | None = None):
        self.step = step
        self.chunk = int(chunk)
        self.nx = step.size1_in(0)
        self.nu = step.size1_in(1)
        self.np = step.size1_in(2)
        self.ny = step.size1_out(1)
        self.ny2 = step.size2_out(1)
        acc = step.mapaccum("acc", self.chunk)
        x0 = ca.MX.sym("x0", self.nx)
        u = ca.MX.sym("u", self.nu, self.chunk)
        p = ca.MX.sym("p", self.np)
        xs, ys = acc(x0, u, ca.repmat(p, 1, self.chunk))
        use_jit = _jit_available() if jit is None else jit
        self.fun = ca.Function("chunk", [x0, u, p], [xs, ys])
        if use_jit:
            try:  # compiled once per graph (cached), in a temporary directory
                self.fun = compile_function(self.fun)
            except Exception:  # no working compiler: keep the interpreted graph
                pass
        self.jit = use_jit

    def run(self, x0: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States after each step (n × nx) and outputs of each step (n × ny × ny2).

        Parameters
        ----------
        x0 : numpy.ndarray (nx,)
            The state at the start.
        u : numpy.ndarray (nu, n)
            The inputs, a column per step (the last chunk is padded with the last column).
        p : numpy.ndarray (np,)
            The parameter values, the same at every step.

        Returns
        -------
        states : numpy.ndarray (n, nx)
            The state after each step.
        outputs : numpy.ndarray (n, ny, ny2)
            Each step's outputs.
        """
        n = u.shape[1]
        nchunks = -(-n // self.chunk)
        pad = nchunks * self.chunk - n
        if pad:
            u = np.hstack([u, np.repeat(u[:, -1:], pad, axis=1)])
        xs = np.empty((self.nx, nchunks * self.chunk))
        ys = np.empty((nchunks * self.chunk, self.ny, self.ny2))
        x = np.asarray(x0, float)
        pv = np.asarray(p, float)
        for c in range(nchunks):
            sl = slice(c * self.chunk, (c + 1) * self.chunk)
            X, Y = self.fun(x, u[:, sl], pv)
            xs[:, sl] = np.asarray(X)
            ys[sl] = np.asarray(Y).reshape(self.ny, self.chunk, self.ny2).transpose(1, 0, 2)
            x = xs[:, sl.stop - 1]
        return xs[:, :n].T, ys[:n]


def cached_loop(key: Hashable, build: Callable[[], ca.Function], chunk: int,
                jit: bool | None = None) -> ChunkedLoop:
    """The loop for ``key``, building and compiling it on first use.

    Parameters
    ----------
    key : hashable
        What identifies the step's graph (a model's structure key and step).
    build : callable
        Builds the step function ``(x, u, p) -> (x_next, y)``; called on a cache miss only.
    chunk : int
        Steps per compiled call.
    jit : bool, optional
        Compile with the C compiler (default: if one is found).

    Returns
    -------
    ChunkedLoop
    """
    k = (key, chunk, jit)
    if k not in _CACHE:
        _CACHE[k] = ChunkedLoop(build(), chunk, jit)
    return _CACHE[k]


def clear_cache() -> None:
    """Forget every compiled loop (the next run builds and compiles again)."""
    _CACHE.clear()
