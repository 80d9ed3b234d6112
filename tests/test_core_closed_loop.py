"""The paper's claims on its own settings: the thresholds of docs/metrics.md per mode.

Runs the real simulator (``ndsmc-sim --mode all`` on config/ with
config/variants/paper.yaml, the paper's exact configuration, 10 s) and reads back the
metrics.json files it wrote.
"""

import json
import pathlib

import numpy as np
import pytest

from ndsmc_core import cli, loop, metrics, params

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = sorted(str(p) for p in (ROOT / 'config').glob('*.yaml'))
PAPER = str(ROOT / 'config' / 'variants' / 'paper.yaml')


@pytest.fixture(scope='module')
def paper_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert cli.main(['--mode', 'all', '--params', *CONFIG, PAPER, '--out', str(out)]) == 0
    return {mode: json.loads((out / mode / 'metrics.json').read_text())
            for mode in params.MODES}


@pytest.mark.parametrize('mode,y_max', [('smc', 0.01), ('dsmc', 0.01), ('dsmc_ltro', 0.005)])
def test_output_converges(paper_runs, mode, y_max):
    m = paper_runs[mode]
    assert m['duration_s'] == 10.0 and m['samples'] == 1000
    assert m['y_tail_max'] <= y_max


@pytest.mark.parametrize('mode', params.MODES)
def test_sliding_variables_stay_in_band(paper_runs, mode):
    m = paper_runs[mode]
    assert m['s1_tail_max'] <= 0.02
    assert m['s2_tail_max'] <= 0.02
    # reached in finite time and stayed (before the tail starts)
    assert m['reach_time_s1'] is not None and m['reach_time_s1'] < 5.0
    assert m['reach_time_s2'] is not None and m['reach_time_s2'] < 5.0


def test_chattering(paper_runs):
    smc, dsmc, ltro = (paper_runs[m]['v_tail_tv'] for m in params.MODES)
    assert dsmc <= 60
    assert ltro <= 60
    assert smc >= 50 * dsmc


def test_defaults_equal_config_runs():
    """Without --params the simulator uses the defaults, which are config/."""
    a = loop.build(*cli.load_all([])).run(2.0)
    b = loop.build(*cli.load_all(CONFIG)).run(2.0)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_runs_are_deterministic_and_columns_complete():
    c, p, o, k = cli.load_all([])
    for mode in params.MODES:
        ctrl = params.ControllerParams(mode=mode)
        a = loop.build(c, p, o, ctrl).run(1.0)
        b = loop.build(c, p, o, ctrl).run(1.0)
        assert tuple(a) == loop.columns_for(mode)
        for col in a:
            np.testing.assert_array_equal(a[col], b[col])
        np.testing.assert_array_equal(a['t'], np.arange(100) * 0.01)
        # v is the Eq. 4 feedback of u with the measured state
        np.testing.assert_allclose(a['v'], -5.0 * a['x1'] - 2.0 * a['x2'] + a['u'], atol=1e-12)
    assert {'X1hat0', 'X2hat1'} <= set(loop.build(c, p, o, params.ControllerParams(
        mode='dsmc_ltro')).run(0.1))


def test_ltro_metrics_use_the_ltro():
    c, p, o, _ = cli.load_all([])
    sig = loop.build(c, p, o, params.ControllerParams(mode='dsmc_ltro')).run(10.0)
    m = metrics.compute_metrics(sig, 'dsmc_ltro')
    tail = sig['t'] >= 5.0
    err = np.maximum(np.abs(sig['x1'] - sig['X1hat0']), np.abs(sig['x2'] - sig['X2hat0']))
    assert m['obs_err_tail_max'] == pytest.approx(np.max(err[tail]))
    e = np.r_[(sig['g1'] - (sig['X1hat1'] - sig['x2']))[tail],
              (sig['g2'] - (sig['X2hat1'] - sig['v']))[tail]]
    assert m['ghat_err_tail_rms'] == pytest.approx(np.sqrt(np.mean(e ** 2)))


@pytest.mark.parametrize('mode,y_max', [('smc', 0.01), ('dsmc', 0.01)])
def test_laws_with_perfect_knowledge(mode, y_max):
    """With the oracle (xhat = x, ghat = g) the laws alone meet the thresholds."""
    from ndsmc_core import observer
    c, p, o, _ = cli.load_all([])
    cl = loop.build(c, p, o, params.ControllerParams(mode=mode))
    cl.observer = observer.OracleObserver(cl.plant)
    m = metrics.compute_metrics(cl.run(10.0), mode)
    assert m['y_tail_max'] <= y_max / 5
    assert m['s1_tail_max'] <= 0.02 and m['s2_tail_max'] <= 0.02
    assert m['obs_err_tail_max'] == 0.0 and m['ghat_err_tail_rms'] == 0.0
