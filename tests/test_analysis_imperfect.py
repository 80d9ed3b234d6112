"""ndsmc-analyze on imperfect bags: malformed messages are skipped and counted, the rest
is analysed as if they were not there; gaps and outages are found and marked; only a bag
without any usable state or command is refused.

The bags are real rosbag2 MCAP bags written with rosbags (tests/synth.py), the malformed
messages serialized as real Float64MultiArray CDR (or not even that: raw garbage).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ndsmc_analysis import analyze, outages
from ndsmc_analysis.signals import BagError, read_run
from ndsmc_core import loop, params, topics

import synth

DT = 0.01


@pytest.fixture(scope='module')
def samples():
    closed = loop.build(controller=params.ControllerParams(mode='dsmc'))
    return closed.run(4.0)


def _bad_messages(start_ns):
    """What a glitching driver or a stray publisher puts on an input topic: per topic a
    list of (log_ns, raw bytes), and the counts per reason they must be rejected for."""
    st, est, cmd = topics.STATE, topics.ESTIMATE, topics.COMMAND
    ns = iter(range(start_ns + 1_234_567, start_ns + 10 ** 10, 97_000_000))
    bad = {st.topic: [], est.topic: [], cmd.topic: []}
    want = {st.topic: {}, est.topic: {}, cmd.topic: {}}

    def add(topic, reason, raw):
        bad[topic].append((next(ns), raw))
        want[topic][reason] = want[topic].get(reason, 0) + 1
    for topic, lay in ((st.topic, st), (est.topic, est), (cmd.topic, cmd)):
        add(topic, 'no_label', synth.raw_message([]))                       # empty
        add(topic, 'wrong_size', synth.raw_message([0.5] * (lay.size - 1), lay.label))
        add(topic, 'wrong_size', synth.raw_message([0.5] * (lay.size + 2), lay.label))
        add(topic, 'non_finite', synth.raw_message([0.505] + [np.nan] * (lay.size - 1),
                                                   lay.label))
        add(topic, 'non_finite', synth.raw_message([0.515] + [np.inf] * (lay.size - 1),
                                                   lay.label))
        add(topic, 'unknown_label', synth.raw_message([0.525] * lay.size, 'not_a_layout'))
        add(topic, 'stamp_outlier', synth.raw_message([1e12] + [0.1] * (lay.size - 1),
                                                      lay.label))
        add(topic, 'data_offset', synth.raw_message([0.535] * lay.size, lay.label,
                                                    data_offset=1))
        add(topic, 'undecodable', b'\x00\x01\x00\x00garbage')
    return bad, want


def test_malformed_messages_are_skipped_counted_and_the_metrics_are_the_good_ones(
        tmp_path, samples):
    good = synth.write_bag(tmp_path / 'good', samples, 'dsmc')
    bad, want = _bad_messages(int(good.log_ns[topics.STATE.topic][0]))
    dirty = synth.write_bag(tmp_path / 'dirty', samples, 'dsmc', extra=bad)
    assert analyze.main([str(good.path), '--figures', 'none', '-q']) == 0
    assert analyze.main([str(dirty.path), '--figures', 'none', '-q']) == 0
    m_good = json.loads((good.path / 'metrics.json').read_text())
    m_dirty = json.loads((dirty.path / 'metrics.json').read_text())
    assert m_good.pop('messages_rejected') == {}
    assert m_dirty.pop('messages_rejected') == want
    assert m_dirty == m_good
    report = (dirty.path / 'report.md').read_text()
    assert '## Messages rejected' in report
    for topic, reasons in want.items():
        for reason, count in reasons.items():
            assert f'| `{topic}` | `{reason}` | {count} |' in report
    run = read_run(dirty.path)
    assert any('rejected' in w and topics.STATE.topic in w for w in run.warnings)


def test_a_bag_without_any_usable_state_is_refused_with_the_reason(tmp_path, samples):
    bad, _ = _bad_messages(10 ** 18)
    # every state fails the layout check (the lone valid one stamped 1e12 is left out)
    states = [m for i, m in enumerate(bad[topics.STATE.topic]) if i != 6]
    path = tmp_path / 'nostate'
    synth.write_bag(path, samples, 'dsmc', omit=(topics.STATE.topic,),
                    extra={topics.STATE.topic: states})
    with pytest.raises(BagError) as exc:
        read_run(path)
    assert 'no usable message' in str(exc.value) and topics.STATE.topic in str(exc.value)
    assert analyze.main([str(path), '-q']) == 2


def _silence(samples, topic_fields, t0, t1):
    """samples with the steps t0 <= t < t1 dropped (as step indices for write_bag)."""
    t = np.asarray(samples['t'])
    return np.flatnonzero((t >= t0 - 1e-9) & (t < t1 - 1e-9))


def test_gaps_are_found_from_the_stamps_and_outages_from_events(tmp_path, samples):
    t = np.asarray(samples['t'])
    cmd_gap = _silence(samples, None, 1.0, 1.5)          # the controller was silent
    state_gap = _silence(samples, None, 2.5, 2.6)        # the states stopped
    drop = {topics.COMMAND.topic: cmd_gap, topics.INTERNALS.topic: cmd_gap,
            topics.STATE.topic: state_gap, topics.UNCERTAINTY.topic: state_gap}
    bag = synth.write_bag(tmp_path / 'holes' / 'run', samples, 'dsmc', drop=drop)
    run = read_run(bag.path)
    gaps = outages.find_gaps(run)
    by_topic = {g['topic']: g for g in gaps}
    assert by_topic[topics.COMMAND.topic]['steps'] == cmd_gap.size
    assert by_topic[topics.COMMAND.topic]['t_from'] == pytest.approx(t[cmd_gap[0] - 1])
    assert by_topic[topics.STATE.topic]['steps'] == state_gap.size
    assert by_topic[topics.STATE.topic]['t_to'] == pytest.approx(t[state_gap[-1] + 1])
    # the events file run_loop --respawn writes beside the bag
    wall = run.timing['state_pub_wall']
    i_die, i_back = cmd_gap[0], cmd_gap[-1] + 1
    events = {'version': 1, 'events': [
        {'node': 'controller', 'event': 'died', 'wall_time': float(wall[i_die]),
         'exit_status': -9, 'signal': 'SIGKILL'},
        {'node': 'controller', 'event': 'restarted',
         'wall_time': float(wall[i_back]) - 0.02, 'attempt': 1}]}
    logs = bag.path.parent / 'run.logs'
    logs.mkdir()
    (logs / 'events.json').write_text(json.dumps(events))
    outs = outages.find_outages(run, outages.read_events(bag.path))
    assert len(outs) == 1 and outs[0]['back']
    assert outs[0]['t_died'] == pytest.approx(t[i_die], abs=DT)
    assert outs[0]['t_back'] == pytest.approx(t[i_back])
    assert analyze.main([str(bag.path), '--figures', 'none', '-q']) == 0
    report = (bag.path / 'report.md').read_text()
    assert '## Gaps and outages' in report
    assert '| controller |' in report and 'SIGKILL' in report
    assert f'| `{topics.COMMAND.topic}` |' in report


def test_an_outage_keeps_every_state_in_the_csv_and_the_figures_with_the_held_command(
        tmp_path, samples):
    """The controller silent for 0.5 s: the metrics use the complete steps, but
    signals.csv and the figures hold every state, the controller's values empty in the
    outage and the v the plant held there from /plant/timing."""
    from ndsmc_analysis.figures import inputs, states
    t = np.asarray(samples['t'])
    gap = _silence(samples, None, 1.0, 1.5)
    drop = {topics.COMMAND.topic: gap, topics.INTERNALS.topic: gap}
    bag = synth.write_bag(tmp_path / 'outage' / 'run', samples, 'dsmc', drop=drop,
                          timing_model=synth.TimingModel(lost=gap))
    run = read_run(bag.path)
    n = t.size
    in_gap = np.zeros(n, dtype=bool)
    in_gap[gap] = True
    held_v = samples['v'][gap[0] - 1]
    np.testing.assert_array_equal(run.record['t'], t)
    np.testing.assert_array_equal(run.record['x1'], samples['x1'])
    np.testing.assert_array_equal(run.complete, ~in_gap)
    assert run.signals['t'].size == n - gap.size
    assert np.isnan(run.record['v'][in_gap]).all() and np.isnan(run.record['s1'][in_gap]).all()
    np.testing.assert_array_equal(run.v_applied[in_gap], held_v)
    np.testing.assert_array_equal(run.v_applied[~in_gap], samples['v'][~in_gap])
    np.testing.assert_array_equal(inputs.missing_command(run), in_gap)

    # the figures draw the plant's states through the outage, v breaks, the held v is there
    fig = states.output_y(run, 6)
    x1_line = fig.axes[0].get_lines()[0]
    assert np.isfinite(np.asarray(x1_line.get_ydata())[in_gap]).all()
    fig = inputs.input_v(run, 19)
    held = [ln for ln in fig.axes[0].get_lines() if 'no command' in str(ln.get_label())]
    assert len(held) == 1 and (np.asarray(held[0].get_ydata()) == held_v).all()
    assert np.asarray(held[0].get_xdata()).size == gap.size

    assert analyze.main([str(bag.path), '--figures', 'none', '-q']) == 0
    csv = np.genfromtxt(bag.path / 'signals.csv', delimiter=',', names=True)
    assert csv.size == n
    np.testing.assert_array_equal(csv['x1'], samples['x1'])
    assert np.isnan(csv['v'][in_gap]).all()
    np.testing.assert_array_equal(csv['v'][~in_gap], samples['v'][~in_gap])
    np.testing.assert_array_equal(csv['complete'], (~in_gap).astype(float))
    np.testing.assert_array_equal(csv['v_applied'][in_gap], held_v)
    assert np.isnan(csv['log_t_controller_command'][in_gap]).all()
    assert np.isfinite(csv['log_t_controller_command'][~in_gap]).all()
    line = (bag.path / 'signals.csv').read_text().split('\n')[1 + gap[0]]
    assert 'nan' not in line and ',,' in line
