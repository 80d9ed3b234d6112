"""The loop transfer recovery observers of DSMC-LTRO: model matrices and gains.

The model matrices (Eq. 61-65) and the gains (Eq. 66-67), in plain float arithmetic,
the same on every machine.

Used by the controller (:class:`ndsmc_core.controllers.DSMCLTRO`) and by the parameter
rule that the Euler-stepped observers be stable (``ndsmc_core.params``).
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from . import linalg

__all__ = ['LTRO_MATRICES', 'ltro_gains']


#: LTRO model matrices (Eq. 61-65): chains of integrators with measurement G.
LTRO_MATRICES = {
    1: (np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
        np.array([[0.0], [0.0], [1.0]]), np.array([[1.0, 0.0, 0.0]])),
    2: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
        np.array([[1.0, 0.0]])),
}


def ltro_gains(phi: float, mu: float) -> Dict[str, np.ndarray]:
    """LTRO gains of Eq. 66-67, the same bits on every machine.

    Solves the filter Riccati equation (docs/method.md resolves the printed Eq. 66)
    (E + I) P + P (E + I)^T - P G^T G P / mu + phi H H^T = 0, that is python-control's
    ``care((E + I)^T, G^T, phi H H^T, mu)``, in plain float arithmetic
    (:func:`ndsmc_core.linalg.care`: LAPACK's answer changes in the 14th digit with the
    BLAS kernel, and the laws' sign functions turn that into another trajectory), and
    returns L = P G^T / mu.

    Returns
    -------
    dict
        ``P1`` (3x3), ``L1`` (3,), ``P2`` (2x2), ``L2`` (2,).

    Raises
    ------
    ValueError
        If the Riccati equation has no stabilising solution for these weights.
    """
    out = {}
    for i, (E, H, G) in LTRO_MATRICES.items():
        n = E.shape[0]
        a = [[float(E[c, r]) + (1.0 if r == c else 0.0) for c in range(n)] for r in range(n)]
        q = [[phi * float(H[r, 0]) * float(H[c, 0]) for c in range(n)] for r in range(n)]
        P = linalg.care(a, [[float(g)] for g in G[0]], q, mu)
        out[f'P{i}'] = np.array(P)
        out[f'L{i}'] = np.array([linalg.sum_row(row, G[0]) / mu for row in P])
    return out
