"""The controllers' latency predictor (predict.model, predict.latency_s; docs/method.md)."""

import dataclasses
import math

import numpy as np
import pytest

from ndsmc_core import batch, controllers, faults, kernels, params, plant
from ndsmc_core.observer import Estimate

C = params.CommonParams()


def _est(x, g=(0.0, 0.0)):
    """Return an estimate with xhat = x, ghat = g and zero derivatives."""
    return Estimate(np.array([float(x[0]), float(x[1])]), np.array(g, dtype=float),
                    np.zeros(2), np.zeros(2))


def _advance(pl, t, x1, x2, v, t_end):
    """Integrate the plant from t to t_end under v held, RK4 sub-steps of at most 1 ms."""
    while t < t_end - 1e-12:
        h = min(1e-3, t_end - t)
        x1, x2 = pl.step_floats(t, x1, x2, v, h)
        t += h
    return t, x1, x2


# ------------------------------------------------------------------- off: unchanged

@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
def test_predictor_off_or_zero_latency_is_bit_identical(mode):
    base = params.ControllerParams(mode=mode)
    same = (dataclasses.replace(base, predict_latency_s=0.01),      # model none
            dataclasses.replace(base, predict_model='observer'))    # tau = 0
    ref = faults.jittered(3.0, 1, latency_s=(0.002, 0.008), controller=base)
    for p in same:
        res = faults.jittered(3.0, 1, latency_s=(0.002, 0.008), controller=p)
        for key in ('t', 'x1', 'x2', 'v', 'diverged'):
            assert np.array_equal(res[key], ref[key]), (p, key)


def test_the_default_is_off():
    p = params.controller_params({})
    assert (p.predict_model, p.predict_latency_s) == ('none', 0.0)


# ------------------------------------------------- exact model and a pure delay tau

@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
@pytest.mark.parametrize('tau', [0.004, 0.015, 0.032])
def test_prediction_equals_the_plant_state_at_t_plus_tau(mode, tau):
    """Plant x1' = x2, x2' = v (g = 0, the model exact), each command arriving tau late.

    Over [t_k, t_k + tau] the plant holds the commands still in flight one after the
    other (tau > dt: more than one). Forward Euler of the model is exact in x2 (x2' = v is
    constant on each piece) and in x1 misses only the curvature, at most
    tau^2 / 2 max |v| over the pieces. The tolerances are these bounds plus 1e-9 for
    rounding.
    """
    pl = plant.PlantModel(params.PlantParams(mismatched=False, matched=False))
    ctrl = controllers.make_controller(
        params.ControllerParams(mode=mode, predict_model='observer', predict_latency_s=tau),
        C)
    plant_at = (0.0, -1.0, 3.0, 0.0, ())   # t, x1, x2, the input held, (arrival, v) ...
    sent = [0.0] * 5                        # the last commands
    worst = 0.0

    def until(state, t_end):
        """Return the plant at t_end: each arriving command held from its arrival."""
        t, x1, x2, held, arriving = state
        while arriving and arriving[0][0] <= t_end:
            (t_arr, v_arr), arriving = arriving[0], arriving[1:]
            t, x1, x2 = _advance(pl, t, x1, x2, held, t_arr)
            held = v_arr
        t, x1, x2 = _advance(pl, t, x1, x2, held, t_end)
        return t, x1, x2, held, arriving

    for k in range(400):
        tk = k * C.dt
        plant_at = until(plant_at, tk)
        x1, x2 = plant_at[1:3]
        out = ctrl.step(tk, (x1, x2), _est((x1, x2)))
        t_pred, p1, p2, q1, q2 = ctrl.prediction
        assert t_pred == pytest.approx(tk + tau, abs=1e-12)
        assert (q1, q2) == (p1, p2)    # xhat = x here
        vmax = max(abs(plant_at[3]), *map(abs, sent))
        # the plant at tk + tau, before this step's command arrives (on a copy)
        _t, y1, y2, _held, _arr = until(plant_at, tk + tau - 1e-9)
        y1, y2 = _advance(pl, _t, y1, y2, _held, tk + tau)[1:]
        assert abs(p2 - y2) <= 1e-9
        assert abs(p1 - y1) <= tau ** 2 / 2 * vmax + 1e-9
        worst = max(worst, abs(p1 - y1))
        plant_at = plant_at[:4] + (plant_at[4] + ((tk + tau, out.v),),)
        sent = sent[1:] + [out.v]
    assert ctrl.predict_fallbacks == 0
    assert worst > 0.0               # the commands moved the plant: a real comparison


def test_predict_state_reuses_the_observer_model():
    # one sub-step of predict_state is observer_predict with ghat = W sigma held
    W = [0.3, -0.2, 0.1, 0.5, 0.4, -0.6]
    sig = kernels.sigma(0.2, -0.7, 1.3, kernels.SCALAR)
    g1, g2 = kernels.ghat(W, *sig)
    x1, x2, v, h = 0.2, -0.7, 4.0, 0.006
    u = v + C.a1 * x1 + C.a2 * x2
    assert (kernels.predict_state(x1, x2, v, g1, g2, h, 1, C.a1, C.a2)
            == kernels.observer_predict(x1, x2, W, sig, u, h, C.a1, C.a2))


# ------------------------------------------------------------------------ fallbacks

@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
def test_a_huge_prediction_falls_back_to_the_unpredicted_state_and_is_counted(mode):
    on = controllers.make_controller(
        params.ControllerParams(mode=mode, predict_model='observer', predict_latency_s=0.5))
    off = controllers.make_controller(params.ControllerParams(mode=mode))
    x = (0.3, -0.2)
    est = _est(x, g=(1e7, -1e7))    # 0.5 s of ghat 1e7: |x| 5e6 > PREDICT_LIMIT
    for k in range(3):
        a = on.step(k * C.dt, x, est)
        b = off.step(k * C.dt, x, est)
        assert a.v == b.v and a.internals == b.internals
    assert on.predict_fallbacks == 3 and on.prediction is None


# -------------------------------------------------------------------------- refusals

@pytest.mark.parametrize('values, name, rule', [
    ({'predict.model': 'smith'}, 'predict.model', 'one of none, observer'),
    ({'predict.latency_s': -0.001}, 'predict.latency_s', 'finite and >= 0'),
    ({'predict.latency_s': float('inf')}, 'predict.latency_s', 'finite and >= 0'),
    ({'mode': 'dsmc_ltro', 'predict.model': 'observer'}, 'predict.model',
     'predict.model observer only with mode smc or dsmc'),
])
def test_bad_values_are_refused_naming_parameter_and_rule(values, name, rule):
    with pytest.raises(params.ParameterError) as exc:
        params.controller_params(values)
    assert f"'{name}'" in str(exc.value) and rule in str(exc.value)


def test_a_live_switch_to_dsmc_ltro_with_the_predictor_on_is_refused():
    sw = controllers.SwitchingController(
        params.ControllerParams(mode='dsmc', predict_model='observer',
                                predict_latency_s=0.005))
    with pytest.raises(params.ParameterError, match="'predict.model'.*dsmc_ltro"):
        sw.change({'mode': 'dsmc_ltro'})
    assert sw.pending is None
    sw.change({'mode': 'dsmc_ltro', 'predict.model': 'none'})    # together: accepted
    assert sw.pending.mode == 'dsmc_ltro'


def test_the_ltro_law_refuses_the_predictor_when_built_directly():
    p = params.ControllerParams(mode='dsmc_ltro', predict_model='observer')
    with pytest.raises(ValueError, match="'predict.model'.*smc or dsmc"):
        controllers.make_controller(p)


def test_the_batch_engine_refuses_the_predictor_naming_it():
    c = params.ControllerParams(predict_model='observer', predict_latency_s=0.005)
    with pytest.raises(ValueError, match=r"'predict.model' = 'observer' is refused by the "
                                         'batch engine'):
        batch.members([params.PlantParams()], [params.ObserverParams()], [c])
    batch.members([params.PlantParams()], [params.ObserverParams()],
                  [params.ControllerParams(predict_latency_s=0.005)])   # none: accepted


# ------------------------------------------------------------------------ checkpoints

def _inputs(steps, seed=3, jitter=0.003):
    rng = np.random.default_rng(seed)
    for k in range(steps):
        x = rng.normal(size=2)
        yield k * C.dt + rng.uniform(-jitter, jitter), x, _est(x, rng.normal(size=2))


@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
def test_state_round_trips_with_the_predictor_on(mode):
    p = params.ControllerParams(mode=mode, predict_model='observer', predict_latency_s=0.012)
    a = controllers.make_controller(p)
    steps = list(_inputs(60))
    for t, x, est in steps[:40]:
        a.step(t, x, est)
    st = a.state()
    assert st['v_sent'][-1] == a._v_sent[-1] != 0.0 and st['t_sent'][-1] == steps[39][0]
    b = controllers.make_controller(p)
    b.load_state(st)
    assert b.state() == st
    for t, x, est in steps[40:]:
        oa, ob = a.step(t, x, est), b.step(t, x, est)
        assert oa.v == ob.v and oa.internals == ob.internals
    with pytest.raises(ValueError, match='v_sent'):
        b.load_state({'v_sent': [float('nan')] * controllers.PREDICT_HISTORY})
    with pytest.raises(ValueError, match='t_sent'):
        b.load_state({'t_sent': [0.0]})


def test_a_bumpless_switch_keeps_the_command_in_force_for_the_prediction():
    p = params.ControllerParams(mode='smc', predict_model='observer', predict_latency_s=0.006)
    sw = controllers.SwitchingController(p)
    steps = list(_inputs(30, jitter=0.0))
    for t, x, est in steps[:20]:
        last = sw.step(t, x, est).v
    sw.change({'mode': 'dsmc'})
    t, x, est = steps[20]
    sw.step(t, x, est)
    # the new law predicted under the old law's last command (the one in force at t)
    ref = kernels.predict_state(float(x[0]), float(x[1]), last, float(est.ghat[0]),
                                float(est.ghat[1]), (t + 0.006) - t, 1, C.a1, C.a2)
    assert sw.mode == 'dsmc' and sw.law.prediction[1:3] == ref
