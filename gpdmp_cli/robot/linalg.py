"""Small dense linear algebra for the compiled IK loops (``robot.ik``, ``robot.avoid``): the
6 x 6 (or 3 x 3) normal equations of a damped least-squares step, solved by a Cholesky
factorisation written out (no allocation, no LAPACK call from inside a numba loop).
"""

from __future__ import annotations

import numpy as np

from gpdmp_cli.native.jit import njit


@njit(cache=True, nogil=True, inline="always")
def cholesky_solve(A, y, n):  # pragma: no cover (compiled)
    """y[:n] <- A^-1 y[:n] for the symmetric positive definite A (n, n) given in its lower
    triangle, which is overwritten with its Cholesky factor L (A = L L^T)."""
    for j in range(n):
        for k in range(j):
            A[j, j] -= A[j, k] * A[j, k]
        A[j, j] = np.sqrt(A[j, j])
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / A[j, j]
    for i in range(n):  # forward then back substitution
        for k in range(i):
            y[i] -= A[i, k] * y[k]
        y[i] /= A[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            y[i] -= A[k, i] * y[k]
        y[i] /= A[i, i]
