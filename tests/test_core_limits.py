"""Bounded commands and clean resets of the core (issue 10).

- ``v_max`` and ``ghat_ddot_max`` are on by default at values no paper run reaches:
  every paper run is bit for bit the same with and without them.
- Anti-windup: with a v_max that saturates, the integrated u of dsmc / dsmc_ltro stays in
  the band where v is within +-v_max, and the loop still converges; without the
  anti-windup (its two methods switched off here) u winds up.
- ``reinitialize`` of the controllers (bumpless: the first command equals v0) and of
  the observer (at the measured state, weights kept or not).
"""

import numpy as np
import pytest

from ndsmc_core import controllers, loop, observer, params

COMMON = params.CommonParams()
#: The paper's observer configuration (config/variants/paper.yaml): the paper runs.
PAPER = params.paper_params('neural_observer', params.ObserverParams())


def _run(mode, v_max, model='improved'):
    return loop.build(COMMON, params.PlantParams(model=model), PAPER,
                      params.ControllerParams(mode=mode, v_max=v_max)).run(10.0)


@pytest.mark.parametrize('model', params.PAPER_MODELS)
@pytest.mark.parametrize('mode', params.MODES)
def test_paper_runs_are_identical_with_and_without_the_default_v_max(mode, model):
    default = params.ControllerParams().v_max
    assert default > 0
    on, off = _run(mode, default, model), _run(mode, 0.0, model)
    assert np.abs(off['v']).max() < default / 5      # the paper peak: 126 at most
    for c in off:
        np.testing.assert_array_equal(on[c], off[c], err_msg=c)


@pytest.mark.parametrize('model', params.PAPER_MODELS)
@pytest.mark.parametrize('mode', params.MODES)
@pytest.mark.parametrize('design', [{}, {'law': 'paper'},
                                    {'start': 'measured', 'eta': 15.0, 'rho': 10.0}])
def test_paper_runs_are_identical_with_and_without_the_default_ghat_ddot_max(mode, model,
                                                                             design):
    """The bound on ghat'' is on by default above every peak the paper runs (and the two
    other observer designs) reach: their results are the same bit for bit."""
    default = params.ObserverParams().ghat_ddot_max
    assert default > 0

    def run(bound):
        return loop.build(COMMON, params.PlantParams(model=model),
                          params.ObserverParams(ghat_ddot_max=bound, **design),
                          params.ControllerParams(mode=mode)).run(10.0)
    on, off = run(default), run(0.0)
    peak = max(np.abs(off['g1hat_ddot']).max(), np.abs(off['g2hat_ddot']).max())
    assert peak < default                 # the paper peak: 14472 (dsmc, improved plant)
    for c in off:
        np.testing.assert_array_equal(on[c], off[c], err_msg=c)


def _band_excess(run, v_max):
    return np.max(np.abs(run['u'] - (COMMON.a1 * run['x1'] + COMMON.a2 * run['x2']))) - v_max


@pytest.mark.parametrize('mode', ['dsmc', 'dsmc_ltro'])
def test_anti_windup_keeps_u_in_the_band_and_the_loop_converges(mode):
    v_max = 20.0   # the paper runs peak at 97 (dsmc) and 37 (dsmc_ltro): saturated
    run = _run(mode, v_max)
    assert np.abs(run['v']).max() == pytest.approx(v_max)
    assert np.sum(np.abs(run['v']) >= v_max) >= 3           # it did saturate
    assert _band_excess(run, v_max) <= 1e-9
    tail = run['t'] >= 8.0
    assert np.abs(run['x1'][tail]).max() < 0.01


@pytest.mark.parametrize('mode', ['dsmc', 'dsmc_ltro'])
def test_without_anti_windup_u_winds_up(mode, monkeypatch):
    # The same run with the anti-windup switched off: u leaves the band by far (and
    # dsmc_ltro loses the loop), so the test above can fail.
    monkeypatch.setattr(controllers.Controller, '_clamp_u', lambda self, x1, x2: None)
    monkeypatch.setattr(controllers.Controller, '_freeze_udot', lambda self: None)
    run = _run(mode, 20.0)
    assert _band_excess(run, 20.0) > 20.0


def _est(x):
    z = np.zeros(2)
    return observer.Estimate(np.asarray(x, dtype=float), z, z, z)


@pytest.mark.parametrize('mode', params.MODES)
def test_controller_reinitialize_is_bumpless_for_the_integrated_u(mode):
    ctrl = controllers.make_controller(params.ControllerParams(mode=mode), COMMON)
    x = np.array([0.3, -0.2])
    for k in range(50):
        ctrl.step(k * 0.01, x, _est(x))
    ctrl.reinitialize(v0=1.5, x=x)
    first = ctrl.step(10.0, x, _est(x))
    if mode == 'smc':   # u algebraic (Eq. 39): restarts as a fresh controller does
        fresh = controllers.make_controller(params.ControllerParams(mode=mode), COMMON)
        assert first.v == fresh.step(10.0, x, _est(x)).v
    else:
        assert first.v == pytest.approx(1.5, abs=1e-12)   # bumpless
    ctrl.reinitialize()
    fresh = controllers.make_controller(params.ControllerParams(mode=mode), COMMON)
    assert ctrl.step(3.0, x, _est(x)).v == fresh.step(3.0, x, _est(x)).v


def test_observer_reinitialize_at_the_measurement_with_or_without_weights():
    obs = observer.NeuralObserver(params.ObserverParams(start='fixed'), COMMON)
    x = np.array([0.5, 1.0])
    for k in range(100):
        est = obs.step(k * 0.01, x, 0.0)
    W = est.W.copy()
    assert np.abs(W).max() > 0
    obs.reinitialize(x=[2.0, -1.0], keep_weights=True)
    est = obs.step(50.0, [2.0, -1.0], None)       # first step after: no interval
    np.testing.assert_array_equal(est.xhat, [2.0, -1.0])
    np.testing.assert_array_equal(est.W, W)
    obs.reinitialize()
    est = obs.step(60.0, x, None)
    np.testing.assert_array_equal(est.W, np.zeros((2, 3)))
    np.testing.assert_array_equal(est.xhat, params.ObserverParams().xhat0)
