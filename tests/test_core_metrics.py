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
