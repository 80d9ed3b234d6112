"""Reaching laws with the true uncertainty fed to the controller in place of ghat.

With xhat = x and ghat = g (and its exact derivatives), the surfaces obey
s' = -h1 s - h2 sign(s) + c, where c is the term the paper's design model neglects by
using x_d2 for x2 in xhat1' (virtual-control error e = x2 - x_d2):

    smc:  s1: c = k1 e            s2: c = 0 (exactly the reaching law)
    dsmc: s1: c = k1 e            s2: c = -lam2 a1 e

The tests check (1) that the sampled s follow this to discretisation accuracy, i.e. the
residual is first order in dt, and (2) that s enter the band |s| <= 0.05 before the
paper's reaching-time bound t_r = ln((h1 |s0| + h2) / (h1 band + h2)) / h1 of
s' = -h1 s - h2 sign(s), taken from the time t_e after which |c| <= h2 / 2 holds, with
h2 reduced by max |c| (comparison lemma); for smc s2, c = 0 and t_e = 0, the plain bound.

The oracle is consistent with the command actually applied over the step: ghat' depends
on x' and so on v, and v on ghat'; both are affine, so two trial evaluations of a copy of
the controller and a linear solve give the consistent pair.
"""

import copy
import math

import numpy as np
import pytest

from ndsmc_core import controllers, metrics, params
from ndsmc_core import plant as plant_mod
from ndsmc_core.observer import Estimate

H1, H2 = 2.0, 0.5
BAND = metrics.REACH_BAND


def oracle_estimate(pl, t, x, v, vdot):
    """xhat = x, ghat = g and exact derivatives along x' = f(t, x, v), x2'' = v' + g2'."""
    x = np.asarray(x, float)
    xd = pl.deriv(t, x, v)
    gd, _ = pl.uncertainty_derivs(t, x, xd, (0.0, 0.0))
    xdd = np.array([xd[1] + gd[0], vdot + gd[1]])
    gd, gdd = pl.uncertainty_derivs(t, x, xd, xdd)
    return Estimate(x.copy(), pl.uncertainty(t, x), gd, gdd)


def run_with_truth(mode, dt, duration):
    common = params.CommonParams(dt=dt)
    pl = plant_mod.PlantModel(params.PlantParams())
    ctrl = controllers.make_controller(params.ControllerParams(mode=mode), common)
    a1, a2 = common.a1, common.a2
    x = np.array(pl.params.x0)
    rows = []
    for k in range(int(round(duration / dt))):
        t = k * dt

        def trial(v_guess, vdot_guess):
            c = copy.deepcopy(ctrl)
            out = c.step(t, x, oracle_estimate(pl, t, x, v_guess, vdot_guess))
            xd = pl.deriv(t, x, out.v)
            return out.v, out.internals['udot'] - a1 * xd[0] - a2 * xd[1]

        if mode == 'smc':
            v0, _ = trial(0.0, 0.0)
            v1, _ = trial(1.0, 0.0)
            v, vdot = v0 / (1.0 - (v1 - v0)), 0.0
        else:
            v, _ = trial(0.0, 0.0)   # v_k = -a1 x1 - a2 x2 + u_k: u_k is a state
            _, w1 = trial(v, 0.0)
            _, w2 = trial(v, 1.0)
            vdot = w1 / (1.0 - (w2 - w1))
        out = ctrl.step(t, x, oracle_estimate(pl, t, x, v, vdot))
        assert out.v == pytest.approx(v, rel=1e-9, abs=1e-9)
        it = out.internals
        rows.append((t, x[1] - it['xd2'], it['s1'], it['s2']))
        x = pl.step(t, x, out.v, dt)
    t, e, s1, s2 = np.array(rows).T
    defaults = params.ControllerParams()
    k1 = (defaults.smc_k if mode == 'smc' else defaults.dsmc_k)[0]
    lam2 = 0.0 if mode == 'smc' else defaults.dsmc_lam[1]
    return t, {'s1': (s1, k1 * e), 's2': (s2, -lam2 * a1 * e)}


@pytest.fixture(scope='module')
def runs():
    return {(mode, dt): run_with_truth(mode, dt, 5.0)
            for mode in ('smc', 'dsmc') for dt in (0.01, 0.001)}


def residual(t, s, c):
    """max |s' - (-h1 s - h2 sign s + c)| over steps of the reaching phase (forward diff)."""
    dt = t[1] - t[0]
    ds = np.diff(s) / dt
    law = -H1 * s[:-1] - H2 * np.sign(s[:-1]) + c[:-1]
    reaching = (np.sign(s[1:]) == np.sign(s[:-1])) & (np.abs(s[:-1]) > BAND)
    assert np.count_nonzero(reaching) > 50
    return float(np.max(np.abs(ds - law)[reaching]))


@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
@pytest.mark.parametrize('surface', ['s1', 's2'])
def test_surface_follows_reaching_law_to_first_order(runs, mode, surface):
    r = {}
    for dt in (0.01, 0.001):
        t, sig = runs[(mode, dt)]
        r[dt] = residual(t, *sig[surface])
    # first order: ten times smaller step, about ten times smaller residual
    assert r[0.001] < 0.15 * r[0.01]
    # and at 1 kHz small against the switching term h2 = 0.5
    assert r[0.001] < 0.3 * H2


def test_smc_s2_is_exactly_the_reaching_law(runs):
    t, sig = runs[('smc', 0.001)]
    s2, c = sig['s2']
    assert np.all(c == 0.0)
    assert residual(t, s2, c) < 0.01


@pytest.mark.parametrize('mode', ['smc', 'dsmc'])
@pytest.mark.parametrize('surface', ['s1', 's2'])
@pytest.mark.parametrize('dt', [0.01, 0.001])
def test_band_reached_before_paper_bound(runs, mode, surface, dt):
    t, sig = runs[(mode, dt)]
    s, c = sig[surface]
    small = np.abs(c) <= 0.5 * H2
    bad = np.flatnonzero(~small)
    i_e = 0 if bad.size == 0 else int(bad[-1]) + 1
    assert i_e < t.size // 2, 'virtual-control error did not settle'
    cmax = float(np.max(np.abs(c[i_e:])))
    h2_eff = H2 - cmax
    bound = t[i_e] + max(0.0, math.log((H1 * abs(s[i_e]) + h2_eff) / (H1 * BAND + h2_eff)) / H1)
    reach = metrics.reach_time(t, s)
    assert reach is not None
    assert reach <= bound + dt
    if mode == 'smc' and surface == 's2':
        # c = 0: the plain paper bound from s2(0)
        assert t[i_e] == 0.0
        assert reach <= math.log((H1 * abs(s[0]) + H2) / (H1 * BAND + H2)) / H1 + dt
