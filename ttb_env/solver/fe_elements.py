"""Hermite-cubic beam elements, their sparse assembly and the banded factors of the FE solvers.

* :func:`hermite`: the shape functions of a 2-node Euler–Bernoulli element (``w``, ``theta = w'`` per
  node) and their ``x``-derivatives; :func:`element_stiffness`, :func:`element_mass`: the consistent
  element matrices ``∫ N''^T N''`` and ``∫ N^T N``; ``_moment_kernel``: the element integral of the
  consistent bending-moment recovery;
* :func:`element_coo`, :func:`assemble_coo`: element matrices scattered to the free DOFs and summed
  into a sparse matrix;
* :class:`BandedSPD` (banded Cholesky, LAPACK ``dpbtrf``/``dpbtrs``), :class:`BandedSym` (banded
  products, BLAS ``dsbmv``).

Used by :mod:`ttb_env.solver.fem` and :mod:`ttb_env.solver.fem_line`.  Units SI: element lengths ``h``
[m]; the element matrices are per unit ``EI`` [N m²] or per unit mass, damping or bed coefficient
(multiply by ``rho A`` [kg/m], ``c A`` [N s/m²], ``kf`` [N/m²], ...).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg.blas import dsbmv
from scipy.linalg.lapack import dpbtrf, dpbtrs

__all__ = ["hermite", "element_stiffness", "element_mass", "element_coo", "assemble_coo", "BandedSPD",
           "BandedSym"]


# --------------------------------------------------------------------------- Hermite element


def hermite(xi, h: float, nu: int = 0) -> np.ndarray:
    """Hermite cubic shape functions of a beam element and their ``x``-derivatives.

    Parameters
    ----------
    xi : array_like
        Local coordinate ``(x − x_left) / h`` in ``[0, 1]``.
    h : float
        Element length [m].
    nu : int
        Derivative order with respect to ``x`` (0, 1, 2 or 3).

    Returns
    -------
    ndarray, shape ``np.shape(xi) + (4,)``
        Values for the element DOFs ``[w_1, theta_1, w_2, theta_2]``.
    """
    x = np.asarray(xi, float)
    o, z = np.ones_like(x), np.zeros_like(x)
    if nu == 0:
        n = [1 - 3 * x**2 + 2 * x**3, h * (x - 2 * x**2 + x**3), 3 * x**2 - 2 * x**3, h * (-(x**2) + x**3)]
    elif nu == 1:
        n = [(-6 * x + 6 * x**2) / h, 1 - 4 * x + 3 * x**2, (6 * x - 6 * x**2) / h, -2 * x + 3 * x**2]
    elif nu == 2:
        n = [(-6 + 12 * x) / h**2, (-4 + 6 * x) / h, (6 - 12 * x) / h**2, (-2 + 6 * x) / h]
    elif nu == 3:
        n = [12 * o / h**3, 6 * o / h**2, -12 * o / h**3, 6 * o / h**2]
    else:
        raise ValueError(f"hermite: nu = {nu!r} is invalid: valid range is 0, 1, 2, 3")
    return np.stack([a + z for a in n], axis=-1)


def element_stiffness(h: float) -> np.ndarray:
    """``∫ N''^T N''`` over an element of length ``h`` (multiply by ``EI``), shape (4, 4)."""
    return np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                     [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]) / h**3


def element_mass(h: float) -> np.ndarray:
    """``∫ N^T N`` over an element of length ``h`` (mass, damping, Winkler bed), shape (4, 4)."""
    return h / 420.0 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                 [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])


def _moment_kernel(xi, h) -> np.ndarray:
    """``J(s) = ∫_0^s (s − sigma) N(sigma) d sigma`` with ``s = xi h``, shape ``xi.shape + (4,)``; ``h`` [m]
    a float or an array of ``xi``'s shape.  The integrand is a polynomial of degree 4: 3-point Gauss is exact."""
    h = h if np.ndim(h) == 0 else np.asarray(h, float)[..., None]  # an array: one length per point
    s = np.asarray(xi, float)[..., None] * h  # (..., 1)
    g, w = np.polynomial.legendre.leggauss(3)
    sig = 0.5 * s * (g + 1.0)  # (..., 3)
    wt = 0.5 * s * w * (s - sig)  # (..., 3)
    return np.einsum("...g,...gk->...k", wt, hermite(sig / h, h, 0))


# --------------------------------------------------------------------------- banded SPD factor


class BandedSPD:
    """Cholesky factor of a sparse symmetric positive definite banded matrix (LAPACK ``dpbtrf``/``dpbtrs``).

    The track DOFs are numbered node by node along ``x`` (rail and bridge nodes
    interleaved), so the track matrices have a half-bandwidth of 7 and a banded
    Cholesky solve costs ``O(8 n)`` per right-hand side.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)
        Symmetric positive definite (only its upper triangle is read).
    """

    def __init__(self, A):
        U = sp.triu(sp.csr_matrix(A)).tocoo()
        self.n = A.shape[0]
        self.bandwidth = bw = int((U.col - U.row).max()) if U.nnz else 0
        ab = np.zeros((bw + 1, self.n))
        ab[bw + U.row - U.col, U.col] = U.data
        self._cb, info = dpbtrf(ab, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"BandedSPD: matrix is not positive definite (dpbtrf info={info})")

    def solve(self, b) -> np.ndarray:
        """Solve ``A x = b`` for ``b`` of shape (n,) or (n, k)."""
        b = np.asarray(b, float)
        x, info = dpbtrs(self._cb, b if b.ndim == 2 else b[:, None], lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"BandedSPD: dpbtrs info={info}")
        return x if b.ndim == 2 else x[:, 0]


class BandedSym:
    """Symmetric banded matrix for fast products (BLAS ``dsbmv``), built from a sparse matrix."""

    def __init__(self, A):
        U = sp.triu(sp.csr_matrix(A)).tocoo()
        self.n = A.shape[0]
        self.k = bw = int((U.col - U.row).max()) if U.nnz else 0
        self.ab = np.zeros((bw + 1, self.n))
        self.ab[bw + U.row - U.col, U.col] = U.data

    def matvec(self, x) -> np.ndarray:
        """``A @ x`` for ``x`` of shape (n,)."""
        return dsbmv(self.k, 1.0, self.ab, x)


# --------------------------------------------------------------------------- sparse assembly


def element_coo(rows, cols, mat, scale):
    """COO triplets ``(r, c, v)`` of ``scale * mat`` scattered to the free DOFs ``rows`` x ``cols``
    (int, shape (n_el, 4), ``-1`` = constrained, dropped); ``mat`` (4, 4) or (n_el, 4, 4), ``scale``
    (``EI`` [N m²], ``rho A`` [kg/m], ``kf`` [N/m²], ...) a float or broadcastable to (n_el, 1, 1)."""
    r = np.broadcast_to(rows[:, :, None], (len(rows), 4, 4))
    c = np.broadcast_to(cols[:, None, :], (len(rows), 4, 4))
    v = np.broadcast_to(scale * mat, (len(rows), 4, 4))
    keep = (r >= 0) & (c >= 0)
    return r[keep], c[keep], v[keep]


def assemble_coo(parts, n: int):
    """Sum COO triplets ``parts`` (from :func:`element_coo`) into a sparse ``(n, n)`` CSC matrix."""
    rows, cols, vals = (np.concatenate(a) for a in zip(*parts))
    return sp.csc_matrix((vals, (rows, cols)), shape=(n, n))
