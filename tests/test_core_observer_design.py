"""The observer design beyond the paper (docs/method.md) and the paper's, side by side.

The design (config/variants/measured_start_observer.yaml) starts the neural observer
from the first measured state (start = measured) with eta = 15, rho = 10. It must make
the neural DSMC converge from every initial state of the 11 x 11 square [-2.5, 2.5]^2
on both plant models, and regulate at least as tightly as DSMC-LTRO (median and worst
y_tail_max). The paper's configuration (the defaults: xhat(0) = 0, eta = 2, rho = 3)
must still meet the paper thresholds of docs/metrics.md on the paper's initial state.
The design is not the default: it diverged in the real-time graph with the jittered
hardware stand-in (tests/test_graph_hardware.py), see docs/method.md. Runs through the
batch engine, which tests/test_core_batch.py pins to the scalar loop.
"""

import json
import pathlib

import numpy as np
import pytest

from ndsmc_core import batch, cli, params

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = sorted(str(p) for p in (ROOT / 'config').glob('*.yaml'))
DESIGN = str(ROOT / 'config' / 'variants' / 'measured_start_observer.yaml')
GRID = np.linspace(-2.5, 2.5, 11)
X0 = [(float(a), float(b)) for a in GRID for b in GRID]


def _grid(mode, model, obs):
    plants = [params.PlantParams(model=model, x0=x) for x in X0]
    n = len(plants)
    res = batch.simulate(batch.members(plants, [obs] * n,
                                       [params.ControllerParams(mode=mode)] * n), 10.0)
    return res


def _design():
    return params.observer_params(params.load(CONFIG + [DESIGN], 'neural_observer'))


@pytest.fixture(scope='module', params=params.PAPER_MODELS)
def grids(request):
    model = request.param
    return model, {mode: _grid(mode, model, _design()) for mode in params.MODES}


def test_the_design_is_one_file_away_and_the_defaults_are_the_paper():
    o = _design()
    assert (o.start, o.eta, o.rho) == ('measured', 15.0, 10.0)
    assert o.law == 'lyapunov' and o.Q == (20.0, 30.0)
    d = params.ObserverParams()
    assert (d.start, d.eta, d.rho, d.xhat0) == ('fixed', 2.0, 3.0, (0.0, 0.0))
    assert params.observer_params(params.load(CONFIG, 'neural_observer')) == d


def test_neural_dsmc_converges_on_the_whole_square(grids):
    model, res = grids
    r = res['dsmc']
    assert not r.diverged.any(), [X0[i] for i in np.flatnonzero(r.diverged)]
    y = r.metrics['y_tail_max']
    bad = [(X0[i], float(y[i])) for i in np.flatnonzero(~(y <= 0.01))]
    assert not bad, (model, bad)


def test_neural_dsmc_is_at_least_as_tight_as_dsmc_ltro(grids):
    model, res = grids
    y = res['dsmc'].metrics['y_tail_max']
    y_ltro = res['dsmc_ltro'].metrics['y_tail_max']
    assert not res['dsmc_ltro'].diverged.any()
    assert np.median(y) <= np.median(y_ltro), (model, np.median(y), np.median(y_ltro))
    assert np.max(y) <= np.max(y_ltro), (model, np.max(y), np.max(y_ltro))


def test_smc_with_the_design_converges_on_the_whole_square(grids):
    model, res = grids
    r = res['smc']
    assert not r.diverged.any() and np.all(r.metrics['y_tail_max'] <= 0.01), model


def test_dsmc_chattering_stays_within_the_paper_bound(grids):
    """The design does not buy its tightness with chattering (v_tail_tv <= 60)."""
    model, res = grids
    assert np.max(res['dsmc'].metrics['v_tail_tv']) <= 60, model


def test_the_paper_configuration_fails_on_the_square():
    """What the design fixes (issue 9): without the ghat'' bound the paper observer
    diverges from part of the square; with the default bound it diverges from none but
    still misses y_tail <= 0.01 from part of it."""
    r = _grid('dsmc', 'improved', params.ObserverParams(ghat_ddot_max=0.0))
    assert r.diverged.sum() >= 20
    assert r.diverged[X0.index((2.5, -2.5))]
    r = _grid('dsmc', 'improved', params.ObserverParams())
    assert not r.diverged.any()
    assert np.sum(~(r.metrics['y_tail_max'] <= 0.01)) >= 10


@pytest.fixture(scope='module')
def paper_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('paper')
    assert cli.main(['--mode', 'all', '--params', *CONFIG, '--out', str(out)]) == 0
    return {mode: json.loads((out / mode / 'metrics.json').read_text())
            for mode in params.MODES}


@pytest.mark.parametrize('mode,y_max', [('smc', 0.01), ('dsmc', 0.01), ('dsmc_ltro', 0.005)])
def test_paper_configuration_meets_the_paper_thresholds(paper_runs, mode, y_max):
    m = paper_runs[mode]
    assert m['y_tail_max'] <= y_max
    assert m['s1_tail_max'] <= 0.02 and m['s2_tail_max'] <= 0.02
    assert m['reach_time_s1'] is not None and m['reach_time_s1'] < 5.0
    assert m['reach_time_s2'] is not None and m['reach_time_s2'] < 5.0


def test_paper_configuration_chattering(paper_runs):
    smc, dsmc, ltro = (paper_runs[m]['v_tail_tv'] for m in params.MODES)
    assert dsmc <= 60 and ltro <= 60 and smc >= 50 * dsmc


@pytest.mark.parametrize('mode,y_max', [('smc', 0.01), ('dsmc', 0.01)])
def test_the_design_meets_the_paper_thresholds_too(tmp_path, mode, y_max):
    assert cli.main(['--mode', mode, '--params', *CONFIG, DESIGN, '--out', str(tmp_path)]) == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['y_tail_max'] <= y_max
    assert m['s1_tail_max'] <= 0.02 and m['s2_tail_max'] <= 0.02
    if mode == 'dsmc':
        assert m['v_tail_tv'] <= 60
