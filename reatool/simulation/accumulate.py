r"""A step accumulated over a run with some inputs held fixed (not repeated per step).

CasADi's ``Function.mapaccum`` stacks every input that is not accumulated over the steps:
an input that is the same at every step (the plant parameters :math:`p`, a parametric
exact step's matrices :math:`D(p)`, the controller's numbers :math:`\theta`) is repeated
into :math:`N` columns when it is passed as one.  For a differentiated 8-story run that is
a 1656-by-3498 matrix in the graph (and one per derivative direction): building the run's
forward derivative then took ~9 s and its reverse one ~5 s, and one evaluation ~0.2 s.
:func:`accumulate` builds the same tower of unrolled loops of at most ``base`` steps as
``mapaccum`` does, but passes the fixed inputs unchanged to every call, so that neither
the run nor its derivatives ever hold them repeated (the same run: ~0.03 s to build, its
forward derivative in four directions ~0.8 s, one evaluation ~0.05 s, the same numbers
bit for bit: each step is the same call on the same numbers, in the same order).  The
``vm`` and ``jit`` engines' run (:meth:`~reatool.simulation.closed_loop.ClosedLoop.function`)
is built the same way: a 100 000-step SDOF run then peaks at ~170 MiB instead of
~920 MiB (most of it ``mapaccum``'s build), in a quarter of the CPU time, and at ~100 MiB
where the engine evaluates it straight into numpy arrays.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["accumulate"]


def accumulate(f: ca.Function, n: int, n_mapped: int, *, base: int = 20,
               name: str = "run") -> ca.Function:
    r"""``f`` applied ``n`` times, its first output fed back to its first input.

    Parameters
    ----------
    f : casadi.Function
        ``f(acc, m_1, …, m_k, c_1, …) -> (acc_next, o_1, …)``: the accumulated state (one
        column, as ``acc_next``), then ``n_mapped`` inputs that change from step to step,
        then inputs held fixed over the run.
    n : int
        Steps (at least 1).
    n_mapped : int
        How many inputs after the first change from step to step.
    base : int, optional
        The longest unrolled loop (as ``mapaccum``'s option ``base``, at least 2).
    name : str, optional
        The name of the returned Function.

    Returns
    -------
    casadi.Function
        ``F(acc0, M_1, …, M_k, c_1, …) -> (ACC, O_1, …)`` with ``M_i`` the step inputs
        side by side (step :math:`j`'s in the :math:`j`-th block of columns), the fixed inputs
        once, ``ACC`` the state after each step (one column per step) and ``O_i`` each
        step's outputs side by side: the signature of ``f.mapaccum(name, n, [0], [0])``
        but for the fixed inputs, which that one repeats over the steps.

    Raises
    ------
    ValueError
        ``n < 1``, ``base < 2`` or ``n_mapped`` outside ``0 … f.n_in() - 1``.

    Examples
    --------
    A running sum :math:`x_{j+1} = a x_j + u_j` with :math:`a` fixed, over 7 steps in loops
    of 3:

    >>> import casadi as ca
    >>> x, u, a = ca.MX.sym("x"), ca.MX.sym("u"), ca.MX.sym("a")
    >>> f = ca.Function("f", [x, u, a], [a * x + u, 2 * x])
    >>> F = accumulate(f, 7, 1, base=3)
    >>> X, Y = F(0, ca.DM([[1, 1, 1, 1, 1, 1, 1]]), 1)
    >>> [int(v) for v in ca.DM(X).full().ravel()]
    [1, 2, 3, 4, 5, 6, 7]
    >>> [int(v) for v in ca.DM(Y).full().ravel()]
    [0, 2, 4, 6, 8, 10, 12]
    """
    if n < 1:
        raise ValueError(f"accumulate: n must be at least 1, not {n}")
    if base < 2:
        raise ValueError(f"accumulate: base must be at least 2, not {base}")
    if not 0 <= n_mapped < f.n_in():
        raise ValueError(f"accumulate: n_mapped must be in 0 … {f.n_in() - 1}, not {n_mapped}")
    built: dict[int, ca.Function] = {}
    return _tower(f, n, n_mapped, base, built, name)


def _tower(f: ca.Function, n: int, n_mapped: int, base: int, built: dict,
           name: str | None = None) -> ca.Function:
    """``n`` steps as at most ``base`` calls of ``f`` or of a tower of a power of ``base``
    steps (built once per length, in ``built``)."""
    if name is None and n in built:
        return built[n]
    if n <= base:
        pieces = [(f, 1)] * n
    else:
        size = base
        while size * base < n:
            size *= base
        q, r = divmod(n, size)
        inner = _tower(f, size, n_mapped, base, built)
        pieces = [(inner, size)] * q + ([(_tower(f, r, n_mapped, base, built), r)] if r else [])
    acc = ca.MX.sym("acc", f.sparsity_in(0))
    widths = [f.size2_in(i) for i in range(1, 1 + n_mapped)]
    mapped = [ca.MX.sym(f.name_in(i), f.size1_in(i), n * w)
              for i, w in zip(range(1, 1 + n_mapped), widths, strict=True)]
    fixed = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(1 + n_mapped, f.n_in())]
    states: list = []
    outs: list[list] = [[] for _ in range(f.n_out() - 1)]
    a, at = acc, 0
    w_acc = f.size2_out(0)
    for g, k in pieces:
        args = [a] + [M[:, at * w:(at + k) * w] for M, w in zip(mapped, widths, strict=True)]
        res = g(*args, *fixed)
        states.append(res[0])
        a = res[0][:, -w_acc:] if k > 1 else res[0]
        for o, piece in zip(outs, res[1:], strict=True):
            o.append(piece)
        at += k
    F = ca.Function(name or f"{f.name()}_acc{n}", [acc, *mapped, *fixed],
                    [ca.horzcat(*states)] + [ca.horzcat(*o) for o in outs],
                    [f.name_in(i) for i in range(f.n_in())],
                    [f.name_out(i) for i in range(f.n_out())])
    if name is None:
        built[n] = F
    return F
