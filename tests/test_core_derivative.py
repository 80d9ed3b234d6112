"""The observer's ``derivative`` option: Levant's robust exact differentiator of W'.

``kernels.levant_step`` against the one-step difference quotient on a known signal
(seeded jitter and noise), its exactness on a line and consistency on a parabola, the
default that stays the difference bit for bit, the refusals, and the checkpoint.
"""

import math
import pathlib
import random

import numpy as np
import pytest

from ndsmc_core import kernels, params
from ndsmc_core.observer import NeuralObserver

OPS = kernels.SCALAR
#: ghat'' error (RMS over 2-10 s) of levant / that of the difference, at most.
RMS_RATIO_MAX = 0.6
#: Their largest errors over 2-10 s, levant / difference, at most.
PEAK_RATIO_MAX = 0.5


def _jittered_sine(seed, noise):
    """Yield (t, h, f, f') of f = sin(2 t) sampled every 10 ms +- 3 ms with noise."""
    rng = random.Random(seed)
    t = 0.0
    for _ in range(1000):
        h = 0.01 + rng.uniform(-0.003, 0.003)
        t += h
        yield t, h, math.sin(2.0 * t) + rng.gauss(0.0, noise), 2.0 * math.cos(2.0 * t)


def _rms(e):
    return math.sqrt(sum(v * v for v in e) / len(e))


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_levant_has_a_smaller_derivative_error_than_the_difference(seed):
    # f plays W': its derivative is the W'' that ghat'' is linear in (ghat'' = W'' sigma
    # + terms without W''), so the error of ghat'' is sigma times this one
    L = 8.0     # |f'''| <= 8
    z0 = z1 = 0.0
    prev = None
    e_lev, e_diff = [], []
    for t, h, f, fd in _jittered_sine(seed, 1e-3):
        z0, z1 = kernels.levant_step(z0, z1, f, h, L, OPS)
        if prev is not None and t > 2.0:
            e_lev.append(z1 - fd)
            e_diff.append((f - prev) / h - fd)
        prev = f
    assert _rms(e_lev) / _rms(e_diff) <= RMS_RATIO_MAX
    assert max(map(abs, e_lev)) / max(map(abs, e_diff)) <= PEAK_RATIO_MAX


@pytest.mark.parametrize('jitter', [0.0, 0.003])
def test_levant_is_exact_on_a_line(jitter):
    # noise-free, constant or jittered step: once it slides, z0 = f and z1 = f' exactly
    rng = random.Random(4)
    z0, z1, t = 3.0, 0.0, 0.0
    for k in range(300):
        h = 0.01 + rng.uniform(-jitter, jitter)
        t += h
        z0, z1 = kernels.levant_step(z0, z1, 3.0 + 2.0 * t, h, 10.0, OPS)
        if t > 1.0:
            assert abs(z1 - 2.0) <= 1e-9 and abs(z0 - (3.0 + 2.0 * t)) <= 1e-9


def test_levant_is_consistent_on_a_parabola():
    # f = c t^2 / 2, c <= L, constant step h: it converges to the backward difference,
    # f'(t) - c h / 2, so its error is O(h)
    c, h, L = 4.0, 0.01, 10.0
    z0 = z1 = 0.0
    for k in range(1, 400):
        t = k * h
        z0, z1 = kernels.levant_step(z0, z1, 0.5 * c * t * t, h, L, OPS)
        if t > 2.0:
            assert abs(z1 - (c * t - 0.5 * c * h)) <= 1e-9


def test_levant_works_on_arrays_as_on_floats():
    rng = np.random.default_rng(5)
    z0, z1, f = rng.normal(size=(3, 50))
    L = np.full(50, 30.0)
    za0, za1 = kernels.levant_step(z0, z1, f, 0.008, L, kernels.ARRAY)
    for i in range(50):
        assert (za0[i], za1[i]) == kernels.levant_step(float(z0[i]), float(z1[i]),
                                                        float(f[i]), 0.008, 30.0, OPS)


def _run(obs, n=400, seed=6):
    rng = random.Random(seed)
    t, out = 0.0, []
    for k in range(n):
        t += 0.01 + rng.uniform(-0.003, 0.003)
        x = (math.sin(t) + rng.gauss(0.0, 1e-3), math.cos(t))
        out.append(obs.step(t, x, None if k == 0 else -math.sin(t)))
    return out


def test_the_default_is_the_difference_bit_for_bit():
    assert params.ObserverParams().derivative == 'difference'
    a = _run(NeuralObserver())
    b = _run(NeuralObserver(params.ObserverParams(derivative='difference', levant_L=3.0)))
    for ea, eb in zip(a, b):
        assert ea.ghat_ddot.tobytes() == eb.ghat_ddot.tobytes()
        assert ea.W.tobytes() == eb.W.tobytes()
    # levant changes only ghat'' (ghat, ghat' and W are the same bits)
    c = _run(NeuralObserver(params.ObserverParams(derivative='levant')))
    assert any(ea.ghat_ddot.tobytes() != ec.ghat_ddot.tobytes() for ea, ec in zip(a, c))
    for ea, ec in zip(a, c):
        assert ea.ghat_dot.tobytes() == ec.ghat_dot.tobytes()
        assert ea.W.tobytes() == ec.W.tobytes()


def test_the_checkpoint_holds_the_differentiator():
    p = params.ObserverParams(derivative='levant', levant_L=50.0)
    a = NeuralObserver(p)
    _run(a, 200)
    st = a.state()
    assert len(st['lz0']) == len(st['lz1']) == 6 and any(st['lz1'])
    b = NeuralObserver(p)
    b.load_state(st)
    rng = random.Random(7)
    t = st['t']
    for _ in range(50):
        t += 0.01 + rng.uniform(-0.003, 0.003)
        x, v = (math.sin(t), math.cos(t)), -math.sin(t)
        assert a.step(t, x, v).ghat_ddot.tobytes() == b.step(t, x, v).ghat_ddot.tobytes()
    with pytest.raises(ValueError, match="'lz1' needs 6 values"):
        b.load_state({'lz1': [0.0] * 5})


@pytest.mark.parametrize('name,value,rule', [
    ('levant.L', 0.0, 'finite and > 0'), ('levant.L', -1.0, 'finite and > 0'),
    ('levant.L', math.inf, 'finite and > 0'), ('levant.L', math.nan, 'finite and > 0'),
    ('derivative', 'savitzky', 'one of difference, levant')])
def test_bad_values_are_refused(name, value, rule):
    with pytest.raises(params.ParameterError) as err:
        params.observer_params({name: value}, '<test>')
    msg = str(err.value)
    assert f"'{name}'" in msg and rule in msg


def test_the_derivative_is_fixed_for_a_run_and_its_gain_is_live():
    obs = NeuralObserver(params.ObserverParams(derivative='levant'))
    with pytest.raises(params.ParameterError, match='derivative'):
        obs.change({'derivative': 'difference'})
    assert obs.change({'levant.L': 20.0}).levant_L == 20.0


def test_the_variant_file_selects_levant_over_the_design():
    root = pathlib.Path(__file__).resolve().parents[1]
    config = sorted(str(p) for p in (root / 'config').glob('*.yaml'))
    variants = root / 'config' / 'variants'
    files = config + [str(variants / 'measured_start_observer.yaml'),
                      str(variants / 'levant_derivative.yaml')]
    obs = params.observer_params(params.load(files, 'neural_observer'))
    assert (obs.derivative, obs.levant_L, obs.start, obs.eta) == ('levant', 100.0,
                                                                  'measured', 15.0)
    assert params.observer_params(params.load(config, 'neural_observer')).derivative == \
        'difference'
