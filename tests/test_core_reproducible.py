"""Machine-independent results: the loop's numbers do not depend on the BLAS kernel.

OpenBLAS picks its kernel by processor (``OPENBLAS_CORETYPE`` overrides it), and LAPACK's
answers differ in the last digits between kernels; the laws' sign functions turn such a
difference into another trajectory within two steps. The loop therefore computes its
configure-time solutions (the Lyapunov P, the LTRO Riccati gains, the discrete LTRO
stability rule) in plain float arithmetic (``ndsmc_core.linalg``) and its per-step path
on Python floats. These tests prove it without touching the machine's ``OPENBLAS_*``
settings (they belong to the machine; on some processors another kernel computes wrong
results or crashes):

- each routine of ``linalg`` agrees with python-control / numpy to a stated tolerance;
- the gains and a short run of every mode equal golden values to the bit (computed by
  this code; any change of a bit here is a change of every trajectory, so the golden
  values, the reference bags and the documented figures move together);
- configuring and running every mode calls no numpy.linalg, scipy.linalg, numpy.dot /
  matmul or python-control routine, and the step-path modules contain no ``@``.
"""

import ast
import hashlib
import inspect

import control
import numpy as np
import pytest
import scipy.linalg

from ndsmc_core import (controllers, inputs, kernels, linalg, loop, observer, params, plant,
                        plant_stepping)

COMMON = params.CommonParams()
RNG_SEEDS = range(40)

pytestmark = [pytest.mark.smoke]      # in the image too: results independent of the machine


# ------------------------------------------------------------ linalg against LAPACK

def _random_stable(rng, n):
    a = rng.normal(size=(n, n))
    return a - (max(np.linalg.eigvals(a).real) + rng.uniform(0.2, 2.0)) * np.eye(n)


@pytest.mark.parametrize('seed', RNG_SEEDS)
def test_lyap_agrees_with_python_control(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    a = _random_stable(rng, n)
    m = rng.normal(size=(n, n))
    q = m @ m.T + np.eye(n)
    x = np.array(linalg.lyap(a, q))
    ref = np.asarray(control.lyap(a, q))
    # both solve a well-conditioned system of n^2 unknowns: agreement to 1e-10 relative
    np.testing.assert_allclose(x, ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))
    np.testing.assert_allclose(a @ x + x @ a.T, -q, atol=1e-10 * np.max(np.abs(q)))


@pytest.mark.parametrize('seed', RNG_SEEDS)
def test_solve_and_inv_agree_with_numpy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    a = rng.normal(size=(n, n)) + n * np.eye(n)
    b = rng.normal(size=(n, 2))
    np.testing.assert_allclose(np.array(linalg.solve(a, b)), np.linalg.solve(a, b),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.array(linalg.inv(a)), np.linalg.inv(a), rtol=1e-10,
                               atol=1e-12)
    np.testing.assert_array_equal(np.array(linalg.matmul(a, b)).shape, (n, 2))
    np.testing.assert_allclose(np.array(linalg.matmul(a, b)), a @ b, rtol=1e-13,
                               atol=1e-13)


@pytest.mark.parametrize('seed', RNG_SEEDS)
def test_stability_rules_agree_with_eigenvalues(seed):
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(50):
        n = int(rng.integers(1, 5))
        m = rng.normal(size=(n, n)) * rng.uniform(0.1, 1.5)
        ev = np.linalg.eigvals(m)
        rad, re = max(abs(ev)), max(ev.real)
        np.testing.assert_allclose(linalg.charpoly(m), np.poly(m), rtol=1e-9, atol=1e-9)
        if abs(rad - 1.0) > 1e-6:          # away from the boundary, where both are exact
            assert linalg.is_schur(m) == (rad < 1.0), (m, ev)
            checked += 1
        if abs(re) > 1e-6:
            assert linalg.is_hurwitz(m) == (re < 0.0), (m, ev)
    assert checked > 40


@pytest.mark.parametrize('phi,mu', [(1e4, 1.0), (1e6, 1.0), (10.0, 0.5), (1e8, 1e-3),
                                    (1e-3, 1e3), (1e12, 1e-6)])
def test_care_agrees_with_python_control_and_has_the_smaller_residual(phi, mu):
    for E, H, G in controllers.LTRO_MATRICES.values():
        n = E.shape[0]
        a, b, q = (E + np.eye(n)).T, G.T, phi * (H @ H.T)
        x = np.array(linalg.care(a, b, q, mu))
        ref = np.asarray(control.care(a, b, q, np.array([[mu]]))[0])

        def residual(p):
            r = a.T @ p + p @ a - p @ b @ b.T @ p / mu + q
            return np.max(np.abs(r)) / max(np.max(np.abs(q)), np.max(np.abs(p)))

        assert residual(x) < 1e-14
        assert residual(x) <= residual(ref) * 1.5 + 1e-16
        # agreement limited by python-control's own residual (1e-9 at the extremes)
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-8 * np.max(np.abs(ref)))
        assert np.all(np.linalg.eigvals(a - b @ b.T @ x / mu).real < 0)


def test_care_refuses_what_has_no_stabilising_solution():
    with pytest.raises(ValueError, match='not controllable'):
        linalg.care([[1.0, 0.0], [0.0, 1.0]], [[1.0], [0.0]], [[1.0, 0.0], [0.0, 1.0]], 1.0)
    with pytest.raises(ValueError, match='r must be finite and > 0'):
        linalg.care([[0.0]], [[1.0]], [[1.0]], 0.0)
    with pytest.raises(ValueError, match='single input'):
        linalg.care([[0.0, 1.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], np.eye(2), 1.0)
    with pytest.raises(ValueError, match='singular'):
        linalg.solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 1.0])


# ------------------------------------------------------------ golden values, to the bit

def _hex(a):
    return [float(v).hex() for v in np.asarray(a, dtype=float).reshape(-1)]


#: The loop's configure-time solutions (paper parameters), as float.hex.
GOLDEN_GAINS = {
    'P': ['0x1.7400000000000p+5', '0x1.0000000000000p+1', '0x1.0000000000000p+1',
          '0x1.1000000000000p+3'],
    'L1': ['0x1.8fff67d6aa5bcp+3', '0x1.067f2544c21c6p+6', '0x1.34422b7cedae0p+7'],
    'L2': ['0x1.036889f47d56dp+4', '0x1.ccdf412d0de0ep+6'],
    'K_paper': ['0x1.999999999999ap-1', '-0x1.0000000000000p+1', '0x1.999999999999ap-2',
                '-0x0.0p+0'],
}


def test_configure_time_solutions_equal_the_golden_bits():
    P = observer.lyapunov_P(COMMON, params.ObserverParams().Q)
    # Eq. 7 with A = [[0, 1], [-5, -2]], Q = diag(20, 30) has the exact solution
    # [[46.5, 2], [2, 8.5]]: the plain-float solver hits it to the bit
    assert _hex(P) == GOLDEN_GAINS['P']
    assert P.tolist() == [[46.5, 2.0], [2.0, 8.5]]
    g = controllers.ltro_gains(1e4, 1.0)
    assert _hex(g['L1']) == GOLDEN_GAINS['L1']
    assert _hex(g['L2']) == GOLDEN_GAINS['L2']
    K = observer.law_gain(params.paper_params(
        'neural_observer', params.ObserverParams(law='paper')), COMMON)
    assert _hex(K) == GOLDEN_GAINS['K_paper']


#: sha256 of the float64 samples of a 2 s run of each mode (paper settings, every
#: column in ``loop.columns_for(mode)`` order), and the last x1 as float.hex.
GOLDEN_RUNS = {
    'smc': ('1594896983afeeaca36b2b32ff336c09352e9e9dbf2aa49da760c3ff3868a278',
            '0x1.529e0a88a1ee4p-6'),
    'dsmc': ('4a8620d9fdb931df3fd7245a526b049178fd4cd76bfedc2441f7a570db9e8f55',
             '0x1.66413d127cafcp-8'),
    'dsmc_ltro': ('2c7d3d3c5d8a34ff95a60e8b81bae48241cf5bfe577dfd1479060297cb4fbb9d',
                  '0x1.63fad3bab21c5p-11'),
}


def _run_digest(mode, duration=2.0):
    # the paper's configuration (config/variants/paper.yaml), bit for bit
    sig = loop.build(COMMON, params.PlantParams(),
                     params.paper_params('neural_observer', params.ObserverParams()),
                     params.ControllerParams(mode=mode)).run(duration)
    cols = loop.columns_for(mode)
    data = np.ascontiguousarray(np.column_stack([sig[c] for c in cols]), dtype='<f8')
    return hashlib.sha256(data.tobytes()).hexdigest(), float(sig['x1'][-1]).hex()


@pytest.mark.parametrize('mode', params.MODES)
def test_a_short_run_of_each_mode_equals_the_golden_bits(mode):
    assert _run_digest(mode) == GOLDEN_RUNS[mode]


# ------------------------------------------------------------ no BLAS, no LAPACK

#: Modules whose code runs at every step (and at configure) of the loop.
STEP_MODULES = (plant, observer, controllers, kernels, loop, inputs, plant_stepping, linalg)


class _Forbidden(AssertionError):
    pass


def _forbid(monkeypatch):
    def trap(name):
        def call(*_a, **_k):
            raise _Forbidden(f'{name} called on the loop path')
        return call

    for name in ('solve', 'inv', 'eig', 'eigvals', 'eigh', 'eigvalsh', 'lstsq', 'det',
                 'qr', 'svd', 'cholesky', 'matrix_power', 'pinv', 'norm'):
        monkeypatch.setattr(np.linalg, name, trap(f'numpy.linalg.{name}'))
    for name in ('dot', 'matmul', 'vdot', 'inner', 'tensordot', 'einsum', 'outer'):
        monkeypatch.setattr(np, name, trap(f'numpy.{name}'))
    for name in ('solve', 'inv', 'eig', 'eigvals', 'solve_continuous_are',
                 'solve_continuous_lyapunov', 'solve_discrete_are', 'schur', 'qz', 'lu'):
        monkeypatch.setattr(scipy.linalg, name, trap(f'scipy.linalg.{name}'))
    for name in ('care', 'dare', 'lyap', 'dlyap', 'place', 'lqr'):
        monkeypatch.setattr(control, name, trap(f'control.{name}'))


@pytest.mark.parametrize('mode', params.MODES)
@pytest.mark.parametrize('law,injection', [('lyapunov', 0.0), ('lyapunov', 2.0),
                                           ('paper', 0.0)])
def test_configuring_and_stepping_calls_no_blas_or_lapack(monkeypatch, mode, law,
                                                           injection):
    _forbid(monkeypatch)
    values = {'mode': mode, 'ltro.phi': 1e5, 'ltro.mu': 2.0}
    ctrl = params.controller_params(values, '<test>')
    obs = params.ObserverParams(law=law, injection=injection)
    cl = loop.build(COMMON, params.PlantParams(), obs, ctrl)
    sig = cl.run(0.3)
    assert np.all(np.isfinite(sig['v']))
    # a live retune recomputes the gains on the same path
    cl.observer.change({'eta': 3.0, 'Q': [10.0, 40.0]})
    cl.controller.change({'ltro.phi': 2e4})


def test_the_step_path_modules_hold_no_matrix_product():
    for mod in STEP_MODULES:
        tree = ast.parse(inspect.getsource(mod))
        for node in ast.walk(tree):
            assert not (isinstance(node, (ast.BinOp, ast.AugAssign))
                        and isinstance(node.op, ast.MatMult)), \
                f'{mod.__name__} line {node.lineno}: a matrix product (BLAS) on the loop path'
            if isinstance(node, ast.Attribute) and node.attr in (
                    'linalg', 'dot', 'matmul', 'einsum', 'tensordot', 'inner', 'vdot'):
                pytest.fail(f'{mod.__name__} line {node.lineno}: .{node.attr} (BLAS or '
                            'LAPACK) on the loop path')
