"""compute_metrics against the definitions of docs/metrics.md on hand-made signals."""

import json
import math
import re
import pathlib

import numpy as np
import pytest

from ndsmc_core import metrics

ROOT = pathlib.Path(__file__).resolve().parent.parent


def signals(n=1000, dt=0.01):
    t = np.arange(n) * dt
    x1 = np.exp(-t)
    s = np.where(t < 3.0, 1.0, 0.01)
    v = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return {'t': t, 'x1': x1, 'x2': -x1, 'x1hat': x1 + 0.001, 'x2hat': -x1 - 0.002,
            's1': s, 's2': -s, 'u': 0.5 * v, 'v': v, 'g1': np.ones(n), 'g2': np.zeros(n),
            'g1hat': np.ones(n) + 0.1, 'g2hat': np.full(n, -0.1)}


def test_keys_are_exactly_the_contract():
    text = ROOT / 'docs' / 'metrics.md'
    table = text.read_text().split('## Thresholds')[0]
    keys = []
    for cell in re.findall(r'^\| (`[^|]+`) \|', table, flags=re.M):
        keys += re.findall(r'`([a-z0-9_]+)`', cell)
    assert set(keys) == set(metrics.KEYS) and len(keys) == len(metrics.KEYS)
    m = metrics.compute_metrics(signals(), 'dsmc')
    assert tuple(m) == metrics.KEYS


def test_definitions():
    sig = signals()
    m = metrics.compute_metrics(sig, 'smc')
    assert m['mode'] == 'smc' and m['samples'] == 1000
    assert m['duration_s'] == pytest.approx(10.0)
    assert m['y_tail_max'] == pytest.approx(math.exp(-5.0))
    assert m['y_iae'] == pytest.approx(np.sum(np.exp(-np.arange(1000) * 0.01)) * 0.01)
    assert m['s1_tail_max'] == pytest.approx(0.01) and m['s2_tail_max'] == pytest.approx(0.01)
    assert m['reach_time_s1'] == pytest.approx(3.0) and m['reach_time_s2'] == pytest.approx(3.0)
    assert m['v_tail_tv'] == pytest.approx(2.0 * 499) and m['u_tail_tv'] == pytest.approx(499)
    assert m['v_max_abs'] == 1.0
    assert m['obs_err_tail_max'] == pytest.approx(0.002)
    assert m['ghat_err_tail_rms'] == pytest.approx(0.1)
    for k in ('loop_latency_ms_p50', 'loop_latency_ms_p99', 'loop_latency_ms_max',
              'period_jitter_ms_p99', 'deadline_misses', 'messages_expected',
              'messages_recorded'):
        assert m[k] is None
    json.dumps(m, allow_nan=False)


def test_tail_and_duration_arguments_and_missing_columns():
    sig = signals()
    del sig['g1'], sig['g2']
    m = metrics.compute_metrics(sig, 'dsmc', duration=12.0, t_tail=8.0,
                                messages_expected=10, messages_recorded=9)
    assert m['duration_s'] == 12.0
    assert m['y_tail_max'] == pytest.approx(math.exp(-8.0))
    assert m['ghat_err_tail_rms'] is None
    assert (m['messages_expected'], m['messages_recorded']) == (10, 9)


def test_never_reached_and_non_finite_are_null():
    sig = signals()
    sig['s1'] = sig['s1'].copy()
    sig['s1'][-1] = 1.0
    sig['x1'] = sig['x1'].copy()
    sig['x1'][-1] = math.nan
    m = metrics.compute_metrics(sig, 'dsmc')
    assert m['reach_time_s1'] is None
    assert m['y_tail_max'] is None and m['y_iae'] is None
    json.dumps(m, allow_nan=False)


def test_ltro_uses_ltro_columns():
    sig = signals()
    n = sig['t'].size
    sig.update({'X1hat0': sig['x1'] + 0.003, 'X2hat0': sig['x2'],
                'X1hat1': sig['x2'] + sig['g1'] - 0.2, 'X2hat1': sig['v'] + sig['g2'] + 0.2,
                'X1hat2': np.zeros(n)})
    m = metrics.compute_metrics(sig, 'dsmc_ltro')
    assert m['obs_err_tail_max'] == pytest.approx(0.003)
    assert m['ghat_err_tail_rms'] == pytest.approx(0.2)


def test_timing_metrics():
    dt = 0.01
    n = 100
    t = np.arange(n) * dt
    pub = 1000.0 + t + np.where(np.arange(n) == 50, 0.004, 0.0)
    arr = pub + 0.002
    arr[10] = math.nan            # never arrived
    arr[20] = pub[21] + 0.001     # arrived after the next state: deadline miss
    m = metrics.compute_metrics({'t': t, 'x1': np.zeros(n), 's1': np.zeros(n),
                                 's2': np.zeros(n), 'u': np.zeros(n), 'v': np.zeros(n)},
                                'dsmc', timing={'t': t, 'state_pub_wall': pub,
                                                'command_arrival_wall': arr, 'dt': dt})
    assert m['loop_latency_ms_p50'] == pytest.approx(2.0)
    assert m['loop_latency_ms_max'] == pytest.approx(11.0)
    assert m['deadline_misses'] == 2
    assert m['period_jitter_ms_p99'] == pytest.approx(4.0, abs=0.1)
    json.dumps(m, allow_nan=False)


# --------------------------------------------------------------- true surfaces (issue 9)

def _paper_run(mode):
    """The paper observer configuration (config/variants/paper.yaml)."""
    from ndsmc_core import loop, params
    ctrl = params.ControllerParams(mode=mode)
    obs = params.paper_params('neural_observer', params.ObserverParams())
    sig = loop.build(params.CommonParams(), params.PlantParams(), obs, ctrl).run(10.0)
    return sig, metrics.compute_metrics(sig, mode, duration=10.0,
                                        gains=metrics.surface_gains(ctrl))


@pytest.mark.parametrize('mode,s1,s2', [('smc', '0.0099', '0.086'), ('dsmc', '0.061', '0.89'),
                                        ('dsmc_ltro', '0.015', '0.66')])
def test_true_surfaces_reproduce_the_documented_values(mode, s1, s2):
    """The tail maxima of the true surfaces in docs/metrics.md and the README, as printed.

    The loop's arithmetic is machine-independent (test_core_reproducible.py), so the run
    gives the same bits everywhere and the check is exact at the printed two digits; no
    tolerance would help otherwise: the sign functions make a last-bit difference a
    different chattering record, which moved these maxima by 5 %.
    """
    _, m = _paper_run(mode)
    assert (f"{m['s1_true_tail_max']:.2g}", f"{m['s2_true_tail_max']:.2g}") == (s1, s2)


def test_true_surfaces_fail_where_the_controller_surfaces_cannot():
    """SMC's own s2 follows the reaching law exactly; the true s2 sees the plant."""
    _, m = _paper_run('smc')
    assert m['s2_tail_max'] <= 0.0026          # ~ h2 dt, whatever the plant does
    assert m['s2_true_tail_max'] > 0.02        # the paper's band is exceeded


def test_true_surfaces_follow_the_definition():
    """By hand on a synthetic record: s1 = k1 x1 + k2 x1' + k3 x1'', s2 = lam (x2 - xd2, ..)."""
    t = np.arange(0, 2.0, 0.01)
    x1, x2 = 0.1 * np.sin(t), 0.1 * np.cos(t)
    g1, g2 = 0.2 * t, np.zeros_like(t)
    v = np.ones_like(t)
    xd2, xd2d = 0.5 * x2, np.zeros_like(t)
    sig = dict(t=t, x1=x1, x2=x2, g1=g1, g2=g2, v=v, xd2=xd2, xd2_dot=xd2d, s1=t * 0,
               s2=t * 0, u=v)
    m = metrics.compute_metrics(sig, 'dsmc', gains={'k': (10.0, 1.0, 0.1), 'lam': (10, 1)})
    tail = t >= 1.0
    s1 = 10 * x1 + (x2 + g1) + 0.1 * (v + g2 + 0.2)
    s2 = 10 * (x2 - xd2) + (v + g2 - xd2d)
    assert m['s1_true_tail_max'] == pytest.approx(np.max(np.abs(s1[tail])), rel=1e-9)
    assert m['s2_true_tail_max'] == pytest.approx(np.max(np.abs(s2[tail])), rel=1e-9)
    # without the gains or the ground truth: null
    assert metrics.compute_metrics(sig, 'dsmc')['s1_true_tail_max'] is None
    no_truth = {k: v for k, v in sig.items() if k != 'g1'}
    assert metrics.compute_metrics(no_truth, 'dsmc', gains={'k': (10, 1, .1), 'lam': (10, 1)}
                                   )['s2_true_tail_max'] is None


@pytest.mark.parametrize('mode', ['smc', 'dsmc_ltro'])
def test_runs_along_the_last_axis_equal_one_run_at_a_time(mode):
    """(N, samples) columns: each row's metrics are those of the row alone, to the bit."""
    rng = np.random.default_rng(7)
    base = signals(n=400)
    n_runs = 5
    runs = []
    for i in range(n_runs):
        sig = {k: (v if k == 't' else
                   v + (0.005 if k in ('s1', 's2') else 0.05) * rng.standard_normal(v.size))
               for k, v in base.items()}
        sig.update({'xd2': rng.standard_normal(400), 'xd2_dot': rng.standard_normal(400),
                    'X1hat0': sig['x1hat'], 'X2hat0': sig['x2hat'],
                    'X1hat1': sig['x2'] + sig['g1hat'], 'X2hat1': sig['v'] + sig['g2hat']})
        if i == 3:      # a row whose s1 is out at the end: reach_time NaN there only
            sig['s1'][-1] = 1.0
        runs.append(sig)
    k = rng.uniform(1.0, 3.0, (n_runs, 3 if mode != 'smc' else 2))
    lam = rng.uniform(1.0, 3.0, (n_runs, 2 if mode != 'smc' else 1))
    stacked = {c: (base['t'] if c == 't' else np.stack([r[c] for r in runs]))
               for c in runs[0]}
    many = metrics.compute_metrics(stacked, mode, duration=4.0,
                                   gains={'k': k, 'lam': lam})
    assert many['mode'] == mode and many['loop_latency_ms_p50'] is None
    for i, sig in enumerate(runs):
        one = metrics.compute_metrics(sig, mode, duration=4.0,
                                      gains={'k': k[i], 'lam': lam[i]})
        for key in metrics.OFFLINE_KEYS:
            want = math.nan if one[key] is None else one[key]
            np.testing.assert_array_equal(many[key][i], want, err_msg=f'run {i} {key}')
    reach = many['reach_time_s1']
    assert np.isnan(reach[3]) and np.isfinite(np.delete(reach, 3)).all()
