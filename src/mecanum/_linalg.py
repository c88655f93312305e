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


@njit
def set_identity(a, n):
    """a[:n, :n] = I."""
    for i in range(n):
        for j in range(n):
            a[i, j] = 1.0 if i == j else 0.0


@njit
def put_flat(row, start, x, p):
    """row[start : start + n] = x and row[start + n : start + n + n²] = p (n x n, row-major)."""
    n = p.shape[0]
    for i in range(n):
        row[start + i] = x[i]
    base = start + n
    for i in range(n):
        for j in range(n):
            row[base + n * i + j] = p[i, j]


@njit
def get_flat(row, start, x, p):
    """The inverse of :func:`put_flat`: x (n,) and p (n x n) from ``row``."""
    n = p.shape[0]
    for i in range(n):
        x[i] = row[start + i]
    base = start + n
    for i in range(n):
        for j in range(n):
            p[i, j] = row[base + n * i + j]


@njit
def add_outer(p, u, v, a, n):
    """p[:n, :n] += a · u[:n] v[:n]ᵀ."""
    for r in range(n):
        for c in range(n):
            p[r, c] += u[r] * a * v[c]


@njit
def minus_outer(p, g, k, out):
    """out = p - g p[k, :]ᵀ (n x n, n = p's size): a scalar measurement's covariance
    update with gain g (n,) on state k (out must not alias p)."""
    n = p.shape[0]
    for r in range(n):
        for c in range(n):
            out[r, c] = p[r, c] - g[r] * p[k, c]


@njit
def add_gram(p, g, q, d, n):
    """p[:n, :n] += G diag(q·|d|) Gᵀ with G = g[:n, :m] (m = d's length): process noise that
    grows with each input's magnitude."""
    for c in range(d.shape[0]):
        a = q * abs(d[c])
        for r in range(n):
            for s in range(n):
                p[r, s] += g[r, c] * a * g[s, c]


@njit
def matmul_identity_below(f, p, out, k):
    """out = f @ p for a square f whose rows from k on are rows of the identity: rows < k
    summed in full, the rest copied (the same numbers as :func:`matmul`; out must not alias
    f or p)."""
    n = f.shape[0]
    for i in range(n):
        if i < k:
            for j in range(n):
                acc = 0.0
                for r in range(n):
                    acc += f[i, r] * p[r, j]
                out[i, j] = acc
        else:
            for j in range(n):
                out[i, j] = p[i, j]


@njit
def matmul_bt_identity_below(a, f, out, k):
    """out = a @ f.T for a square f whose rows from k on are rows of the identity: columns
    < k summed in full, the rest copied (the same numbers as :func:`matmul_bt`)."""
    n = f.shape[0]
    for i in range(n):
        for j in range(n):
            if j < k:
                acc = 0.0
                for r in range(n):
                    acc += a[i, r] * f[j, r]
                out[i, j] = acc
            else:
                out[i, j] = a[i, j]


@njit
def column_over(p, k, s, g):
    """g[:n] = p[:, k] / s (n = p's size): a scalar measurement's gain on state k."""
    for r in range(p.shape[0]):
        g[r] = p[r, k] / s


@njit
def add_scaled(x, g, a, n):
    """x[:n] += a · g[:n]."""
    for r in range(n):
        x[r] += g[r] * a


@njit
def add_gain(x, gain, nu, n):
    """x[:n] += gain[:n, :3] @ nu (a Kalman gain times a pose innovation nu (3,))."""
    for r in range(n):
        for c in range(3):
            x[r] += gain[r, c] * nu[c]


@njit
def joseph(p, gain, rx, ry, rh, ikh, fp):
    """The Joseph form P = (I - K H) P (I - K H)ᵀ + K diag(rx, ry, rh) Kᵀ in place for p
    (n x n) and K = gain[:n, :3], H = [I3 0]; then symmetrised. ikh and fp (at least n x n)
    are scratch."""
    n = p.shape[0]
    ik = ikh[:n, :n]
    fpn = fp[:n, :n]
    for r in range(n):
        for c in range(n):
            ik[r, c] = (1.0 if r == c else 0.0) - (gain[r, c] if c < 3 else 0.0)
    matmul(ik, p, fpn)
    matmul_bt(fpn, ik, p)
    for r in range(n):
        for c in range(n):
            p[r, c] += rx * gain[r, 0] * gain[c, 0] + ry * gain[r, 1] * gain[c, 1]
            p[r, c] += rh * gain[r, 2] * gain[c, 2]
    symmetrize(p)


@njit
def scale_cols(a, v, out):
    """out[r, c] = a[r, c] · v[c] (a times diag(v); out must not alias a)."""
    n, m = a.shape
    for r in range(n):
        for c in range(m):
            out[r, c] = a[r, c] * v[c]


@njit
def scale_row_col(p, i, a):
    """Row i and column i of p times a (p[i, i] times a²): the covariance of a state
    scaled by a."""
    for r in range(p.shape[0]):
        p[i, r] *= a
        p[r, i] *= a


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

    _EYES = [np.eye(n) for n in range(17)]

    def set_identity(a, n):
        """a[:n, :n] = I."""
        a[:n, :n] = _EYES[n] if n < len(_EYES) else np.eye(n)

    def put_flat(row, start, x, p):
        """row[start : start + n] = x and row[start + n : start + n + n²] = p (row-major)."""
        n = p.shape[0]
        row[start : start + n] = x[:n]
        row[start + n : start + n + n * n] = p.reshape(-1)

    def get_flat(row, start, x, p):
        """The inverse of :func:`put_flat`: x (n,) and p (n x n) from ``row``."""
        n = p.shape[0]
        x[:n] = row[start : start + n]
        p[...] = row[start + n : start + n + n * n].reshape(n, n)

    def add_outer(p, u, v, a, n):
        """p[:n, :n] += a · u[:n] v[:n]ᵀ."""
        p[:n, :n] += np.multiply.outer(u[:n] * a, v[:n])

    def minus_outer(p, g, k, out):
        """out = p - g p[k, :]ᵀ (n x n, n = p's size; out must not alias p)."""
        n = p.shape[0]
        np.subtract(p, np.multiply.outer(g[:n], p[k]), out=out[:n, :n])

    def add_gram(p, g, q, d, n):
        """p[:n, :n] += G diag(q·|d|) Gᵀ with G = g[:n, :m] (m = d's length)."""
        m = d.shape[0]
        gn = g[:n, :m]
        p[:n, :n] += (gn * (q * np.abs(d))) @ gn.T

    def matmul_identity_below(f, p, out, k):
        """out = f @ p (f's rows from k on are rows of the identity)."""
        n = f.shape[0]
        np.matmul(f, p[:n, :n], out=out[:n, :n])

    def matmul_bt_identity_below(a, f, out, k):
        """out = a @ f.T (f's rows from k on are rows of the identity)."""
        n = f.shape[0]
        np.matmul(a[:n, :n], f.T, out=out[:n, :n])

    def column_over(p, k, s, g):
        """g[:n] = p[:, k] / s (n = p's size)."""
        n = p.shape[0]
        np.divide(p[:, k], s, out=g[:n])

    def add_scaled(x, g, a, n):
        """x[:n] += a · g[:n]."""
        x[:n] += g[:n] * a

    def add_gain(x, gain, nu, n):
        """x[:n] += gain[:n, :3] @ nu (a Kalman gain times a pose innovation nu (3,))."""
        x[:n] += gain[:n, :3] @ nu[:3]

    def joseph(p, gain, rx, ry, rh, ikh, fp):
        """The Joseph form P = (I - K H) P (I - K H)ᵀ + K diag(rx, ry, rh) Kᵀ in place for
        p (n x n) and K = gain[:n, :3], H = [I3 0]; then symmetrised. ikh and fp (at least
        n x n) are scratch."""
        n = p.shape[0]
        k = gain[:n, :3]
        ik = ikh[:n, :n]
        np.copyto(ik, _EYES[n] if n < len(_EYES) else np.eye(n))
        ik[:, :3] -= k
        np.matmul(ik, p, out=fp[:n, :n])
        np.matmul(fp[:n, :n], ik.T, out=p)
        p += (k * np.array((rx, ry, rh))) @ k.T
        p[...] = 0.5 * (p + p.T)

    def scale_row_col(p, i, a):
        """Row i and column i of p times a (p[i, i] times a²): the covariance of a state
        scaled by a."""
        p[i, :] *= a
        p[:, i] *= a

    def scale_cols(a, v, out):
        """out[r, c] = a[r, c] · v[c] (a times diag(v); out must not alias a)."""
        np.multiply(a, v[: a.shape[1]], out=out[: a.shape[0], : a.shape[1]])
