"""The parts of ndsmc_core against the paper's definitions (Eq. 7, 10, 13, 17, 66, 79)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ndsmc_core import controllers, observer, params, plant, topics
from ndsmc_core.errors import NonFiniteError

COMMON = params.CommonParams()


# ------------------------------------------------------------------------ Eq. 10

@pytest.mark.parametrize('xbar', [[0.0, 0.0, 0.0], [-1.0, 3.0, 0.01], [12.0, -7.5, 10.0],
                                  [1e-8, -0.3, 2.5]])
def test_sigma_is_eq10(xbar):
    xbar = np.array(xbar)
    eq10 = 2.0 / (1.0 + np.exp(-2.0 * xbar)) - 1.0
    np.testing.assert_allclose(observer.sigma(xbar), eq10, rtol=0, atol=1e-15)


# ------------------------------------------------------------ Eq. 7 and Eq. 66

def test_P_of_eq7_solves_lyapunov_equation():
    A = np.array(COMMON.A)
    Q = np.diag(params.ObserverParams().Q)
    P = observer.lyapunov_P(COMMON, params.ObserverParams().Q)
    np.testing.assert_allclose(A.T @ P + P @ A, -Q, atol=1e-10)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    obs = observer.NeuralObserver(params.ObserverParams(), COMMON)
    np.testing.assert_array_equal(obs.P, P)


@pytest.mark.parametrize('phi,mu', [(10000.0, 1.0), (100.0, 0.5), (1.0, 2.0)])
def test_ltro_riccati_and_hurwitz(phi, mu):
    gains = controllers.ltro_gains(phi, mu)
    for i, (E, H, G) in controllers.LTRO_MATRICES.items():
        P, L = gains[f'P{i}'], gains[f'L{i}']
        n = E.shape[0]
        Ei = E + np.eye(n)
        res = Ei @ P + P @ Ei.T - P @ G.T @ G @ P / mu + phi * H @ H.T
        assert np.max(np.abs(res)) < 1e-8 * max(1.0, np.max(np.abs(P)))
        assert np.max(np.abs(res)) < 1e-8 * phi
        np.testing.assert_allclose(L, (P @ G.T).ravel() / mu)
        assert np.all(np.linalg.eigvalsh(0.5 * (P + P.T)) > 0)
        eig = np.linalg.eigvals(E - np.outer(L, G))
        assert np.all(eig.real < 0), eig
        # the shift by I in the Riccati equation buys a stability margin of 1
        assert np.all(eig.real < -1.0 + 1e-9), eig


def test_ltro_paper_gains_residual_below_1e_8():
    gains = controllers.ltro_gains(10000.0, 1.0)
    for i, (E, H, G) in controllers.LTRO_MATRICES.items():
        P = gains[f'P{i}']
        Ei = E + np.eye(E.shape[0])
        res = Ei @ P + P @ Ei.T - P @ G.T @ G @ P + 10000.0 * H @ H.T
        assert np.max(np.abs(res)) < 1e-8


# ---------------------------------------------------------------------- plant

def test_plant_is_eq79_and_switches():
    pl = plant.PlantModel(params.PlantParams())
    t, x = 0.7, np.array([0.4, -1.2])
    g1 = x[0] * math.sin(x[1])
    g2 = x[0] - x[0] ** 3 - 0.5 * x[1] + 1.3 * math.cos(t)
    np.testing.assert_allclose(pl.uncertainty(t, x), [g1, g2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pl.deriv(t, x, 0.3), [x[1] + g1, 0.3 + g2], atol=1e-15)
    off = plant.PlantModel(params.PlantParams(mismatched=False, matched=False))
    np.testing.assert_array_equal(off.uncertainty(t, x), [0.0, 0.0])
    orig = plant.PlantModel(params.PlantParams(model='original'))
    np.testing.assert_allclose(orig.uncertainty(t, x), [0.0, g2], atol=1e-15)


def test_uncertainty_derivs_match_finite_differences():
    pl = plant.PlantModel(params.PlantParams())
    v = 0.8
    x0 = np.array([0.6, -0.9])
    f = lambda t, x: pl.deriv(t, x, v)
    sol = solve_ivp(f, (0.0, 0.02), x0, rtol=1e-12, atol=1e-12, dense_output=True)
    hs = 1e-4
    t = 0.01
    x = sol.sol(t)
    xd = f(t, x)
    xdd = (f(t + hs, sol.sol(t + hs)) - f(t - hs, sol.sol(t - hs))) / (2 * hs)
    gd, gdd = pl.uncertainty_derivs(t, x, xd, xdd)
    g = lambda tt: pl.uncertainty(tt, sol.sol(tt))
    np.testing.assert_allclose(gd, (g(t + hs) - g(t - hs)) / (2 * hs), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(gdd, (g(t + hs) - 2 * g(t) + g(t - hs)) / hs ** 2,
                               rtol=1e-4, atol=1e-4)


def test_rk4_is_fourth_order_with_input_held():
    pl = plant.PlantModel(params.PlantParams())
    v = -0.7
    ref = solve_ivp(lambda t, x: pl.deriv(t, x, v), (0.0, 1.0), [-1.0, 3.0], rtol=1e-12,
                    atol=1e-12).y[:, -1]
    errs = []
    for dt in (0.02, 0.01):
        x = np.array([-1.0, 3.0])
        for k in range(int(round(1.0 / dt))):
            x = pl.step(k * dt, x, v, dt)
        errs.append(np.max(np.abs(x - ref)))
    assert errs[1] < 1e-6
    assert errs[0] / errs[1] > 12  # 2^4 = 16 for a fourth-order method


def test_plant_divergence_raises_nonfinite():
    pl = plant.PlantModel(params.PlantParams())
    with pytest.raises(NonFiniteError, match='plant'):
        pl.step(0.0, [1e200, 1e200], 0.0, 0.01)
    with pytest.raises(NonFiniteError, match='v'):
        pl.step(0.0, [0.0, 0.0], math.nan, 0.01)


# ------------------------------------------------------------------- observer

def open_loop_error(law, eta, rho, T=30.0, dt=0.01):
    """Tail RMS of max|x - xhat| on the plant with u = sin(0.5 t) (Eq. 4 feedback)."""
    pl = plant.PlantModel(params.PlantParams())
    obs = observer.NeuralObserver(params.ObserverParams(law=law, eta=eta, rho=rho), COMMON)
    x, v_prev, err = np.array([-1.0, 3.0]), None, []
    for k in range(int(round(T / dt))):
        t = k * dt
        est = obs.step(t, x, v_prev)
        err.append(np.max(np.abs(x - est.xhat)))
        v = -COMMON.a1 * x[0] - COMMON.a2 * x[1] + math.sin(0.5 * t)
        x = pl.step(t, x, v, dt)
        v_prev = v
    err = np.array(err)
    return float(np.sqrt(np.mean(err[err.size // 2:] ** 2)))


@pytest.mark.parametrize('law,eta,rho,factor', [
    ('lyapunov', 2.0, 3.0, 0.3),   # the defaults
    ('lyapunov', 1.0, 1.0, 0.5),
    ('paper', 0.5, 0.0, 0.8),      # the paper law's own stable range (eta <= 1)
    ('paper', 1.0, 3.0, 0.85),
])
def test_update_law_reduces_observer_error_open_loop(law, eta, rho, factor):
    without = open_loop_error(law, 1e-12, 0.0)   # W stays ~0: the bare model A xhat + B u
    with_learning = open_loop_error(law, eta, rho)
    assert with_learning < factor * without, (with_learning, without)


def test_observer_first_step_and_message_layouts():
    # start = measured: xhat(0) is the first measured state
    measured = observer.NeuralObserver(params.ObserverParams(start='measured'), COMMON)
    est = measured.step(0.0, [-1.0, 3.0], None)
    np.testing.assert_array_equal(est.xhat, [-1.0, 3.0])
    np.testing.assert_array_equal(est.W, np.zeros((2, 3)))
    # the paper: xhat(0) = xhat0 = 0
    obs = observer.NeuralObserver(params.ObserverParams(start='fixed'), COMMON)
    est = obs.step(0.0, [-1.0, 3.0], None)
    np.testing.assert_array_equal(est.xhat, [0.0, 0.0])
    np.testing.assert_array_equal(est.W, np.zeros((2, 3)))
    est = obs.step(0.01, [-0.98, 2.99], -1.0)
    msg = est.to_message(0.01)
    assert len(msg) == topics.ESTIMATE.size
    back = observer.Estimate.from_message(msg)
    for f in ('xhat', 'ghat', 'ghat_dot', 'ghat_ddot'):
        np.testing.assert_array_equal(getattr(back, f), getattr(est, f))
    w = est.weights_message(0.01)
    assert len(w) == topics.WEIGHTS.size and w[0] == 0.01
    np.testing.assert_array_equal(np.array(w[1:]).reshape(2, 3), est.W)


def test_observer_predicts_with_u_from_v_and_previous_state():
    """u = v + a1 x1 + a2 x2 with the previous state lives in the observer (Euler step)."""
    obs = observer.NeuralObserver(params.ObserverParams(xhat0=(0.2, -0.1), start='fixed'), COMMON)
    x0, v0, h = np.array([0.5, 1.5]), 0.3, 0.01
    obs.step(0.0, x0, None)
    est = obs.step(h, [0.51, 1.49], v0)
    u = v0 + COMMON.a1 * x0[0] + COMMON.a2 * x0[1]
    xh = np.array([0.2, -0.1])
    # W(0) = 0: the prediction is the bare model
    expected = xh + h * (np.array(COMMON.A) @ xh + np.array([0.0, u]))
    np.testing.assert_allclose(est.xhat, expected, rtol=0, atol=1e-15)


def test_observer_refuses_non_finite_and_non_increasing_stamps():
    obs = observer.NeuralObserver(params.ObserverParams(), COMMON)
    with pytest.raises(NonFiniteError, match='x2'):
        obs.step(0.0, [0.0, math.inf], None)
    obs.reset()
    obs.step(0.0, [0.0, 0.0], None)
    with pytest.raises(ValueError, match='stamp'):
        obs.step(0.0, [0.0, 0.0], 0.0)
    with pytest.raises(NonFiniteError, match='v_prev'):
        obs.step(0.01, [0.0, 0.0], math.nan)


def test_ghat_derivative_consistent_with_its_change():
    """ghat' from the observer agrees with the change of ghat between stamps.

    Up to the documented approximation: sigma' uses the model-based x', whose error
    is g - ghat, so agreement is to ~10 % of the signal, not to rounding.
    """
    pl = plant.PlantModel(params.PlantParams())
    obs = observer.NeuralObserver(params.ObserverParams(), COMMON)
    dt, x, v_prev, rows = 0.001, np.array([-1.0, 3.0]), None, []
    for k in range(5000):
        t = k * dt
        est = obs.step(t, x, v_prev)
        rows.append(np.r_[est.ghat, est.ghat_dot])
        v = -COMMON.a1 * x[0] - COMMON.a2 * x[1] + math.sin(0.5 * t)
        x = pl.step(t, x, v, dt)
        v_prev = v
    r = np.array(rows)[2000:]
    fd = np.diff(r[:, :2], axis=0) / dt
    mid = 0.5 * (r[1:, 2:] + r[:-1, 2:])
    scale = np.max(np.abs(mid), axis=0)
    assert np.all(np.max(np.abs(fd - mid), axis=0) < 0.1 * scale + 1e-3)


# ---------------------------------------------------------------- controllers

@pytest.mark.parametrize('mode', params.MODES)
def test_controller_output_layout_and_feedback(mode):
    ctrl = controllers.make_controller(params.ControllerParams(mode=mode), COMMON)
    assert ctrl.mode == mode
    est = observer.Estimate(np.array([0.1, -0.2]), np.array([0.05, 0.3]),
                            np.array([0.0, 0.1]), np.array([0.0, 0.0]))
    x = np.array([0.12, -0.18])
    out = ctrl.step(0.0, x, est)
    lay = topics.internals_layout(mode)
    assert tuple(out.internals) == lay.fields[1:]
    msg = out.internals_message(0.0)
    assert len(msg) == lay.size and msg[0] == 0.0
    assert out.command_message(0.0) == [0.0, out.v]
    np.testing.assert_allclose(out.v, -COMMON.a1 * x[0] - COMMON.a2 * x[1]
                               + out.internals['u'], rtol=0, atol=1e-15)


def test_smc_law_values():
    cp = params.ControllerParams(mode='smc')
    ctrl = controllers.make_controller(cp, COMMON)
    est = observer.Estimate(np.array([0.1, -0.2]), np.array([0.05, 0.3]),
                            np.array([0.4, 0.1]), np.array([0.0, 0.0]))
    out = ctrl.step(0.0, [0.1, -0.2], est)
    k1, k2 = cp.smc_k
    lam1 = cp.smc_lam[0]
    s1 = k1 * 0.1 + k2 * (0.0 + 0.05)
    xd2d = -0.4 - k1 / k2 * 0.05 - 2.0 / k2 * s1 - 0.5 / k2 * np.sign(s1)
    s2 = lam1 * (-0.2 - 0.0)
    u = -(0.3 - 5.0 * 0.1 - 2.0 * -0.2 - xd2d) - 2.0 / lam1 * s2 - 0.5 / lam1 * np.sign(s2)
    assert out.internals['s1'] == pytest.approx(s1, abs=1e-14)
    assert out.internals['xd2_dot'] == pytest.approx(xd2d, abs=1e-12)
    assert out.internals['u'] == pytest.approx(u, abs=1e-12)


@pytest.mark.parametrize('switching', ['sat', 'tanh'])
def test_smooth_switching_and_saturation(switching):
    cp = params.ControllerParams(mode='smc', switching=switching, boundary_layer=0.1,
                                 v_max=2.0)
    ctrl = controllers.make_controller(cp, COMMON)
    est = observer.Estimate(np.array([0.001, 0.0]), np.zeros(2), np.zeros(2), np.zeros(2))
    out = ctrl.step(0.0, [5.0, 5.0], est)
    assert abs(out.v) <= 2.0
    s1 = out.internals['s1']
    sw = np.clip(s1 / 0.1, -1, 1) if switching == 'sat' else np.tanh(s1 / 0.1)
    assert out.internals['xd2_dot'] == pytest.approx(-20.0 * s1 - 5.0 * sw)


def test_controller_nonfinite_raises():
    ctrl = controllers.make_controller(params.ControllerParams(mode='dsmc'), COMMON)
    est = observer.Estimate(np.array([math.nan, 0.0]), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(NonFiniteError, match='dsmc controller'):
        ctrl.step(0.0, [0.0, 0.0], est)


@pytest.mark.parametrize('mode', params.MODES)
def test_refused_step_loses_nothing_that_was_good(mode):
    # A bad input (NaN state, repeated stamp) is refused and leaves observer and
    # controller as after the last good step: the run continues exactly as if the bad
    # message had never come.
    cp, common = params.ControllerParams(mode=mode), params.CommonParams()
    loops = []
    for _ in range(2):
        loops.append((observer.NeuralObserver(params.ObserverParams(), common),
                      controllers.make_controller(cp, common)))
    dh = plant.PlantModel(params.PlantParams())
    x, v, ref, got = np.array([-1.0, 3.0]), None, [], []
    for k in range(60):
        t = k * 0.01
        for i, (obs, ctrl) in enumerate(loops):
            if i == 1 and k in (20, 40):
                with pytest.raises(NonFiniteError):
                    obs.step(t, [math.nan, x[1]], v)
                with pytest.raises(NonFiniteError):
                    ctrl.step(t, [x[0], math.inf], est)
                with pytest.raises(ValueError):
                    ctrl.step(t - 0.01, x, est)
            est = obs.step(t, x, v)
            out = ctrl.step(t, x, est)
            (ref if i == 0 else got).append([out.v, *est.xhat, *est.ghat])
        v = out.v
        x = dh.step(t, x, v, 0.01)
    np.testing.assert_array_equal(np.array(got), np.array(ref))
