"""Scenario files and the real-time simulated graph (ndsmc_core.scenario, simgraph).

The runs are the nodes' own runners under simulated timing: deterministic by seed, so
each fault class is replayed exactly, and every invariant is checked on a run that
can break it (finite values, |v| <= v_max, commands still coming at the end,
re-convergence after the fault). Bad scenario entries are refused naming the file, the
key, the value and what was expected.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ndsmc_core import cli, params, scenario, simgraph

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / 'config' / 'scenarios' / 'faults.yaml'
TIMING = {'sample_jitter_s': 0.003, 'command_latency_s': [0.002, 0.008],
          'late': {'p': 0.05, 'extra_s': [0.02, 0.06]}}
V_MAX = params.ControllerParams().v_max


#: The paper's configuration (config/variants/paper.yaml): observer and its settings.
PAPER_OBSERVER = params.paper_params('neural_observer', params.ObserverParams())
PAPER_SETTINGS = {'neural_observer': {
    k: v for k, v in params.paper_overlay()['neural_observer'].items()
    if k in {s.name for s in params.GRAPH_SPECS['neural_observer']}}}


def _run(faults, seed=1, duration=12.0, mode='dsmc', timing=TIMING, paper=False):
    sc = scenario.parse({'mode': mode, 'duration': duration, 'seed': seed,
                         'timing': timing, 'faults': faults})
    res = simgraph.run_scenario(sc, controller=params.ControllerParams(mode=mode),
                                **({'observer': PAPER_OBSERVER, 'settings': PAPER_SETTINGS}
                                   if paper else {}))
    return sc, res, simgraph.summarise(res, sc, V_MAX)


def test_the_example_scenario_parses_with_every_documented_key():
    sc = scenario.load(EXAMPLE)
    assert sc.mode == 'dsmc' and sc.seed == 1 and sc.timing.late_p == 0.05
    assert sc.timing.command_latency_s == (0.002, 0.008)
    assert [f.kind for f in sc.faults] == ['junk', 'stall', 'kill', 'clock_restart']
    kill = sc.faults[2]
    assert kill.target == 'controller' and kill.end == pytest.approx(11.5)
    assert scenario.load(EXAMPLE, seed=7).seed == 7


@pytest.mark.parametrize('raw,words', [
    ({'mode': 'pid'}, ["mode = 'pid'", 'one of smc']),
    ({'duration': -1}, ['duration = -1', 'a finite number > 0']),
    ({'colour': 1}, ["unknown key 'colour'", 'expected one of']),
    ({'timing': {'sample_jitter_s': 0.005}}, ['sample_jitter_s = 0.005', 'dt / 2']),
    ({'timing': {'command_latency_s': [0.01, 0.001]}}, ['low <= high']),
    ({'timing': {'late': {'p': 1.5}}}, ['timing.late.p = 1.5', '<= 1.0']),
    ({'faults': [{'at': 1.0}]}, ['faults[0] names 0 fault kinds', 'kill, stall']),
    ({'faults': [{'at': 1.0, 'stall': 'plant', 'kill': 'controller'}]}, ['2 fault kinds']),
    ({'faults': [{'at': 99.0, 'clock_restart': 'plant'}]}, ['at most the duration']),
    ({'faults': [{'at': 1.0, 'kill': 'plant'}], 'timing': {}}, ['kill = ', 'controller']),
    ({'faults': [{'at': 1.0, 'stall': 'controller'}], 'timing': {}}, ['needs for_s']),
    ({'faults': [{'at': 1.0, 'stall': 'controller', 'for_s': 0}], 'timing': {}},
     ['for_s = 0', '> 0']),
    ({'faults': [{'at': 1.0, 'junk': '/plant/state', 'kind': 'rude'}]},
     ["kind = 'rude'", 'stamp_far_future']),
    ({'faults': [{'at': 1.0, 'junk': '/tf', 'kind': 'nan'}]}, ["junk = '/tf'"]),
    ({'faults': [{'at': 1.0, 'stall': 'controller', 'for_s': 1.0}]},
     ['need a timing section']),
])
def test_a_bad_scenario_is_refused_naming_key_value_and_expectation(raw, words):
    with pytest.raises(params.ParameterError) as exc:
        scenario.parse(dict({'duration': 10.0}, **raw), 'my.yaml')
    text = str(exc.value)
    assert text.startswith('my.yaml: ')
    for w in words:
        assert w in text, text


def test_a_run_is_a_function_of_its_seed():
    faults = [{'at': 4.0, 'stall': 'neural_observer', 'for_s': 0.5}]
    _sc, a, _ = _run(faults, seed=3, duration=6.0)
    _sc, b, _ = _run(faults, seed=3, duration=6.0)
    _sc, c, _ = _run(faults, seed=4, duration=6.0)
    for col in simgraph.SAMPLE_COLUMNS:
        np.testing.assert_array_equal(a['samples'][col], b['samples'][col])
    assert a['log'] == b['log']
    assert not np.array_equal(a['samples']['x1'], c['samples']['x1'])


def test_junk_of_every_class_on_every_topic_leaves_the_run_unchanged():
    # Same seed: the same timing draws. A dropped message changes nothing at all.
    _sc, clean, _ = _run([], duration=4.0)
    for topic in ('/plant/state', '/observer/estimate', '/controller/command'):
        # [t, 1.0] ('short' for a 3-field state) is a well-formed command: a second
        # controller, not junk, on /controller/command.
        kinds = [k for k in scenario.JUNK_KINDS
                 if not (topic == '/controller/command' and k == 'short')]
        faults = [{'at': 1.0 + 0.2 * i, 'junk': topic, 'kind': kind, 'count': 2}
                  for i, kind in enumerate(kinds)]
        _sc, got, m = _run(faults, duration=4.0)
        np.testing.assert_array_equal(got['samples']['x1'], clean['samples']['x1'], topic)
        np.testing.assert_array_equal(got['samples']['v'], clean['samples']['v'], topic)
        assert any('dropped a message on ' + topic in x for _t, _n, x in got['log']) \
            or topic == '/controller/command'


# Each fault class once (one seed of it), with its invariants. The bound on the recovery
# is the class's median in scripts/scenario_study.py's table (docs/scenarios.md, 1000
# seeds per class), with margin.
@pytest.mark.parametrize('fault,recovery_bound', [
    ({'at': 5.0, 'kill': 'controller', 'restart_after_s': 1.0, 'startup_s': 0.5}, 6.0),
    ({'at': 5.0, 'kill': 'neural_observer', 'restart_after_s': 1.0, 'startup_s': 0.5}, 6.0),
    ({'at': 5.0, 'stall': 'neural_observer', 'for_s': 1.0}, 4.0),
    ({'at': 5.0, 'stall': 'controller', 'for_s': 1.0}, 4.0),
    ({'at': 5.0, 'stall': 'plant', 'for_s': 1.0}, 4.0),
    ({'at': 5.0, 'clock_restart': 'plant'}, 8.0),
    ({'at': 5.0, 'second_publisher': '/plant/state', 'for_s': 1.0}, 1.0),
])
def test_each_fault_class_keeps_the_invariants_and_recovers(fault, recovery_bound):
    sc, res, m = _run([fault], duration=16.0)
    assert m['finite'] and not m['diverged']
    assert m['v_within_limit'], m['v_max_abs']
    cmd = res['command']
    assert cmd[-1, 0] > sc.duration - 0.1, 'commands stopped: a node is stuck'
    (f,) = m['faults']
    assert f['recovery_s'] is not None and f['recovery_s'] <= recovery_bound, f
    assert m['converged'], m['y_tail_max']


def test_recovery_time_is_from_the_end_until_y_stays_in_the_band():
    t = np.arange(10) * 0.5                     # 0.0 .. 4.5
    y = np.array([0.5, 0.3, 0.01, 0.05, -0.03, 0.01, 0.0, 0.01, -0.01, 0.0])
    assert simgraph.recovery_time(t, y, 1.0) == 2.5 - 1.0   # last outside at 2.0
    assert simgraph.recovery_time(t, y, 2.5) == 0.0          # never outside after 2.5
    assert simgraph.recovery_time(t, y, 0.0, stop=2.0) is None   # outside up to the stop
    assert simgraph.recovery_time(t, y, 5.0) is None         # no sample after the end
    assert simgraph.recovery_time(t, np.r_[y[:-1], 0.5], 1.0) is None   # out at the last


def test_a_killed_controller_leaves_the_plant_without_commands_only_while_it_is_gone():
    # The outage is the respawn delay plus the start-up, plus at most one period and
    # the command latency (2-8 ms, 20-60 ms more for a late one): the new controller
    # answers the first state it gets.
    sc, _res, m = _run([{'at': 5.0, 'kill': 'controller', 'restart_after_s': 1.0,
                         'startup_s': 0.5}], duration=10.0)
    (f,) = m['faults']
    assert 1.5 <= f['outage_s'] <= 1.5 + 0.01 + 0.068, f


def test_a_stalled_node_works_off_its_queue_with_each_messages_own_receive_time():
    # The controller is descheduled for 0.3 s (< input_timeout_s): when it wakes, the
    # queued states are no stamp jump (received then, not now) and nothing is dropped.
    _sc, res, m = _run([{'at': 3.0, 'stall': 'controller', 'for_s': 0.3}], duration=6.0)
    assert not any('dropped a message' in x for _t, n, x in res['log'] if n == 'controller')
    assert not any('watchdog' in x for _t, _n, x in res['log'])
    # the plant went without a new command while the controller slept, and no longer
    # (seen at the samples: within one period plus twice the 3 ms jitter of either end)
    assert 0.3 - 0.02 - 0.008 <= m['faults'][0]['outage_s'] <= 0.3 + 0.02 + 0.068


def test_a_strays_junk_is_not_taken_for_what_the_nodes_published():
    # Found by tests/test_core_scenario_search.py (shrunk to this): a stray's 'inf'
    # estimate was among the run's estimate rows, as if the observer had sent it. The
    # junk still reaches the controller, which drops it; the rows are the nodes' own.
    _sc, res, _m = _run([{'at': 1.0, 'junk': '/observer/estimate', 'kind': 'inf'}],
                        seed=0, mode='smc', timing={'sample_jitter_s': 0.0,
                                                    'command_latency_s': [0.0, 0.0]})
    assert np.all(np.isfinite(res['estimate'])) and np.all(np.isfinite(res['command']))
    assert res['estimate'].shape[0] >= 1100
    assert any('dropped' in text for _t, node, text in res['log'] if node == 'controller')


# The driver-stall test of tests/test_graph_hardware.py on the simulated graph: the
# stand-in's timing (samples at k dt +- 3 ms, 1-4 ms from a sample to its command applied:
# the DDS hops and the nodes) and a 0.3 s stall, judged as that test judges its real run
# (over the second half, median |y| <= 0.01 and peak <= 0.1). With the stall at 3 s of a
# 10 s run, a real run failed CI with a peak of 0.113: the tail began 1.7 s after the
# stall, and the loop takes 1-2.6 s to be back below 0.1 for good after it. These seeds
# replay that (6 of 200 seeds fail so:
#   python scripts/standin_sim.py --latency-ms 1,4 --stall-at 3.0 --runs 200
# ). The test now stalls at 2.5 s of a 12 s run, which none of 1000 seeds fails:
#   python scripts/standin_sim.py --latency-ms 1,4 --stall-at 2.5 --duration 12 --runs 1000
STANDIN_TIMING = {'sample_jitter_s': 0.003, 'command_latency_s': [0.001, 0.004]}
STANDIN_STALL_SEEDS = (162, 175, 186)


def _standin_stall_tail(seed, at, duration, paper=False):
    _sc, res, _m = _run([{'at': at, 'stall': 'plant', 'for_s': 0.3}], seed=seed,
                        duration=duration, timing=STANDIN_TIMING, paper=paper)
    s = res['samples']
    y = np.abs(s['x1'][s['t'] >= duration / 2])
    return float(np.median(y)), float(y.max())


@pytest.mark.parametrize('seed', STANDIN_STALL_SEEDS)
def test_a_stall_at_3_s_of_a_10_s_run_leaves_its_tail_inside_the_recovery(seed):
    """With the paper's observer, the configuration of the failed run."""
    median, peak = _standin_stall_tail(seed, 3.0, 10.0, paper=True)
    assert median <= 0.01 and peak > 0.1, (median, peak)


@pytest.mark.parametrize('paper', [True, False], ids=['paper', 'default'])
@pytest.mark.parametrize('seed', STANDIN_STALL_SEEDS)
def test_the_stall_tests_run_leaves_the_recovery_its_time(seed, paper):
    median, peak = _standin_stall_tail(seed, 2.5, 12.0, paper=paper)
    assert median <= 0.01 and peak <= 0.1, (median, peak)


# The real graph with the jittered stand-in applying each command 5-20 ms after its
# arrival and no echo lost one of five runs (peak |y| 2.0 in the tail) when the observer
# assumed one period of latency: over DDS the latency from the sample is 6.5-26 ms and
# more. These seeds replay that on the simulated graph (4 of 200 seeds; assuming two
# periods, the default, none of 200, and none of 200 at 10-35 ms).
REAL_5_20_TIMING = {'sample_jitter_s': 0.003, 'command_latency_s': [0.0065, 0.026]}
REAL_5_20_SEEDS = (30, 137, 145, 184)


def _tail_peak(seed, no_echo_latency_s=None):
    sc = scenario.parse({'mode': 'dsmc', 'duration': 15.0, 'seed': seed,
                         'timing': REAL_5_20_TIMING})
    st = {} if no_echo_latency_s is None else {'no_echo_latency_s': no_echo_latency_s}
    res = simgraph.run_scenario(sc, settings={'neural_observer': st})
    s = res['samples']
    return float(np.abs(s['x1'][s['t'] >= 5.0]).max())


@pytest.mark.parametrize('seed', REAL_5_20_SEEDS)
def test_assuming_one_period_of_latency_loses_the_real_graphs_5_20_ms_run(seed):
    assert _tail_peak(seed, 0.01) > 0.1


@pytest.mark.parametrize('seed', REAL_5_20_SEEDS)
def test_the_default_assumed_latency_holds_it(seed):
    assert params.node_settings('neural_observer').no_echo_latency_s == 0.02
    assert _tail_peak(seed) <= 0.1


def test_the_lockstep_scenario_runs_the_lockstep_graph():
    sc = scenario.parse({'duration': 3.0, 'faults': [
        {'at': 1.0, 'junk': '/plant/state', 'kind': 'stamp_far_future', 'count': 3}]})
    res = simgraph.run_scenario(sc)
    ref = simgraph.Graph().run(300)
    np.testing.assert_array_equal(res['samples']['x1'], ref['x'][:, 1])
    assert np.all(res['samples']['published'] == 1.0)


def test_ndsmc_sim_scenario_writes_samples_metrics_and_events(tmp_path, capsys):
    assert cli.main(['--scenario', str(EXAMPLE), '--seed', '2', '--out', str(tmp_path)]) == 0
    head = (tmp_path / 'samples.csv').read_text().splitlines()[0]
    assert head == ','.join(simgraph.SAMPLE_COLUMNS)
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['seed'] == 2 and len(m['faults']) == 4 and math.isfinite(m['y_tail_max'])
    ev = json.loads((tmp_path / 'events.json').read_text())
    assert ev['faults'][2]['kind'] == 'kill'
    assert any('re-synchronised' in e['text'] for e in ev['log'])
    assert 'kill controller at 9 s' in capsys.readouterr().out


def test_ndsmc_sim_scenario_refuses_a_bad_file_writing_nothing(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('duration: 5\nfaults:\n  - {at: 1.0, stall: pump, for_s: 1}\n')
    assert cli.main(['--scenario', str(bad), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert f'{bad}: faults[0].stall = ' in err and 'plant, neural_observer' in err
    assert not (tmp_path / 'o').exists()
