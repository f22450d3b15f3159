"""Structures given by their matrices: reading, checking, static condensation.

A model file's ``structure = { kind = "matrices", … }`` table gives the structure's mass,
stiffness and (optionally) damping matrices over named degrees of freedom instead of
``[[story]]`` tables (docs/reference/model_file.rst, "Structures from matrices").
:func:`matrix_structure` is the one entry for matrices from anywhere (a file, an
OpenSees model, a test): it checks them, condenses the massless degrees of freedom
statically (Guyan) and returns the :class:`~reatool.model.schema.MatrixStructure` that
:func:`reatool.dynamics.build_plant` assembles.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.sparse
from numpy.typing import ArrayLike

from reatool.errors import InputError
from reatool.model.schema import MatrixStructure
from reatool.model.table import Table
from reatool.units import UnitSystem

__all__ = ["matrix_structure", "modal_structure", "read_matrix", "read_structure",
           "DIRECTIONS", "STRUCTURE_KINDS"]

DIRECTIONS = ("x", "y")
"""The ground-motion directions an influence vector may be given for."""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_SYMMETRY_TOL = 1e-9


def _fail(reason: str, source: str | None, key: str | None) -> InputError:
    return InputError(reason, source, key)


def _check_square(A: np.ndarray, what: str, source, key) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise _fail(f"the {what} matrix must be square, got shape {A.shape}", source, key)
    if not np.all(np.isfinite(A)):
        raise _fail(f"the {what} matrix has entries that are not finite", source, key)
    return A


def _check_symmetric(A: np.ndarray, what: str, source, key,
                     names: Sequence[str] | None = None) -> np.ndarray:
    scale = max(float(np.abs(A).max()), 1e-300)
    asym = float(np.abs(A - A.T).max())
    if asym > _SYMMETRY_TOL * scale:
        i, j = (int(v) for v in np.unravel_index(np.argmax(np.abs(A - A.T)), A.shape))
        at = f" (row {names[i]}, column {names[j]})" if names is not None else ""
        raise _fail(f"the {what} matrix is not symmetric: entry ({i + 1}, {j + 1}){at} is "
                    f"{A[i, j]:.6g} but ({j + 1}, {i + 1}) is {A[j, i]:.6g} (in SI units)",
                    source, key)
    return 0.5 * (A + A.T)


def _not_definite(A: np.ndarray, semi: bool = False) -> tuple[float, float] | None:
    r"""None where ``A`` is positive definite (``semi``: semidefinite), else its extreme
    eigenvalues :math:`(\lambda_\mathrm{min}, \lambda_\mathrm{max})`.

    A Cholesky factorisation of ``A`` scaled to a unit diagonal decides the common case in
    O(n³/3); only a failed or nearly singular one (a pivot below 1e-8) takes the
    eigenvalues (O(n³), several times slower)."""
    d = np.sqrt(np.abs(np.diag(A)))
    if np.all(d > 0):
        S = A / d[:, None] / d[None, :]
        if semi:
            S = S + 1e-10 * np.eye(len(S))
        try:
            L = scipy.linalg.cholesky(S, lower=True, check_finite=False)
            if semi or float(np.min(np.diag(L))) ** 2 > 1e-8:
                return None
        except np.linalg.LinAlgError:
            pass
    w = scipy.linalg.eigvalsh(A, check_finite=False)
    scale = max(abs(float(w[-1])), abs(float(w[0])), 1e-300)
    if semi:
        return None if w[0] >= -1e-10 * scale else (float(w[0]), float(w[-1]))
    return None if w[0] > 1e-10 * scale else (float(w[0]), float(w[-1]))


_LARGEST = {"mass": 1e18, "stiffness": 1e24, "damping": 1e24}
"""The largest magnitude [SI] of a matrix entry: beyond it, a typing error (an entry of
a skyscraper's matrices is below 1e10 kg, 1e13 N/m)."""


def matrix_structure(mass, stiffness, damping=None, dofs: Sequence[str] | None = None,
                     influence: Mapping[str, ArrayLike] | None = None,
                     levels: Sequence[str] | None = None,
                     heights: Sequence[float | None] | None = None,
                     rotations: Sequence[str] = (), *, source: str | None = None,
                     key: str = "structure", kind: str = "matrices") -> MatrixStructure:
    r"""Check a structure's matrices (SI) and condense its massless degrees of freedom.

    Parameters
    ----------
    mass, stiffness : array-like, (n, n)
        ``M`` and ``K`` [kg, N/m; kg·m², N·m/rad at rotations], symmetric.
    damping : array-like, (n, n), optional
        An explicit damping matrix ``C`` [N·s/m] (condensed with ``K``'s static modes).
    dofs : sequence of str, optional
        The degrees of freedom's names (default ``dof1`` … ``dof<n>``).
    influence : mapping of str to sequence of float, optional
        Per ground-motion direction (``"x"``, ``"y"``), the influence vector over
        ``dofs`` (default ``{"x": 1 at every translation, 0 at rotations}``).
    levels : sequence of str, optional
        The degrees of freedom that are floors, bottom to top (default every translation).
    heights : sequence of float or None, optional
        Story heights [m] of ``levels`` (drift ratios); None entries: no height.
    rotations : sequence of str
        The degrees of freedom that are rotations.
    source : str, optional
        The file the matrices came from, for messages.
    key : str
        The key path of messages.
    kind : str
        Where they came from: ``"matrices"`` or ``"modal"``.

    Returns
    -------
    MatrixStructure
        ``M``, ``K``, ``C`` over the kept degrees of freedom (every one with mass).

    Raises
    ------
    InputError
        Matrices of different sizes, not square or symmetric, an indefinite mass matrix, a
        stiffness matrix that is singular (no supports) or indefinite, unknown or duplicate
        names, an influence vector of the wrong length: one line naming ``source``.

    Notes
    -----
    A degree of freedom whose row of ``M`` is zero has no mass: it is condensed
    statically, :math:`K_r = K_{mm} - K_{mc} K_{cc}^{-1} K_{cm}` (exact for the massless ones), and
    the kept ones' influence vectors are kept.  An explicit ``C`` is condensed with the same
    map :math:`T = \begin{bmatrix} I \\ -K_{cc}^{-1} K_{cm} \end{bmatrix}`,
    :math:`C_r = T^{\mathsf T} C T` (exact where ``C`` is zero at the condensed ones).
    """
    M = _check_square(mass, "mass", source, f"{key}.mass")
    K = _check_square(stiffness, "stiffness", source, f"{key}.stiffness")
    C = None if damping is None else _check_square(damping, "damping", source,
                                                   f"{key}.damping")
    n = M.shape[0]
    for A, what in ((K, "stiffness"), (C, "damping")):
        if A is not None and A.shape != M.shape:
            raise _fail(f"the {what} matrix is {A.shape[0]}x{A.shape[1]} but the mass "
                        f"matrix is {n}x{n}: matrices of different sizes", source,
                        f"{key}.{what}")
    names = [f"dof{i + 1}" for i in range(n)] if dofs is None else [str(d) for d in dofs]
    if len(names) != n:
        raise _fail(f"{len(names)} degree-of-freedom names for {n}x{n} matrices", source,
                    f"{key}.dofs")
    seen: set[str] = set()
    for d in names:
        if not _NAME.match(d) or d == "ground":
            raise _fail(f"{d!r} is not a valid degree-of-freedom name (letters, digits, _ "
                        "and -; not ground)", source, f"{key}.dofs")
        if d in seen:
            raise _fail(f"duplicate degree-of-freedom name {d!r}", source, f"{key}.dofs")
        seen.add(d)

    def known(d: str, what: str) -> int:
        if d not in seen:
            raise _fail(f"{what}: {d!r} is not a degree of freedom of the file (known: "
                        f"{', '.join(names[:12])}{' …' if n > 12 else ''})", source,
                        f"{key}.{what}")
        return names.index(d)

    rot = [known(d, "rotations") for d in rotations]
    for A, what in ((M, "mass"), (K, "stiffness"), (C, "damping")):
        if A is not None and float(np.abs(A).max()) > _LARGEST[what]:
            raise _fail(f"the {what} matrix has an entry of {float(np.abs(A).max()):.3g} "
                        f"(SI), beyond {_LARGEST[what]:g}: a typing error?", source,
                        f"{key}.{what}")
    M = _check_symmetric(M, "mass", source, f"{key}.mass", names)
    K = _check_symmetric(K, "stiffness", source, f"{key}.stiffness", names)
    if C is not None:
        C = _check_symmetric(C, "damping", source, f"{key}.damping", names)
    if influence is None:
        influence = {"x": [0.0 if i in rot else 1.0 for i in range(n)]}
    iota: dict[str, np.ndarray] = {}
    for direction, given in influence.items():
        if direction not in DIRECTIONS:
            raise _fail(f"unknown direction {direction!r} (expected one of "
                        f"{', '.join(DIRECTIONS)})", source, f"{key}.influence")
        v = np.asarray(given, dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise _fail(f"the influence vector {direction} must have {n} finite entries "
                        f"(one per degree of freedom), got shape {v.shape}", source,
                        f"{key}.influence.{direction}")
        iota[direction] = v
    if not iota:
        raise _fail("no influence vector given", source, f"{key}.influence")

    # the massless degrees of freedom: zero rows of M
    scale_m = float(np.abs(M).max())
    if not scale_m > 0:
        raise _fail("the mass matrix is zero", source, f"{key}.mass")
    massless = [i for i in range(n) if not np.any(M[i] != 0.0)]
    kept = [i for i in range(n) if i not in massless]
    Mk = M[np.ix_(kept, kept)]
    bad = _not_definite(Mk)
    if bad is not None:
        raise _fail(f"the mass matrix is not positive definite (eigenvalue {bad[0]:.3g} "
                    f"against {bad[1]:.3g}): indefinite mass", source, f"{key}.mass")
    T = np.zeros((n, len(kept)))
    T[kept, range(len(kept))] = 1.0
    if massless:
        Kcc = K[np.ix_(massless, massless)]
        if _not_definite(Kcc) is not None:
            raise _fail("the stiffness at the massless degrees of freedom ("
                        f"{', '.join(names[i] for i in massless[:6])}) is singular: they "
                        "cannot be condensed (a mechanism)", source, f"{key}.stiffness")
        T[massless, :] = -np.linalg.solve(Kcc, K[np.ix_(massless, kept)])
    Kr = T.T @ K @ T
    Kr = 0.5 * (Kr + Kr.T)
    wk = _not_definite(Kr)
    if wk is not None:
        what = ("singular (a rigid-body motion: the structure has no supports)"
                if abs(wk[0]) <= 1e-10 * abs(wk[1]) else
                f"indefinite (eigenvalue {wk[0]:.3g}: unstable)")
        raise _fail(f"the stiffness matrix is {what}", source, f"{key}.stiffness")
    Cr = None
    if C is not None:
        Cr = T.T @ C @ T
        Cr = 0.5 * (Cr + Cr.T)
        wc = _not_definite(Cr, semi=True)
        if wc is not None:
            raise _fail(f"the damping matrix is not positive semidefinite (eigenvalue "
                        f"{wc[0]:.3g}: it would feed energy in)", source, f"{key}.damping")
    kept_names = tuple(names[i] for i in kept)
    if levels is None:
        levels = [names[i] for i in kept if i not in rot]
    lv = []
    for d in levels:
        i = known(d, "levels")
        if i in massless:
            raise _fail(f"levels: {d!r} has no mass (a floor carries mass)", source,
                        f"{key}.levels")
        if i in rot:
            raise _fail(f"levels: {d!r} is a rotation, not a floor", source, f"{key}.levels")
        if d in lv:
            raise _fail(f"levels: {d!r} is given twice", source, f"{key}.levels")
        lv.append(d)
    hs = tuple(heights) if heights is not None else (None,) * len(lv)
    if len(hs) != len(lv):
        raise _fail(f"{len(hs)} heights for {len(lv)} levels", source, f"{key}.levels")
    return MatrixStructure(
        dofs=kept_names, mass=Mk, stiffness=Kr, damping=Cr,
        influence={k: v[kept] for k, v in iota.items()}, levels=tuple(lv), heights=hs,
        rotations=tuple(names[i] for i in rot if i in kept),
        condensed=tuple(names[i] for i in massless), recovery=T, all_dofs=tuple(names),
        kind=kind)


def modal_structure(frequencies_hz, damping_ratios, shapes, points: Sequence[str],
                    participation: Mapping[str, ArrayLike],
                    modal_masses=None,
                    point_influence: Mapping[str, ArrayLike] | None = None,
                    levels: Sequence[str] | None = None,
                    heights: Sequence[float | None] | None = None,
                    rotations: Sequence[str] = (), *, source: str | None = None,
                    key: str = "structure", residual_flexibility: ArrayLike | None = None,
                    residual_ground: Mapping[str, ArrayLike] | None = None
                    ) -> MatrixStructure:
    r"""A truncated modal model (SI): modal coordinates ``q`` with :math:`u = \Phi q` at the points.

    Each mode ``j`` is
    :math:`m_j \ddot q_j + 2 \zeta_j \omega_j m_j \dot q_j + \omega_j^{2} m_j q_j =
    \varphi_j^{\mathsf T} f - m_j \Gamma_j a_g`, with ``f`` the forces at the points (dampers,
    wind).

    Parameters
    ----------
    frequencies_hz : sequence of float
        Natural frequencies [Hz], one per mode.
    damping_ratios : float or sequence of float
        Modal damping ratios (one for every mode, or one per mode).
    shapes : array-like, (n_points, n_modes)
        Mode shapes at the points (dimensionless at translations, rad/m at rotations).
    points : sequence of str
        The points' names (the rows of ``shapes``).
    participation : mapping of str to sequence of float
        Per ground direction the participation factors
        :math:`\Gamma_j = \varphi_j^{\mathsf T} M \iota / m_j`.
    modal_masses : sequence of float, optional
        :math:`m_j = \varphi_j^{\mathsf T} M \varphi_j` [kg] of the shapes as given (default 1:
        mass-normalised).
    point_influence : mapping of str to sequence of float, optional
        Influence vectors at the points (absolute accelerations; default 1 at every
        translation, 0 at rotations, for each direction of ``participation``).
    levels, heights, rotations
        As :func:`matrix_structure`, of the points.
    source : str, optional
        The file, for messages.
    key : str
        The key path of messages.
    residual_flexibility : array-like, (n_points, n_points), optional
        The static correction of the omitted modes:
        :math:`R = \sum_\mathrm{omitted} \varphi_j \varphi_j^{\mathsf T} / (m_j \omega_j^{2})` [m/N]
        (:math:`K^{-1} - \sum_\mathrm{kept} \varphi \varphi^{\mathsf T} / (m \omega^{2})` at the
        points).
    residual_ground : mapping of str to sequence of float, optional
        Per ground direction :math:`r = \sum_\mathrm{omitted} \varphi_j \Gamma_j / \omega_j^{2}`
        [s²]: the omitted modes' static displacement per unit ground acceleration is :math:`-r`.

    Returns
    -------
    MatrixStructure
        ``kind = "modal"``: ``dofs`` ``mode1`` …, diagonal ``M``, ``K``, ``C``, the
        shapes in :attr:`~reatool.model.schema.MatrixStructure.shapes`.

    Raises
    ------
    InputError
        Sizes that do not agree, frequencies that are not positive, damping ratios outside
        [0, 1), modal masses that are not positive, unknown names.
    """
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    nm = f.size
    if nm == 0 or not np.all(np.isfinite(f)) or not np.all(f > 0):
        raise _fail("the frequencies must be positive numbers [Hz]", source,
                    f"{key}.frequencies")
    z = np.asarray(damping_ratios, dtype=float)
    z = np.full(nm, float(z)) if z.ndim == 0 else z
    if z.shape != (nm,) or not np.all((z >= 0) & (z < 1)):
        raise _fail(f"expected one damping ratio in [0, 1) or {nm} (one per mode)", source,
                    f"{key}.damping_ratios")
    Phi = np.asarray(shapes, dtype=float)
    names = [str(p) for p in points]
    if Phi.ndim == 1 and nm == 1:
        Phi = Phi[:, None]
    if Phi.ndim != 2 or Phi.shape != (len(names), nm) or not np.all(np.isfinite(Phi)):
        raise _fail(f"the shapes must be {len(names)} x {nm} (one row per point, one column "
                    f"per mode), got shape {Phi.shape}", source, f"{key}.shapes")
    m = np.ones(nm) if modal_masses is None else np.asarray(modal_masses, dtype=float)
    if m.shape != (nm,) or not np.all(m > 0):
        raise _fail(f"expected {nm} positive modal masses", source, f"{key}.modal_masses")
    if len(set(names)) != len(names):
        raise _fail("duplicate point names", source, f"{key}.dofs")
    for r in rotations:
        if r not in names:
            raise _fail(f"rotations: {r!r} is not a degree of freedom of the file", source,
                        f"{key}.rotations")
    gam: dict[str, np.ndarray] = {}
    for d, given in participation.items():
        if d not in DIRECTIONS:
            raise _fail(f"unknown direction {d!r}", source, f"{key}.participation")
        v = np.asarray(given, dtype=float).reshape(-1)
        if v.shape != (nm,) or not np.all(np.isfinite(v)):
            raise _fail(f"expected {nm} participation factors (one per mode) for {d}",
                        source, f"{key}.participation.{d}")
        gam[d] = v
    if not gam:
        raise _fail("no participation factors given", source, f"{key}.participation")
    pin: dict[str, np.ndarray] = {}
    for d in gam:
        at = None if point_influence is None else point_influence.get(d)
        v = (np.array([0.0 if p in rotations else 1.0 for p in names]) if at is None
             else np.asarray(at, dtype=float).reshape(-1))
        if v.shape != (len(names),):
            raise _fail(f"the influence vector {d} must have {len(names)} entries", source,
                        f"{key}.influence.{d}")
        pin[d] = v
    w = 2 * np.pi * f
    base = matrix_structure(np.diag(m), np.diag(m * w ** 2), np.diag(2 * z * w * m),
                            dofs=[f"mode{j + 1}" for j in range(nm)], influence=gam,
                            levels=[], source=source, key=key, kind="modal")
    if levels is None:
        levels = [p for p in names if p not in rotations]
    for d in levels:
        if d not in names:
            raise _fail(f"levels: {d!r} is not a degree of freedom of the file", source,
                        f"{key}.levels")
        if d in rotations:
            raise _fail(f"levels: {d!r} is a rotation, not a floor", source, f"{key}.levels")
    hs = tuple(heights) if heights is not None else (None,) * len(levels)
    return MatrixStructure(
        dofs=base.dofs, mass=base.mass, stiffness=base.stiffness, damping=base.damping,
        influence=base.influence, levels=tuple(levels), heights=hs,
        rotations=tuple(rotations), kind="modal", shapes=Phi, points=tuple(names),
        point_influence=pin,
        residual_flexibility=(None if residual_flexibility is None
                              else np.asarray(residual_flexibility, dtype=float)),
        residual_ground=(None if residual_ground is None else
                         {d: np.asarray(v, dtype=float) for d, v in residual_ground.items()}))


# -- reading a model file's structure table ---------------------------------------------

def read_matrix(value, base: Path, source: str | None, key: str) -> np.ndarray:
    """A matrix (or vector) from a model file: inline lists, or a CSV, NPY or MAT file.

    Parameters
    ----------
    value : list, str or dict
        Inline rows; a file name (relative to the model file); or ``{file = "sys.mat",
        variable = "K"}`` (a MAT file with more than one variable).
    base : Path
        The model file's folder.
    source : str or None
        The model file, for messages.
    key : str
        The key path, for messages.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    InputError
        A missing or unreadable file, a MAT file without the variable, entries that are
        not numbers.
    """
    variable = None
    if isinstance(value, dict):
        extra = set(value) - {"file", "variable"}
        if extra or "file" not in value:
            raise _fail("expected {file = \"…\", variable = \"…\"}", source, key)
        variable = value.get("variable")
        value = value["file"]
    if isinstance(value, list):
        try:
            return np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise _fail("expected numbers (a list of rows of equal length)", source,
                        key) from None
    if not isinstance(value, str):
        raise _fail(f"expected a file name or a list of rows, got {type(value).__name__}",
                    source, key)
    path = Path(value) if Path(value).is_absolute() else base / value
    if not path.is_file():
        raise _fail(f"no such file {str(path)!r}", source, key)
    where = f"{path.name}: "
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            A = np.load(path, allow_pickle=False)
        elif suffix == ".mat":
            import scipy.io  # only for MATLAB files (its import costs a run that has none)

            data = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
            if variable is None:
                if len(data) != 1:
                    raise _fail(f"{where}holds {len(data)} variables "
                                f"({', '.join(sorted(data))}); name one: {{file = "
                                f"{value!r}, variable = \"…\"}}", source, key)
                variable = next(iter(data))
            if variable not in data:
                raise _fail(f"{where}has no variable {variable!r} (it has "
                            f"{', '.join(sorted(data))})", source, key)
            A = data[variable]
            if scipy.sparse.issparse(A):
                A = A.toarray()
        elif suffix in (".csv", ".txt"):
            A = np.loadtxt(path, delimiter="," if suffix == ".csv" else None, ndmin=2)
        else:
            raise _fail(f"{where}unknown format {suffix!r} (expected .csv, .txt, .npy or "
                        ".mat)", source, key)
        A = np.asarray(A, dtype=float)
    except InputError:
        raise
    except (OSError, ValueError, TypeError) as exc:
        raise _fail(f"{where}cannot be read as a matrix of numbers ({exc})", source,
                    key) from None
    return A


def _names(value, base: Path, source: str | None, key: str) -> list[str]:
    if isinstance(value, list):
        if not all(isinstance(v, str) for v in value):
            raise _fail("expected a list of names", source, key)
        return list(value)
    if not isinstance(value, str):
        raise _fail("expected a list of names or a file of names", source, key)
    path = Path(value) if Path(value).is_absolute() else base / value
    if not path.is_file():
        raise _fail(f"no such file {str(path)!r}", source, key)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and r[0].strip()]
    return [r[0].strip() for r in rows]


_STRUCTURE_KEYS = ("kind", "mass", "stiffness", "damping", "dofs", "influence", "levels",
                   "rotations")


def _levels(t: Table, units: UnitSystem) -> tuple[list | None, list | None]:
    raw_lv = t.raw("levels", None)
    if raw_lv is None:
        return None, None
    if not isinstance(raw_lv, list) or not raw_lv:
        raise t.error("levels", "expected a list of floor names or of tables {dof, height}")
    levels: list[str] = []
    heights: list[float | None] = []
    for i, item in enumerate(raw_lv):
        if isinstance(item, str):
            levels.append(item)
            heights.append(None)
            continue
        lt = Table(item, t.file, f"{t.key('levels')}[{i + 1}]", units)
        levels.append(lt.string("dof"))
        heights.append(lt.quantity("height", "length", None, positive=True))
        lt.finish()
    return levels, heights


def _vectors(t: Table, name: str, base: Path) -> dict | None:
    raw = t.raw(name, None)
    if raw is None:
        return None
    if not isinstance(raw, dict) or not raw:
        raise t.error(name, "expected a table of directions, e.g. {x = [1, 0, 1, 0]} or "
                      "{x = \"iota.csv\"}")
    return {d: read_matrix(v, base, t.file, f"{t.key(name)}.{d}").reshape(-1)
            for d, v in raw.items()}


def _read_modal(t: Table, units: UnitSystem, base: Path) -> MatrixStructure:
    """``structure = { kind = "modal", … }``: frequencies, damping ratios, shapes."""
    source = t.file
    f = read_matrix(t.raw("frequencies"), base, source, t.key("frequencies")).reshape(-1)
    raw_z = t.raw("damping_ratios")
    z = (np.asarray(raw_z, dtype=float) if isinstance(raw_z, int | float)
         and not isinstance(raw_z, bool)
         else read_matrix(raw_z, base, source, t.key("damping_ratios")).reshape(-1))
    Phi = read_matrix(t.raw("shapes"), base, source, t.key("shapes"))
    if Phi.ndim == 1:
        Phi = Phi[:, None]
    names = _names(t.raw("dofs"), base, source, t.key("dofs"))
    rotations = t.raw("rotations", [])
    if not isinstance(rotations, list) or not all(isinstance(r, str) for r in rotations):
        raise t.error("rotations", "expected a list of degree-of-freedom names")
    raw_m = t.raw("modal_masses", None)
    m = (None if raw_m is None else
         read_matrix(raw_m, base, source, t.key("modal_masses")).reshape(-1)
         * units.scale("mass"))
    gam = _vectors(t, "participation", base)
    if gam is None:
        raise t.error("participation", "missing required key (the modes' participation "
                      "factors per ground direction, e.g. {x = [1.3, -0.4, 0.1]})")
    pin = _vectors(t, "influence", base)
    keep = t.raw("modes", None)
    correct = t.raw("static_correction", False)
    levels, heights = _levels(t, units)
    t.finish()
    if not isinstance(correct, bool):
        raise t.error("static_correction", "expected true or false")
    if keep is not None:
        if isinstance(keep, bool) or not isinstance(keep, int) or not 1 <= keep <= f.size:
            raise t.error("modes", f"expected a number of modes from 1 to {f.size}")
    if correct and (keep is None or keep == f.size):
        raise t.error("static_correction", "no omitted modes to correct for: keep fewer "
                      f"than the {f.size} given (modes = …)")
    # SI: a shape is a displacement per modal coordinate (a length per length at a
    # translation, rad per length unit at a rotation); Γ is per modal coordinate too
    L = units.scale("length")
    rot = np.array([n in rotations for n in names]) if len(names) == Phi.shape[0] else None
    if rot is not None:
        Phi = Phi / np.where(rot, L, 1.0)[:, None]
    if m is None:  # mass-normalised shapes: the modal masses are 1 in the file's units
        m = np.full(f.size, units.scale("mass"))
    if pin is not None and rot is not None:
        pin = {d: v / np.where(rot, L, 1.0) if v.size == rot.size else v
               for d, v in pin.items()}
    R = rg = None
    if keep is not None:
        if correct and Phi.ndim == 2 and Phi.shape[1] == f.size and all(
                v.size == f.size for v in gam.values()) and m.size == f.size:
            # the omitted modes' static response: R = Σ φ φᵀ / (m ω²), r = Σ φ Γ / ω²
            w2 = (2 * np.pi * f[keep:]) ** 2
            Po = Phi[:, keep:]
            R = (Po / (m[keep:] * w2)) @ Po.T
            rg = {d: Po @ (v[keep:] / w2) for d, v in gam.items()}
        f, Phi = f[:keep], Phi[:, :keep] if Phi.ndim == 2 else Phi
        z = z if z.ndim == 0 else z[:keep]
        m = m[:keep]
        gam = {d: v[:keep] for d, v in gam.items()}
    return modal_structure(f, z, Phi, names, gam, m, pin, levels, heights, rotations,
                           source=source, key=t.path, residual_flexibility=R,
                           residual_ground=rg)


def read_structure(t: Table, units: UnitSystem) -> MatrixStructure:
    """The ``structure = { kind = "matrices", … }`` table of a model file.

    Parameters
    ----------
    t : Table
        The ``structure`` table.
    units : UnitSystem
        The file's units (matrix entries are in them).

    Returns
    -------
    MatrixStructure

    Raises
    ------
    InputError
        One line naming the file, the key and the reason.
    """
    kind = t.string("kind", choices=tuple(STRUCTURE_KINDS))
    base = Path(t.file).parent if t.file else Path.cwd()
    return STRUCTURE_KINDS[kind](t, units, base)


def _read_matrices(t: Table, units: UnitSystem, base: Path) -> MatrixStructure:
    """``structure = { kind = "matrices", … }``: mass, stiffness, damping matrices."""
    source = t.file
    M = read_matrix(t.raw("mass"), base, source, t.key("mass"))
    K = read_matrix(t.raw("stiffness"), base, source, t.key("stiffness"))
    raw_c = t.raw("damping", None)
    C = None if raw_c is None else read_matrix(raw_c, base, source, t.key("damping"))
    for A, k in ((M, "mass"), (K, "stiffness"), (C, "damping")):
        if A is not None:
            _check_square(A, k, source, t.key(k))
    n = M.shape[0]
    raw_dofs = t.raw("dofs", None)
    dofs = (None if raw_dofs is None else _names(raw_dofs, base, source, t.key("dofs")))
    if dofs is not None and len(dofs) != n:
        raise t.error("dofs", f"{len(dofs)} names for the {n}x{n} mass matrix")
    names = dofs or [f"dof{i + 1}" for i in range(n)]
    rotations = t.raw("rotations", [])
    if not isinstance(rotations, list) or not all(isinstance(r, str) for r in rotations):
        raise t.error("rotations", "expected a list of degree-of-freedom names")
    rot = set(rotations)
    # SI: a translation's displacement is in the length unit and its force in the force
    # unit; a rotation's in rad and force*length
    L, F, Ts = units.scale("length"), units.scale("force"), units.scale("time")
    s = np.array([1.0 if d in rot else L for d in names])
    g = np.array([F * L if d in rot else F for d in names])
    if M.shape == (n, n) and K.shape == (n, n):
        M = M * g[:, None] / s[None, :] * Ts ** 2
        K = K * g[:, None] / s[None, :]
        if C is not None and C.shape == (n, n):
            C = C * g[:, None] / s[None, :] * Ts
    raw_inf = t.raw("influence", None)
    influence = None
    if raw_inf is not None:
        if not isinstance(raw_inf, dict) or not raw_inf:
            raise t.error("influence", "expected a table of directions, e.g. {x = [1, 0, "
                          "1, 0]} or {x = \"iota.csv\"}")
        influence = {}
        for direction, v in raw_inf.items():
            vec = read_matrix(v, base, source, f"{t.key('influence')}.{direction}")
            # a rotation moves by a ground displacement in rad per length unit
            influence[direction] = vec.reshape(-1) * (s / L if vec.size == n else 1.0)
    levels, heights = _levels(t, units)
    t.finish()
    return matrix_structure(M, K, C, dofs=dofs, influence=influence, levels=levels,
                            heights=heights, rotations=rotations, source=source,
                            key=t.path)


STRUCTURE_KINDS: dict[str, Callable[[Table, UnitSystem, Path], MatrixStructure]] = {
    "matrices": _read_matrices,
    "modal": _read_modal,
}
"""The readers of ``structure = { kind = … }`` tables: ``(table, units, the model file's
folder) -> MatrixStructure`` (the ``kind`` key already read)."""
