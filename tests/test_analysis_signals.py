"""Reading bags through the topic layouts: split bags, lost and duplicated messages,
killed recordings, bare .mcap files; and bad input refused with exit status 2."""

from __future__ import annotations


import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ndsmc_analysis import analyze

import synth
from ndsmc_analysis.signals import BagError, read_run
from ndsmc_core import loop, params, topics


@pytest.fixture(scope='module')
def run_samples():
    return loop.build(controller=params.ControllerParams(mode='dsmc')).run(3.0)


def _same_signals(a, b):
    assert sorted(a) == sorted(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_signals_are_the_samples_keyed_like_samples_csv(tmp_path, run_samples):
    bag = synth.write_bag(tmp_path / 'b', run_samples, 'dsmc')
    run = read_run(bag.path)
    assert run.mode == 'dsmc' and run.dt == 0.01 and run.has_truth
    _same_signals(run.signals, run_samples)
    assert run.counts['expected'] == run.counts['recorded'] == 7 * 300
    assert run.timing_source == topics.PLANT_TIMING.topic
    assert run.other_topics == {'/clock': ('rosgraph_msgs/msg/Clock', 300)}
    for topic, td in run.topics.items():
        np.testing.assert_array_equal(td.log_ns, bag.log_ns[topic])
    assert run.warnings == []


def test_split_bag_reads_like_one_file(tmp_path, run_samples):
    whole = read_run(synth.write_bag(tmp_path / 'whole', run_samples, 'dsmc').path)
    bag = synth.write_bag(tmp_path / 'split', run_samples, 'dsmc', split_steps=70)
    assert len(list(bag.path.glob('*.mcap'))) == 5
    split = read_run(bag.path)
    _same_signals(split.signals, whole.signals)
    assert split.counts == whole.counts


def test_killed_recording_without_metadata_and_bare_mcap(tmp_path, run_samples):
    bag = synth.write_bag(tmp_path / 'k', run_samples, 'dsmc', split_steps=100)
    (bag.path / 'metadata.yaml').unlink()
    # An unfinished part: a truncated copy of the last one.
    last = sorted(bag.path.glob('*.mcap'))[-1]
    (bag.path / 'k_3.mcap').write_bytes(last.read_bytes()[:5000])
    run = read_run(bag.path, mode='dsmc')
    _same_signals(run.signals, run_samples)
    assert any('no metadata.yaml' in w for w in run.warnings)
    assert any('k_3.mcap: skipped' in w for w in run.warnings)
    one = read_run(bag.path / 'k_0.mcap', mode='dsmc')
    assert one.steps == 100
    np.testing.assert_array_equal(one.signals['x1'], run_samples['x1'][:100])


def test_lost_and_duplicated_messages(tmp_path, run_samples):
    bag = synth.write_bag(tmp_path / 'lost', run_samples, 'dsmc',
                          drop={topics.COMMAND.topic: [10, 11], topics.WEIGHTS.topic: [200]})
    run = read_run(bag.path)
    assert run.steps == 297
    assert not np.isin(run_samples['t'][[10, 11, 200]], run.signals['t']).any()
    assert run.counts['per_topic'][topics.COMMAND.topic] == {'expected': 300, 'recorded': 298,
                                                            'repeated': 0}
    assert run.counts['expected'] - run.counts['recorded'] == 3
    assert any('3 of 300 step(s) incomplete' in w for w in run.warnings)


def test_repeated_command_stamps_are_no_further_steps(tmp_path, run_samples):
    """The watchdog's repeated safe command for the last state: counted once, named."""
    t_last = float(run_samples['t'][-1])
    raws = synth.serialize_rows(topics.COMMAND, np.array([[t_last, 0.0]] * 5))
    ns0 = int(round(t_last * 1e9)) + 10**9
    # Log times equal to the stamps, so the repetitions are logged after the real command.
    bag = synth.write_bag(tmp_path / 'rep', run_samples, 'dsmc', timing_model=None, extra={
        topics.COMMAND.topic: [(ns0 + k * 10**7, r) for k, r in enumerate(raws)]})
    run = read_run(bag.path)
    clean = read_run(synth.write_bag(tmp_path / 'clean', run_samples, 'dsmc',
                                     timing_model=None).path)
    assert run.counts['per_topic'][topics.COMMAND.topic] == {
        'expected': 300, 'recorded': 300, 'repeated': 5}
    assert run.counts['recorded'] == run.counts['expected'] == clean.counts['recorded']
    # The first message of each stamp is used: the recorded command, not the safe one.
    np.testing.assert_array_equal(run.signals['v'], clean.signals['v'])
    assert any('5 duplicate stamp(s) (the controller watchdog' in w for w in run.warnings)


def _write_raw(path, topic_msgs, custom=None):
    """A bag from (topic, msgtype, [(log_ns, raw)])."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for k, v in (custom or {}).items():
            w.set_custom_data(k, v)
        for topic, msgtype, msgs in topic_msgs:
            c = w.add_connection(topic, msgtype, typestore=ts)
            for ns, raw in msgs:
                w.write(c, ns, raw)
    return path


def _topic(layout, rows, ns0=1):
    raws = synth.serialize_rows(layout, np.asarray(rows, dtype=float))
    return (layout.topic, synth.MSGTYPE, [(ns0 + i, r) for i, r in enumerate(raws)])


def _err(capsys, argv):
    rc = analyze.main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def test_not_a_bag(tmp_path, capsys):
    rc, err = _err(capsys, [tmp_path / 'nope'])
    assert rc == 2 and 'no such file or directory' in err and 'expected a rosbag2' in err
    (tmp_path / 'notes.txt').write_text('hello')
    rc, err = _err(capsys, [tmp_path / 'notes.txt'])
    assert rc == 2 and 'not a bag' in err
    (tmp_path / 'empty').mkdir()
    rc, err = _err(capsys, [tmp_path / 'empty'])
    assert rc == 2 and 'no metadata.yaml and no .mcap' in err
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}')
    rc, err = _err(capsys, [tmp_path / 'bad'])
    assert rc == 2 and 'cannot be read as a rosbag2 bag' in err
    (tmp_path / 'junk.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 100)
    rc, err = _err(capsys, [tmp_path / 'junk.mcap'])
    assert rc == 2 and 'junk.mcap' in err


def test_missing_topic_is_named(tmp_path, run_samples, capsys):
    bag = synth.write_bag(tmp_path / 'nocmd', run_samples, 'dsmc', omit=(topics.COMMAND.topic,))
    rc, err = _err(capsys, [bag.path])
    assert rc == 2
    assert "missing topic(s) ['/controller/command']" in err
    assert '/plant/state' in err  # what the bag has
    assert not (bag.path / 'metrics.json').exists()


def test_wrong_layout_and_wrong_type(tmp_path, capsys):
    alien = topics.Layout('/plant/state', ('t', 'a', 'b'))
    path = _write_raw(tmp_path / 'label', [_topic(alien, [[0.0, 1.0, 2.0]])])
    rc, err = _err(capsys, [path])
    assert rc == 2 and "label 't,a,b' matches no known layout" in err and 't,x1,x2' in err

    ts = get_typestore(Stores.ROS2_JAZZY)
    s = ts.types['std_msgs/msg/String'](data='x')
    path = _write_raw(tmp_path / 'type', [('/plant/state', 'std_msgs/msg/String',
                                           [(1, bytes(ts.serialize_cdr(s, 'std_msgs/msg/String')))])])
    rc, err = _err(capsys, [path])
    assert rc == 2 and 'has type std_msgs/msg/String; expected std_msgs/msg/Float64MultiArray' in err


def test_mode_unknown_or_inconsistent(tmp_path, run_samples, capsys):
    bag = synth.write_bag(tmp_path / 'nomode', run_samples, 'dsmc', record_mode=False)
    rc, err = _err(capsys, [bag.path])
    assert rc == 2 and '--mode' in err
    assert analyze.main([str(bag.path), '--mode', 'dsmc', '--figures', 'none', '-q']) == 0
    rc, err = _err(capsys, [bag.path, '--mode', 'dsmc_ltro'])
    assert rc == 2 and "mode 'dsmc_ltro' but /controller/internals has the layout" in err
    rc, err = _err(capsys, [bag.path, '--mode', 'dsmc', '--t-tail', '99'])
    assert rc == 2 and '--t-tail 99 s is outside run' in err


def test_one_bad_bag_among_good_ones_writes_nothing(tmp_path, run_samples, capsys):
    good = synth.write_bag(tmp_path / 'good', run_samples, 'dsmc')
    rc, err = _err(capsys, [good.path, tmp_path / 'missing'])
    assert rc == 2 and 'missing' in err
    assert not (good.path / 'metrics.json').exists()


def test_read_run_raises_bag_error_a_value_error(tmp_path):
    with pytest.raises(BagError) as exc:
        read_run(tmp_path / 'none')
    assert isinstance(exc.value, ValueError)


def test_unlabelled_messages_are_read_by_size_with_a_warning(tmp_path, run_samples):
    """A hand-written driver may publish Float64MultiArray without layout.dim."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    f64 = ts.types[synth.MSGTYPE]
    lay = ts.types['std_msgs/msg/MultiArrayLayout']
    streams = []
    for layout in (topics.STATE, topics.COMMAND, topics.INTERNALS):
        rows = np.column_stack([run_samples[f] for f in layout.fields])
        msgs = [(1 + 10 * i, bytes(ts.serialize_cdr(
            f64(layout=lay(dim=[], data_offset=0), data=row), synth.MSGTYPE)))
            for i, row in enumerate(rows)]
        streams.append((layout.topic, synth.MSGTYPE, msgs))
    path = _write_raw(tmp_path / 'nolabel', streams, {'mode': 'dsmc'})
    run = read_run(path)
    assert run.steps == 300
    np.testing.assert_array_equal(run.signals['s2'], run_samples['s2'])
    assert any('carry no layout label' in w for w in run.warnings)


def test_state_and_command_only_gives_what_it_can(tmp_path, run_samples):
    """A bag of only /plant/state and /controller/command (e.g. a selective recording)."""
    import json

    from ndsmc_core import metrics
    omit = (topics.UNCERTAINTY.topic, topics.ESTIMATE.topic, topics.WEIGHTS.topic,
            topics.INTERNALS.topic)
    bag = synth.write_bag(tmp_path / 'sc', run_samples, 'dsmc', omit=omit)
    assert analyze.main([str(bag.path), '-q']) == 0
    got = json.loads((bag.path / 'metrics.json').read_text())
    assert list(got) == list(metrics.KEYS) + ['messages_rejected']
    assert got.pop('messages_rejected') == {}
    nulls = {k for k, v in got.items() if v is None}
    assert nulls == {'s1_tail_max', 's2_tail_max', 'reach_time_s1', 'reach_time_s2',
                     'u_tail_tv', 'obs_err_tail_max', 'ghat_err_tail_rms',
                     's1_true_tail_max', 's2_true_tail_max'}
    assert got['y_tail_max'] == float(np.max(np.abs(run_samples['x1'][150:])))
    figs = {p.name for p in (bag.path / 'figures').glob('*.png')}
    assert {'fig07_output_y.png', 'fig19_input_v.png', 'fig02_phase_portrait.png'} <= figs
    assert 'fig13_s1.png' not in figs
    report = (bag.path / 'report.md').read_text()
    assert '/controller/internals not in the bag' in report


def test_dt_and_gains_come_from_the_recorded_files_merged_in_the_order_of_the_run(
        tmp_path, run_samples):
    """Two recorded files: the later one wins, as it did for the nodes (params_files)."""
    import json

    import yaml
    from ndsmc_analysis.signals import recorded_params
    first = yaml.safe_dump({'/**': {'ros__parameters': {'dt': 0.02}},
                            'controller': {'ros__parameters': {'h1': 3.0}}})
    later = yaml.safe_dump({'/**': {'ros__parameters': {'dt': 0.01}},
                            'controller': {'ros__parameters': {'h1': 2.5}}})
    # custom_data lists z_first before a_later only by insertion; params_files says
    # the run gave z_first, then a_later (name order would put a_later first)
    custom = {'params:z_first.yaml': first, 'params:a_later.yaml': later,
              'params_files': json.dumps(['z_first.yaml', 'a_later.yaml'])}
    values = recorded_params(custom, 'controller')
    assert values['dt'] == 0.01 and values['h1'] == 2.5
    custom['params_files'] = json.dumps(['a_later.yaml', 'z_first.yaml'])
    assert recorded_params(custom, 'controller')['h1'] == 3.0
    custom['params_files'] = json.dumps(['z_first.yaml', 'a_later.yaml'])
    bag = synth.write_bag(tmp_path / 'two_files', run_samples, 'dsmc',
                          custom_data=dict(custom, dt=None))     # dt from the files only
    run = read_run(bag.path)
    assert 'dt' not in run.custom_data and run.dt == 0.01
    assert analyze.run_controller(run).h1 == 2.5
