"""The closed loop on the real node graph: plant_sim, neural_observer and controller in
separate processes over DDS, started by scripts/run_loop.sh, recorded into a bag.

- For each mode a 10 s lockstep run with the paper's exact configuration
  (config/variants/paper.yaml) meets the paper's thresholds of docs/metrics.md, its
  recorded signals equal ndsmc-sim's for the same parameter files to 1e-9, and its bag
  holds what the committed reference bag holds (tests/test_reference_bags.py).
- A real-time run (the `make run` default: dsmc, 10 s) converges too.
"""

import numpy as np
import pytest

import graph_util
import rosgraph
from ndsmc_core.params import MODES
from test_reference_bags import assert_records_the_reference_bag

pytestmark = [pytest.mark.graph, pytest.mark.slow]

THRESHOLDS = {  # metrics.md, paper settings
    'smc': {'y_tail_max': 0.01, 's1_tail_max': 0.02, 's2_tail_max': 0.02},
    'dsmc': {'y_tail_max': 0.01, 's1_tail_max': 0.02, 's2_tail_max': 0.02, 'v_tail_tv': 60},
    'dsmc_ltro': {'y_tail_max': 0.005, 's1_tail_max': 0.02, 's2_tail_max': 0.02,
                  'v_tail_tv': 60},
}


@pytest.fixture(scope='module')
def lockstep_runs(tmp_path_factory):
    """One recorded 10 s lockstep run per mode, the paper's configuration.

    mode -> (CompletedProcess, bag dir).
    """
    bags = tmp_path_factory.mktemp('bags')
    runs = {}
    for mode in MODES:
        with rosgraph.domain_id() as did:
            res = graph_util.run_loop(did, bags, f'{mode}_lockstep', '--mode', mode,
                                      '--duration', '10', '--timing', 'lockstep',
                                      '--params', str(graph_util.PAPER))
        runs[mode] = (res, bags / f'{mode}_lockstep')
    return runs


@pytest.mark.parametrize('mode', MODES)
def test_lockstep_run_completes_and_meets_metrics(lockstep_runs, mode):
    res, bag = lockstep_runs[mode]
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    assert 'died' not in res.stderr
    m = graph_util.metrics(bag)
    assert m['mode'] == mode
    assert m['samples'] == 1000
    assert m['messages_recorded'] == m['messages_expected']
    assert m['deadline_misses'] == 0          # lockstep waits for every command
    for key, bound in THRESHOLDS[mode].items():
        assert m[key] <= bound, (key, m[key], bound)
    # run_loop prints the run's metrics and where the outputs are
    assert 'y_tail_max' in res.stdout and str(bag) in res.stdout


def test_smc_chatters_against_dsmc(lockstep_runs):
    tv = {mode: graph_util.metrics(lockstep_runs[mode][1])['v_tail_tv']
          for mode in ('smc', 'dsmc')}
    assert tv['smc'] >= 50 * tv['dsmc'], tv


@pytest.mark.parametrize('mode', MODES)
def test_lockstep_signals_equal_offline_simulation(lockstep_runs, mode, tmp_path):
    res, bag = lockstep_runs[mode]
    assert res.returncode == 0, res.stderr[-4000:]
    graph = graph_util.read_signals(bag)
    offline = graph_util.offline_samples(mode, tmp_path / 'sim',
                                         extra_params=[graph_util.PAPER])
    assert len(graph['t']) == len(offline['t']) == 1000
    common = [c for c in offline if c in graph]
    # every signal the graph carries: state, truth, estimate, weights, controller
    for c in ('t', 'x1', 'x2', 'g1', 'g2', 'x1hat', 'x2hat', 'g1hat', 'g2hat', 'W11',
              'W23', 'u', 'udot', 'v', 's1', 's2', 'xd2', 'xd2_dot', 'xd2_ddot'):
        assert c in common, c
    if mode == 'dsmc_ltro':
        assert 'X1hat0' in common and 'X2hat1' in common
    for c in common:
        np.testing.assert_allclose(graph[c], offline[c], rtol=0, atol=1e-9, err_msg=c)


@pytest.mark.parametrize('mode', MODES)
def test_current_code_records_the_reference_bag(lockstep_runs, mode):
    res, bag = lockstep_runs[mode]
    assert res.returncode == 0, res.stderr[-4000:]
    assert_records_the_reference_bag(bag, mode)


def test_composed_lockstep_run_equals_offline_simulation(tmp_path):
    """--composed: the three loop nodes in one process and one executor, same results."""
    bags = tmp_path / 'bags'
    with rosgraph.domain_id() as did:
        res = graph_util.run_loop(did, bags, 'composed', '--mode', 'dsmc', '--duration', '3',
                                  '--timing', 'lockstep', '--composed')
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    logs = bags / 'composed.logs'
    assert (logs / 'composed.log').exists()
    assert not any((logs / f'{n}.log').exists()
                   for n in ('plant_sim', 'neural_observer', 'controller'))
    log = (logs / 'composed.log').read_text()
    for node in ('plant_sim', 'neural_observer', 'controller'):
        assert f'[{node}]' in log, node          # each node ran, under its own name
    graph = graph_util.read_signals(bags / 'composed')
    offline = graph_util.offline_samples('dsmc', tmp_path / 'sim', duration=3)
    assert len(graph['t']) == len(offline['t']) == 300
    for c in ('x1', 'x2', 'x1hat', 'g1hat', 'W11', 'u', 'v', 's1', 's2'):
        np.testing.assert_allclose(graph[c], offline[c], rtol=0, atol=1e-9, err_msg=c)


def test_a_plugin_plant_on_the_graph_equals_ndsmc_sim(tmp_path):
    """A plant from a module only PYTHONPATH names: plant_sim loads it and declares its own
    parameter (plant.stiffness, set by -p), lockstep == sim."""
    import os
    import subprocess

    from test_core_plants import PLUGIN
    plug = tmp_path / 'plug'
    plug.mkdir()
    (plug / 'levitator.py').write_text(PLUGIN)
    path = os.pathsep.join([str(plug)] + [p for p in os.environ.get('PYTHONPATH', '')
                                          .split(os.pathsep) if p])
    model = 'levitator:Levitator'
    bags = tmp_path / 'bags'
    with rosgraph.domain_id() as did:
        res = graph_util.run_loop(did, bags, 'plugin', '--mode', 'dsmc', '--duration', '3',
                                  '--timing', 'lockstep', '--param',
                                  f'plant_sim:model:={model}', '--param',
                                  'plant_sim:plant.stiffness:=1.5',
                                  extra_env={'PYTHONPATH': path})
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    graph = graph_util.read_signals(bags / 'plugin')
    pf = tmp_path / 'model.yaml'
    pf.write_text(f'plant_sim:\n  ros__parameters:\n    model: "{model}"\n'
                  '    plant: {stiffness: 1.5}\n')
    subprocess.run(['ndsmc-sim', '--mode', 'dsmc', '--params',
                    *map(str, graph_util.PARAM_FILES), str(pf), '--duration', '3', '--out',
                    str(tmp_path / 'sim')], check=True, capture_output=True, text=True,
                   timeout=120, env=dict(os.environ, PYTHONPATH=path))
    data = np.genfromtxt(tmp_path / 'sim' / 'samples.csv', delimiter=',', names=True)
    assert len(graph['t']) == data['t'].size == 300
    for c in ('x1', 'x2', 'g1', 'g2', 'x1hat', 'g1hat', 'W11', 'u', 'v', 's1', 's2'):
        np.testing.assert_allclose(graph[c], data[c], rtol=0, atol=1e-9, err_msg=c)
    # the plant's g2 at step 0 is that of stiffness 1.5, not of the default 2.0
    x1, x2, t = data['x1'][0], data['x2'][0], data['t'][0]
    assert graph['g2'][0] == pytest.approx(1.5 * x1 - 0.3 * x2 * abs(x2) + 0.4 * np.sin(3 * t),
                                           abs=1e-12)
