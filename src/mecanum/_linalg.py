"""Small dense linear algebra for the compiled kernels, without BLAS.

numba's ``@`` calls BLAS, whose per-call overhead dwarfs a 4x4 or 7x7 product and whose
OpenBLAS worker threads spin after each call, taking a core from the simulation. These
loops are what the estimators use instead. On the Python backend (:func:`mecanum._jit.backend`)
the products, copies and scalings are NumPy's whole-array operations instead (a Python loop
over an 8 x 8 product costs a tenth of a millisecond): the same sums, possibly added in
another order. Shapes are checked by the callers.
"""

from __future__ import annotations

import numpy as np

from ._jit import COMPILED, njit


@njit
def matmul(a, b, out):
    """out = a @ b (out must not alias a or b)."""
    n, k = a.shape
    m = b.shape[1]
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += a[i, r] * b[r, j]
            out[i, j] = acc


@njit
def matmul_bt(a, b, out):
    """out = a @ b.T (out must not alias a or b)."""
    n, k = a.shape
    m = b.shape[0]
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += a[i, r] * b[j, r]
            out[i, j] = acc


@njit
def inv3(s, out):
    """out = inverse of the 3x3 matrix s (adjugate over determinant). Returns the
    determinant; out is left untouched when it is zero."""
    c00 = s[1, 1] * s[2, 2] - s[1, 2] * s[2, 1]
    c01 = s[1, 2] * s[2, 0] - s[1, 0] * s[2, 2]
    c02 = s[1, 0] * s[2, 1] - s[1, 1] * s[2, 0]
    det = s[0, 0] * c00 + s[0, 1] * c01 + s[0, 2] * c02
    if det == 0.0:
        return det
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (s[0, 2] * s[2, 1] - s[0, 1] * s[2, 2]) * inv
    out[1, 1] = (s[0, 0] * s[2, 2] - s[0, 2] * s[2, 0]) * inv
    out[2, 1] = (s[0, 1] * s[2, 0] - s[0, 0] * s[2, 1]) * inv
    out[0, 2] = (s[0, 1] * s[1, 2] - s[0, 2] * s[1, 1]) * inv
    out[1, 2] = (s[0, 2] * s[1, 0] - s[0, 0] * s[1, 2]) * inv
    out[2, 2] = (s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]) * inv
    return det


@njit
def symmetrize(p):
    """p = (p + p.T) / 2 in place."""
    n = p.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = v
            p[j, i] = v


@njit
def scale(a, factor):
    """a *= factor in place (2-D)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] *= factor


@njit
def copy_vec(src, dst):
    """dst[:] = src (1-D, same length), without a temporary."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit
def copy_mat(src, dst):
    """dst[:, :] = src (2-D, same shape), without a temporary."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


if not COMPILED:  # the Python backend: NumPy's whole-array forms of the same operations

    def matmul(a, b, out):
        """out = a @ b (out must not alias a or b)."""
        n, k = a.shape
        np.matmul(a, b[:k], out=out[:n, : b.shape[1]])

    def matmul_bt(a, b, out):
        """out = a @ b.T (out must not alias a or b)."""
        n, k = a.shape
        np.matmul(a, b[:, :k].T, out=out[:n, : b.shape[0]])

    def symmetrize(p):
        """p = (p + p.T) / 2 in place."""
        p[...] = 0.5 * (p + p.T)

    def scale(a, factor):
        """a *= factor in place (2-D)."""
        a *= factor

    def copy_vec(src, dst):
        """dst[:] = src (1-D, same length)."""
        dst[:] = src[: dst.shape[0]]

    def copy_mat(src, dst):
        """dst[:, :] = src (2-D, same shape)."""
        dst[...] = src[: dst.shape[0], : dst.shape[1]]
