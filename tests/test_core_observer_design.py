"""The default observer design (docs/method.md) and the paper's configuration, side by side.

The default starts the neural observer from the first measured state (start = measured)
with eta = 10, rho = 10. It must make the neural DSMC converge from every initial state
of the 11 x 11 square [-2.5, 2.5]^2 on both plant models, and regulate at least as
tightly as DSMC-LTRO (median y_tail_max). The paper's configuration
(config/variants/paper.yaml: xhat(0) = 0, eta = 2, rho = 3) must still meet the paper
thresholds of docs/metrics.md on the paper's initial state, and fails on the square
(what the design fixes). Runs through the batch engine, which tests/test_core_batch.py
pins to the scalar loop.
"""

import dataclasses
import json
import pathlib

import numpy as np
import pytest

from ndsmc_core import batch, cli, params

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = sorted(str(p) for p in (ROOT / 'config').glob('*.yaml'))
PAPER = str(ROOT / 'config' / 'variants' / 'paper.yaml')
TIGHTER = str(ROOT / 'config' / 'variants' / 'measured_start_observer.yaml')
GRID = np.linspace(-2.5, 2.5, 11)
X0 = [(float(a), float(b)) for a in GRID for b in GRID]


def _grid(mode, model, obs):
    plants = [params.PlantParams(model=model, x0=x) for x in X0]
    n = len(plants)
    res = batch.simulate(batch.members(plants, [obs] * n,
                                       [params.ControllerParams(mode=mode)] * n), 10.0)
    return res


def _design(*variant):
    return params.observer_params(params.load(CONFIG + list(variant), 'neural_observer'))


def _paper(**over):
    obs = params.observer_params(params.load(CONFIG + [PAPER], 'neural_observer'))
    return dataclasses.replace(obs, **over)


@pytest.fixture(scope='module', params=[(m, v) for v in ((), (TIGHTER,))
                                        for m in params.PAPER_MODELS],
                ids=lambda p: p[0] + ('-tighter' if p[1] else ''))
def grids(request):
    model, variant = request.param
    return model, {mode: _grid(mode, model, _design(*variant)) for mode in params.MODES}, \
        bool(variant)


def test_the_default_is_the_design_and_the_paper_one_file_away():
    o = _design()
    assert o == params.ObserverParams()
    assert (o.start, o.eta, o.rho) == ('measured', 10.0, 10.0)
    assert o.law == 'lyapunov' and o.Q == (20.0, 30.0)
    p = _paper()
    assert (p.start, p.eta, p.rho, p.xhat0) == ('fixed', 2.0, 3.0, (0.0, 0.0))
    assert p == params.paper_params('neural_observer', params.ObserverParams())
    paper = params.load(CONFIG + [PAPER], 'neural_observer')
    assert paper['no_echo_latency_s'] == 0.0
    assert params.load(CONFIG, 'neural_observer').get('no_echo_latency_s', 0.01) == 0.01


def test_neural_dsmc_converges_on_the_whole_square(grids):
    model, res, _tighter = grids
    r = res['dsmc']
    assert not r.diverged.any(), [X0[i] for i in np.flatnonzero(r.diverged)]
    y = r.metrics['y_tail_max']
    bad = [(X0[i], float(y[i])) for i in np.flatnonzero(~(y <= 0.01))]
    assert not bad, (model, bad)


def test_neural_dsmc_is_at_least_as_tight_as_dsmc_ltro(grids):
    """The median y_tail on the square; the tighter variant's worst one too."""
    model, res, tighter = grids
    y = res['dsmc'].metrics['y_tail_max']
    y_ltro = res['dsmc_ltro'].metrics['y_tail_max']
    assert not res['dsmc_ltro'].diverged.any()
    assert np.median(y) <= np.median(y_ltro), (model, np.median(y), np.median(y_ltro))
    if tighter:
        assert np.max(y) <= np.max(y_ltro), (model, np.max(y), np.max(y_ltro))


def test_smc_with_the_design_converges_on_the_whole_square(grids):
    model, res, _tighter = grids
    r = res['smc']
    assert not r.diverged.any() and np.all(r.metrics['y_tail_max'] <= 0.01), model


def test_dsmc_chattering_stays_within_the_paper_bound(grids):
    """The design does not buy its tightness with chattering (v_tail_tv <= 60)."""
    model, res, _tighter = grids
    assert np.max(res['dsmc'].metrics['v_tail_tv']) <= 60, model


def test_the_paper_configuration_fails_on_the_square():
    """What the design fixes (issue 9): without the ghat'' bound the paper observer
    diverges from part of the square; with the default bound it diverges from none but
    still misses y_tail <= 0.01 from part of it."""
    r = _grid('dsmc', 'improved', _paper(ghat_ddot_max=0.0))
    assert r.diverged.sum() >= 20
    assert r.diverged[X0.index((2.5, -2.5))]
    r = _grid('dsmc', 'improved', _paper())
    assert not r.diverged.any()
    assert np.sum(~(r.metrics['y_tail_max'] <= 0.01)) >= 10


@pytest.fixture(scope='module')
def paper_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('paper')
    assert cli.main(['--mode', 'all', '--params', *CONFIG, PAPER, '--out', str(out)]) == 0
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


@pytest.mark.parametrize('variant', [(), (TIGHTER,)], ids=['default', 'tighter'])
@pytest.mark.parametrize('mode,y_max', [('smc', 0.01), ('dsmc', 0.01)])
def test_the_design_meets_the_paper_thresholds_too(tmp_path, mode, y_max, variant):
    assert cli.main(['--mode', mode, '--params', *CONFIG, *variant,
                     '--out', str(tmp_path)]) == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['y_tail_max'] <= y_max
    assert m['s1_tail_max'] <= 0.02 and m['s2_tail_max'] <= 0.02
    if mode == 'dsmc':
        assert m['v_tail_tv'] <= 60
