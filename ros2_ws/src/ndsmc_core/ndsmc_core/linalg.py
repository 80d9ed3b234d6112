"""Small dense linear algebra in plain float arithmetic: the same bits on every machine.

The configure-time solutions of the loop (the observer's Lyapunov matrix, the LTRO
Riccati gains, the discrete LTRO stability rule) are small: 2x2 and 3x3. Solved by
LAPACK, they change in the last digits with the BLAS kernel the machine picks
(OpenBLAS chooses one per processor, and ``OPENBLAS_CORETYPE`` overrides the choice),
and the sign functions of the laws turn a difference in the 14th digit of a gain into
another trajectory within two steps. Here every result is computed with Python floats
in a fixed order: IEEE 754 double operations (+, -, *, /, sqrt) are correctly rounded
and CPython contracts nothing into fused multiply-adds, so the result depends on the
inputs alone. The tests check each routine against python-control and scipy to a stated
tolerance, and the committed golden values to the bit.

Matrices are sequences of rows (lists, tuples or numpy arrays); results are lists of
lists of float. Nothing here is on the per-step path.
"""

from __future__ import annotations

import math
from typing import List, Sequence

__all__ = ['Matrix', 'as_matrix', 'matmul', 'transpose', 'solve', 'inv', 'lyap', 'care',
           'charpoly', 'is_hurwitz', 'is_schur']

Matrix = List[List[float]]

#: Newton-Kleinman iterations of :func:`care` at the most (quadratic convergence: a
#: solvable equation of the loop's sizes takes 10-20).
CARE_MAX_ITER = 100

#: Iterations after the relative change fell below 1e-12.
CARE_POLISH = 3


def as_matrix(a, name: str = 'matrix') -> Matrix:
    """Return ``a`` as a list of rows of float, checked to be rectangular and finite.

    Raises
    ------
    ValueError
        If ``a`` is empty, ragged or holds a non-finite value.
    """
    rows = [[float(v) for v in row] for row in a]
    if not rows or not rows[0] or any(len(r) != len(rows[0]) for r in rows):
        raise ValueError(f'{name}: expected a non-empty rectangular matrix, got {a!r}')
    if not all(math.isfinite(v) for r in rows for v in r):
        raise ValueError(f'{name}: expected finite entries, got {a!r}')
    return rows


def _square(a, name: str) -> Matrix:
    m = as_matrix(a, name)
    if len(m) != len(m[0]):
        raise ValueError(f'{name}: expected a square matrix, got {len(m)}x{len(m[0])}')
    return m


def transpose(a) -> Matrix:
    """Return a^T."""
    return [list(col) for col in zip(*as_matrix(a))]


def matmul(a, b) -> Matrix:
    """Return a b, each entry summed left to right over the inner index."""
    a, b = as_matrix(a, 'a'), as_matrix(b, 'b')
    if len(a[0]) != len(b):
        raise ValueError(f'matmul: inner sizes differ ({len(a)}x{len(a[0])} @ '
                         f'{len(b)}x{len(b[0])})')
    out = []
    for row in a:
        new = []
        for j in range(len(b[0])):
            acc = 0.0
            for k, v in enumerate(row):
                acc += v * b[k][j]
            new.append(acc)
        out.append(new)
    return out


def solve(a, b) -> Matrix:
    """Solve a x = b by Gaussian elimination with partial pivoting.

    Parameters
    ----------
    a : (n, n) matrix
    b : (n, m) matrix, or a sequence of n floats (then the result is (n, 1))

    Raises
    ------
    ValueError
        If ``a`` is singular (a zero pivot).
    """
    m = _square(a, 'a')
    n = len(m)
    rhs = [[float(v)] for v in b] if not hasattr(b[0], '__len__') else as_matrix(b, 'b')
    if len(rhs) != n:
        raise ValueError(f'solve: b has {len(rhs)} rows, a is {n}x{n}')
    w = [row[:] + r[:] for row, r in zip(m, rhs)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(w[r][c]))
        if not (abs(w[p][c]) > 0.0 and math.isfinite(w[p][c])):
            raise ValueError(f'solve: the matrix is singular '
                             f'(pivot {w[p][c]!r} in column {c})')
        if p != c:
            w[c], w[p] = w[p], w[c]
        piv = w[c]
        for r in range(c + 1, n):
            f = w[r][c] / piv[c]
            if f != 0.0:
                row = w[r]
                for k in range(c, len(row)):
                    row[k] -= f * piv[k]
    ncol = len(rhs[0])
    x = [[0.0] * ncol for _ in range(n)]
    for j in range(ncol):
        for r in range(n - 1, -1, -1):
            acc = w[r][n + j]
            for k in range(r + 1, n):
                acc -= w[r][k] * x[k][j]
            x[r][j] = acc / w[r][r]
    return x


def inv(a) -> Matrix:
    """Return a^-1 (:func:`solve` against the identity)."""
    n = len(_square(a, 'a'))
    return solve(a, [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)])


def lyap(a, q) -> Matrix:
    """Return X with a X + X a^T + q = 0 (the convention of python-control's lyap).

    The n^2 equations (I (x) a + a (x) I) vec(X) = -vec(q) are solved by :func:`solve`
    and X is symmetrised when q is symmetric.

    Raises
    ------
    ValueError
        If a and -a share an eigenvalue (no unique solution).
    """
    a, q = _square(a, 'a'), _square(q, 'q')
    n = len(a)
    if len(q) != n:
        raise ValueError(f'lyap: q is {len(q)}x{len(q)}, a is {n}x{n}')
    # unknown X[i][j] at index i * n + j: (a X)_ij = sum_k a_ik X_kj, (X a^T)_ij =
    # sum_k X_ik a_jk
    big = [[0.0] * (n * n) for _ in range(n * n)]
    for i in range(n):
        for j in range(n):
            row = big[i * n + j]
            for k in range(n):
                row[k * n + j] += a[i][k]
                row[i * n + k] += a[j][k]
    try:
        x = solve(big, [-q[i][j] for i in range(n) for j in range(n)])
    except ValueError:
        raise ValueError('lyap: a and -a^T share an eigenvalue: no unique solution') from None
    X = [[x[i * n + j][0] for j in range(n)] for i in range(n)]
    if all(q[i][j] == q[j][i] for i in range(n) for j in range(n)):
        X = [[0.5 * (X[i][j] + X[j][i]) for j in range(n)] for i in range(n)]
    return X


def charpoly(a) -> List[float]:
    """Coefficients [1, c1, ..., cn] of det(s I - a) (Faddeev-LeVerrier)."""
    a = _square(a, 'a')
    n = len(a)
    coeffs = [1.0]
    m = [[0.0] * n for _ in range(n)]
    for k in range(1, n + 1):
        # M_k = a M_{k-1} + c_{k-1} I, c_k = -tr(a M_k) / k
        m = matmul(a, m)
        for i in range(n):
            m[i][i] += coeffs[-1]
        am = matmul(a, m)
        tr = 0.0
        for i in range(n):
            tr += am[i][i]
        coeffs.append(-tr / k)
    return coeffs


def is_hurwitz(a) -> bool:
    """Return True when every eigenvalue of a has a negative real part (Routh's array)."""
    c = charpoly(a)
    n = len(c) - 1
    width = n // 2 + 1
    r0 = c[0::2] + [0.0] * (width - len(c[0::2]))
    r1 = c[1::2] + [0.0] * (width - len(c[1::2]))
    firsts = [r0[0], r1[0]]
    for _ in range(n - 1):
        if not r1[0] > 0.0:
            return False
        r2 = [(r1[0] * r0[j + 1] - r0[0] * r1[j + 1]) / r1[0] for j in range(width - 1)]
        r0, r1 = r1, r2 + [0.0]
        firsts.append(r1[0])
    return all(f > 0.0 for f in firsts)


def is_schur(a) -> bool:
    """Return True when every eigenvalue of a lies inside the unit circle (Schur-Cohn)."""
    p = charpoly(a)[::-1]            # p[k] multiplies s^k; p[-1] = 1
    while len(p) > 1:
        n = len(p) - 1
        # |p(0)| < |leading coefficient| is necessary; the reduced polynomial
        # (lead p(s) - p(0) s^n p(1/s)) / s has degree n-1 and the same property
        if not abs(p[0]) < abs(p[n]):
            return False
        p = [p[n] * p[k + 1] - p[0] * p[n - 1 - k] for k in range(n)]
    return True


def care(a, b, q, r: float) -> Matrix:
    """Stabilising solution X of a^T X + X a - X b b^T X / r + q = 0 (one input).

    python-control's ``care(A, B, Q, R)`` convention, for a single input (b is n x 1,
    r a positive scalar). Newton-Kleinman iteration: each step solves the Lyapunov
    equation of the closed loop a - b k; it starts from a stabilising k by Ackermann's
    formula (closed-loop poles at -1 - max |a_ij|, a rate faster than the open loop's).

    Raises
    ------
    ValueError
        If (a, b) is not controllable, r is not positive, or the iteration does not
        reach a stabilising solution.
    """
    a, q = _square(a, 'a'), _square(q, 'q')
    n = len(a)
    bcol = as_matrix(b, 'b')
    if len(bcol) != n or len(bcol[0]) != 1:
        raise ValueError(f'care: b must be {n}x1 (a single input), got '
                         f'{len(bcol)}x{len(bcol[0])}')
    r = float(r)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f'care: r must be finite and > 0, got {r!r}')
    bv = [row[0] for row in bcol]
    k = _ackermann(a, bv, -1.0 - max(abs(v) for row in a for v in row))
    x = None
    polish = CARE_POLISH
    for _ in range(CARE_MAX_ITER):
        acl = [[a[i][j] - bv[i] * k[j] for j in range(n)] for i in range(n)]
        rhs = [[q[i][j] + r * k[i] * k[j] for j in range(n)] for i in range(n)]
        new = lyap(transpose(acl), rhs)
        k = [sum_row(bv, [new[i][j] for i in range(n)]) / r for j in range(n)]
        # converged to 1e-12: the quadratic convergence puts the next iterates at
        # rounding level; a fixed number of them more, then stop (the last bits may
        # cycle between iterates, so stopping at a fixed point could never come)
        if polish < CARE_POLISH or (x is not None and all(
                abs(new[i][j] - x[i][j]) <= 1e-12 * abs(new[i][j])
                for i in range(n) for j in range(n))):
            polish -= 1
        x = new
        if polish == 0:
            break
    else:
        raise ValueError(f'care: Newton-Kleinman did not converge in {CARE_MAX_ITER} '
                         'iterations')
    acl = [[a[i][j] - bv[i] * k[j] for j in range(n)] for i in range(n)]
    if not all(math.isfinite(v) for row in x for v in row) or not is_hurwitz(acl):
        raise ValueError('care: no stabilising solution')
    return x


def sum_row(u: Sequence[float], v: Sequence[float]) -> float:
    """Return sum_i u_i v_i, left to right."""
    acc = 0.0
    for p, w in zip(u, v):
        acc += p * w
    return acc


def _ackermann(a: Matrix, b: Sequence[float], pole: float) -> List[float]:
    """Row k with det(s I - (a - b k)) = (s - pole)^n (Ackermann's formula)."""
    n = len(a)
    cols = [list(b)]
    for _ in range(n - 1):
        cols.append([sum_row(a[i], cols[-1]) for i in range(n)])
    ctrb = [[cols[j][i] for j in range(n)] for i in range(n)]
    # desired polynomial (s - pole)^n evaluated at a: sum_k binom(n, k) (-pole)^(n-k) a^k
    pa = [[0.0] * n for _ in range(n)]
    power = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    for deg in range(n + 1):
        c = math.comb(n, deg) * (-pole) ** (n - deg)
        for i in range(n):
            for j in range(n):
                pa[i][j] += c * power[i][j]
        power = matmul(a, power)
    try:
        last = solve(transpose(ctrb), [0.0] * (n - 1) + [1.0])   # e_n^T ctrb^-1
    except ValueError:
        raise ValueError('care: (a, b) is not controllable') from None
    e = [row[0] for row in last]
    return [sum_row(e, [pa[i][j] for i in range(n)]) for j in range(n)]
