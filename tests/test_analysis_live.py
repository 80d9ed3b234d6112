"""Analysis of runs with live changes: change log, markers, segments, mixed layouts."""

import dataclasses
import json

import numpy as np
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

import synth
from ndsmc_analysis import analyze
from ndsmc_analysis import events as run_events
from ndsmc_analysis.figures.common import new_figure, time_axis
from ndsmc_analysis.signals import read_run
from ndsmc_core import events as core_events
from ndsmc_core import loop, metrics, params

SCHEDULE = ('2.0: mode=dsmc_ltro', '4.0: mode=smc', '6.0: mode=dsmc, h1=3.0')
TS = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def switched(tmp_path_factory):
    common = dataclasses.replace(params.CommonParams(), schedule=SCHEDULE)
    cl = loop.build(common, params.PlantParams(duration=8.0))
    sig = cl.run(8.0)
    path = tmp_path_factory.mktemp('live') / 'switched'
    synth.write_bag(path, sig, 'dsmc', events=cl.events)
    return path, sig, cl.events


def test_mixed_internals_layouts_read_back_complete(switched):
    path, sig, _ = switched
    run = read_run(path)
    assert run.steps == sig['t'].size and run.mode == 'dsmc'
    assert not run.warnings
    ltro = (run.signals['t'] >= 2.0) & (run.signals['t'] < 4.0)
    np.testing.assert_array_equal(run.signals['X1hat0'][ltro], sig['X1hat0'][ltro])
    assert np.isnan(run.signals['X1hat0'][~ltro]).all()
    np.testing.assert_array_equal(run.signals['v'], sig['v'])


def test_events_from_the_change_log(switched):
    path, _, events = switched
    got = run_events.read_events(path)
    assert [(e['t'], e['kind'], e['to_mode']) for e in got] == [
        (2.0, 'switch', 'dsmc_ltro'), (4.0, 'switch', 'smc'), (6.0, 'switch', 'dsmc')]
    assert got[1]['jump'] == events[1]['jump'] and got[2]['changes']['h1'] == 3.0


def test_segments_in_metrics_json_and_report(switched, tmp_path):
    path, sig, events = switched
    res = analyze.analyse_run(read_run(path), tmp_path / 'out', draw=False)
    m = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    segs = m['segments']
    assert [s['mode'] for s in segs] == ['dsmc', 'dsmc_ltro', 'smc', 'dsmc']
    assert [s['t_start'] for s in segs] == [0.0, 2.0, 4.0, 6.0]
    # one source of the numbers: the same as the offline loop's segments
    ref = metrics.segments(sig, events, 'dsmc', duration=8.0,
                           controller=params.ControllerParams())
    for a, b in zip(segs, ref):
        for key in ('y_tail_max', 's1_tail_max', 'v_tail_tv', 'obs_err_tail_max'):
            assert a['metrics'][key] == pytest.approx(b['metrics'][key], rel=1e-12), key
    # the true surfaces per segment too, with the gains of the segment's own mode
    for a, b in zip(segs, ref):
        for key in ('s1_true_tail_max', 's2_true_tail_max'):
            assert a['metrics'][key] is not None and b['metrics'][key] is not None, key
            assert a['metrics'][key] == pytest.approx(b['metrics'][key], rel=1e-9), key
    smc = (sig['t'] >= 4.0 - 1e-9) & (sig['t'] < 6.0 - 1e-9)
    alone = metrics.compute_metrics({k: np.asarray(v)[smc] for k, v in sig.items()}, 'smc',
                                    duration=2.0, gains={'k': (1.0, 0.1), 'lam': (1.0,)})
    assert segs[2]['metrics']['s1_true_tail_max'] == pytest.approx(
        alone['s1_true_tail_max'], rel=1e-9)
    assert segs[2]['switch']['jump'] == pytest.approx(events[1]['jump'])
    assert abs(segs[2]['switch']['jump']) <= segs[2]['switch']['jump_bound'] + 1e-9  # rounding
    assert segs[2]['switch']['dv'] == pytest.approx(sig['v'][400] - sig['v'][399])
    # the whole-run keys are still exactly the contract, plus segments
    assert set(m) == set(metrics.KEYS) | {'segments', analyze.REJECTED_KEY}
    rep = (tmp_path / 'out' / 'report.md').read_text()
    assert '## Changes during the run' in rep and '### Segments' in rep
    assert '| 2 | 4 .. 6 | `smc` |' in rep
    assert res['segments'] == segs


def test_true_surfaces_per_segment_use_the_gains_in_force(tmp_path):
    """The recorded parameter files give the start's gains; a live k change the later ones."""
    k0, k1 = [10.0, 1.5, 0.1], [20.0, 2.0, 0.1]
    sched = ('3.0: dsmc.k=[20.0, 2.0, 0.1]', '6.0: mode=smc')
    common = dataclasses.replace(params.CommonParams(), schedule=sched)
    ctrl = params.ControllerParams(dsmc_k=tuple(k0), smc_k=(2.0, 0.2))
    cl = loop.build(common, params.PlantParams(duration=9.0), params.ObserverParams(), ctrl)
    sig = cl.run(9.0)
    files = {'controller': {'ros__parameters': {'dsmc': {'k': k0}, 'smc': {'k': [2.0, 0.2]}}}}
    synth.write_bag(tmp_path / 'retuned', sig, 'dsmc', events=cl.events,
                    custom_data={'params:controller.yaml': yaml.safe_dump(files)})
    analyze.analyse_run(read_run(tmp_path / 'retuned'), tmp_path / 'out', draw=False)
    segs = json.loads((tmp_path / 'out' / 'metrics.json').read_text())['segments']
    assert [(s['t_start'], s['mode']) for s in segs] == [(0.0, 'dsmc'), (3.0, 'dsmc'),
                                                         (6.0, 'smc')]
    expected = [('dsmc', {'k': k0, 'lam': [10.0, 1.0]}), ('dsmc', {'k': k1, 'lam': [10.0, 1.0]}),
                ('smc', {'k': [2.0, 0.2], 'lam': [1.0]})]
    for seg, (mode, gains) in zip(segs, expected):
        sel = (sig['t'] >= seg['t_start'] - 1e-9) & (sig['t'] < seg['t_end'] - 1e-9)
        part = {k: np.asarray(v)[sel] for k, v in sig.items()}
        want = metrics.compute_metrics(part, mode, duration=3.0, gains=gains)
        for key in ('s1_true_tail_max', 's2_true_tail_max'):
            assert seg['metrics'][key] == pytest.approx(want[key], rel=1e-9), (seg['index'], key)
    # the retuned segment is measured with the new k, not the start's
    sel = (sig['t'] >= 3.0 - 1e-9) & (sig['t'] < 6.0 - 1e-9)
    old = metrics.compute_metrics({k: np.asarray(v)[sel] for k, v in sig.items()}, 'dsmc',
                                  duration=3.0, gains={'k': k0, 'lam': [10.0, 1.0]})
    assert segs[1]['metrics']['s1_true_tail_max'] != pytest.approx(old['s1_true_tail_max'],
                                                                   rel=1e-3)


def test_a_run_without_changes_has_no_segments(tmp_path):
    sig = loop.build(params.CommonParams(), params.PlantParams(duration=2.0)).run(2.0)
    synth.write_bag(tmp_path / 'plain', sig, 'dsmc')
    analyze.analyse_run(read_run(tmp_path / 'plain'), tmp_path / 'out', draw=False)
    m = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert 'segments' not in m and tuple(m) == metrics.KEYS + (analyze.REJECTED_KEY,)


def test_markers_on_every_time_axis():
    fig, axes = new_figure(2, 1)
    for ax in axes:
        ax.plot([0, 10], [0, 1])
        time_axis(ax)
    fig2, ax2 = new_figure()
    ax2.plot([0, 1], [0, 1])
    ax2.set_xlabel('x1')
    evs = [{'kind': 'switch', 't': 4.0, 'node': 'controller', 'to_mode': 'smc',
            'changes': {'mode': 'smc'}},
           {'kind': 'refused', 't': 5.0, 'node': 'controller', 'changes': {'h2': -1}},
           {'kind': 'retune', 't': 6.0, 'node': 'controller', 'changes': {'h1': 3.0}}]
    assert run_events.draw_markers(fig, evs) == 2
    for ax in axes:
        texts = [t.get_text().strip() for t in ax.texts]
        assert texts == ['-> smc', 'h1=3']
        assert [tuple(ln.get_xdata()) for ln in ax.lines[1:]] == [(4.0, 4.0), (6.0, 6.0)]
    run_events.draw_markers(fig2, evs)
    assert not ax2.texts      # not a time axis: no markers


def _param_event(node, name, value):
    pe = TS.types['rcl_interfaces/msg/ParameterEvent']
    par = TS.types['rcl_interfaces/msg/Parameter']
    pv = TS.types['rcl_interfaces/msg/ParameterValue']
    tm = TS.types['builtin_interfaces/msg/Time']
    kw = dict(type=3, bool_value=False, integer_value=0, double_value=0.0, string_value='',
              byte_array_value=np.array([], dtype=np.uint8),
              bool_array_value=np.array([], dtype=np.bool_),
              integer_array_value=np.array([], dtype=np.int64),
              double_array_value=np.array([], dtype=np.float64), string_array_value=[])
    if isinstance(value, str):
        kw.update(type=4, string_value=value)
    else:
        kw.update(double_value=float(value))
    msg = pe(stamp=tm(sec=0, nanosec=0), node=node, new_parameters=[],
             changed_parameters=[par(name=name, value=pv(**kw))], deleted_parameters=[])
    return bytes(TS.serialize_cdr(msg, 'rcl_interfaces/msg/ParameterEvent'))


def test_parameter_events_without_a_change_log_are_placed_at_the_next_state(tmp_path):
    sig = loop.build(params.CommonParams(), params.PlantParams(duration=3.0)).run(3.0)
    bag = synth.write_bag(tmp_path / 'pe', sig, 'dsmc', timing_model=None)
    # a change set between the states of t = 1.00 and 1.01 s (log time = stamp + 1 ns)
    ns = [int(1.005e9), int(2.0e9) + 5]
    raws = [_param_event('/controller', 'h1', 3.0), _param_event('/controller', 'mode', 'smc')]
    import shutil
    shutil.rmtree(bag.path)
    synth.write_bag(tmp_path / 'pe', sig, 'dsmc', timing_model=None,
                    extra_streams=[('/parameter_events', 'rcl_interfaces/msg/ParameterEvent',
                                    ns, raws)])
    run = read_run(tmp_path / 'pe')
    evs = run_events.read_events(tmp_path / 'pe', run)
    assert [(e['t'], e['kind'], e['changes']) for e in evs] == [
        (pytest.approx(1.01), 'retune', {'h1': 3.0}),
        (pytest.approx(2.01), 'switch', {'mode': 'smc'})]
    assert all(e['approximate'] and e['source'] == '/parameter_events' for e in evs)
    segs = run_events.run_segments(run, evs)
    assert [s['mode'] for s in segs] == ['dsmc', 'dsmc', 'smc']


def test_bad_change_log_message_is_reported_and_skipped(tmp_path):
    sig = loop.build(params.CommonParams(), params.PlantParams(duration=1.0)).run(1.0)
    string = TS.types['std_msgs/msg/String']
    raws = [bytes(TS.serialize_cdr(string(data=d), 'std_msgs/msg/String'))
            for d in ('not json', core_events.encode(
                {'kind': 'retune', 'node': 'controller', 't': 0.5,
                 'changes': {'h1': 3.0}}))]
    synth.write_bag(tmp_path / 'b', sig, 'dsmc', extra_streams=[
        ('/controller/events', 'std_msgs/msg/String', [int(1e8), int(6e8)], raws)])
    warn = []
    evs = run_events.read_events(tmp_path / 'b', None, warn)
    assert len(evs) == 1 and evs[0]['t'] == 0.5
    assert 'not JSON' in warn[0]


def test_comparison_of_a_switched_and_a_plain_run_still_works(switched, tmp_path):
    path, _, _ = switched
    sig = loop.build(params.CommonParams(), params.PlantParams(duration=2.0)).run(2.0)
    synth.write_bag(tmp_path / 'plain', sig, 'dsmc')
    rc = analyze.main([str(path), str(tmp_path / 'plain'), '--out', str(tmp_path / 'cmp'),
                       '--figures', 'none', '-q'])
    assert rc == 0
    data = json.loads((tmp_path / 'cmp' / 'comparison_metrics.json').read_text())
    assert [d['run'] for d in data] == ['switched', 'plain']
