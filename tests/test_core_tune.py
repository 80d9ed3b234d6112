"""ndsmc-tune: differential evolution over the batch engine, its outputs and its refusals."""

import json
import pathlib

import numpy as np
import pytest

from ndsmc_analysis import tune
from ndsmc_core import params

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = [str(ROOT / 'config' / f'{n}.yaml')
          for n in ('common', 'plant_sim', 'neural_observer', 'controller')]
ARGS = ['--mode', 'dsmc', '--params', *CONFIG, '--x0-grid', '-2:2:3', '--duration', '3',
        '--tune', 'h1,h2,eta', '--budget', '45', '--progress', 'never']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp('tune') / 'a'
    assert tune.main(ARGS + ['--seed', '3', '--out', str(out)]) == 0
    return out


def test_the_result_is_never_worse_than_the_start_and_is_reported(tuned):
    s = json.loads((tuned / 'summary.json').read_text())
    assert s['objective']['after'] <= s['objective']['before']
    assert s['evaluations'] == 45 and s['runs_per_candidate'] == 9
    assert set(s['tuned']) == {'h1', 'h2', 'eta'}
    for key in ('converged_share', 'y_tail_median', 'y_tail_worst', 'v_tail_tv_worst'):
        assert key in s['before'] and key in s['after']
    # the objective as documented, from the reported numbers
    a = s['after']
    assert s['objective']['after'] == pytest.approx(
        a['y_tail_worst'] + tune.W_TV * a['v_tail_tv_worst'], rel=1e-12)
    for v in s['tuned'].values():
        assert v['bounds'][0] <= v['after'] <= v['bounds'][1]
    rows = (tuned / 'history.csv').read_text().splitlines()
    assert rows[0].split(',')[:3] == ['generation', 'evaluations', 'best_J']
    assert len(rows) == 1 + 2       # two generations after the initial population
    for name in ('convergence_before.png', 'convergence_after.png'):
        assert (tuned / name).stat().st_size > 1000


def test_best_yaml_and_the_params_dir_are_parameter_files_of_the_tuned_values(tuned):
    s = json.loads((tuned / 'summary.json').read_text())
    ctrl = params.controller_params(params.load(CONFIG + [str(tuned / 'best.yaml')],
                                                'controller'), 'best.yaml')
    assert ctrl.h1 == s['tuned']['h1']['after'] and ctrl.h2 == s['tuned']['h2']['after']
    d = tuned / 'params'
    files = [str(d / f'{n}.yaml') for n in ('common', 'plant_sim', 'neural_observer',
                                            'controller')]
    obs = params.observer_params(params.load(files, 'neural_observer'), 'params/')
    assert obs.eta == s['tuned']['eta']['after']
    base = params.observer_params(params.load(CONFIG, 'neural_observer'), 'config')
    assert obs.rho == base.rho                  # what was not tuned is the start's
    for node in ('plant_sim', 'neural_observer', 'controller'):
        params.validate_node(node, params.load(files, node), 'params/')


def test_the_same_seed_gives_the_same_result(tuned, tmp_path):
    out = tmp_path / 'b'
    assert tune.main(ARGS + ['--seed', '3', '--out', str(out)]) == 0
    assert (out / 'best.yaml').read_text() == (tuned / 'best.yaml').read_text()
    assert (out / 'history.csv').read_text() == (tuned / 'history.csv').read_text()


@pytest.mark.parametrize('extra, message', [
    (['--tune', 'nope'], "unknown parameter 'nope'"),
    (['--tune', 'x0'], "only the neural_observer's and the controller's gains"),
    (['--tune', 'mode'], 'expected a live gain'),
    (['--tune', 'h1,h1'], 'named twice'),
    (['--budget', '5'], 'less than two generations'),
    (['--x0-grid', '2:-2:3'], 'LO <= HI'),
    (['--plant', 'nope'], "unknown plant model 'nope'"),
    (['--duration', '-1'], "'duration'"),
])
def test_a_bad_option_exits_2_with_the_reason_and_writes_nothing(extra, message, tmp_path,
                                                                 capsys):
    out = tmp_path / 'out'
    assert tune.main(ARGS + extra + ['--out', str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_candidate_with_a_diverged_run_scores_the_penalty_plus_the_diverged_share():
    # x0 = [40, 40] overflows every mode; [0.3, -0.7] converges
    prob = tune.Problem('dsmc', CONFIG, None, '-2:2:3', ['h1'], 2.0)
    assert len(prob.x0s) == 9 and prob.start.tolist() == [2.0]
    prob.x0s = [(40.0, 40.0), (0.3, -0.7)]
    r = prob.evaluate(np.log10(prob.start)[:, None])
    assert r['J'][0] == tune.J_DIVERGED + 0.5
    assert np.isnan(r['y_tail_max'][0, 0]) and np.isfinite(r['y_tail_max'][0, 1])
