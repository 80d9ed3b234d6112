"""Recorder on the real DDS graph (separate processes), bags read back by two readers.

The graph here is tests/bag_publisher.py: every ndsmc topic at 100 Hz, each message
stamped t = k * 10 ms, waiting for the recorder's subscriptions before step 0 and for
all acknowledgements after the last, so a lossless recorder holds every message.
"""

import json
import signal
import time

import pytest

import bag_helpers as bh
import rosgraph
from ndsmc_bag import bag_cli, bagmeta
from ndsmc_core import topics

PUBLISHER = bh.ROOT / 'tests' / 'bag_publisher.py'
DT = 0.01

pytestmark = [pytest.mark.graph]


def record(procs, out, *params):
    argv = [bh.exe('recorder'), '--ros-args', '-p', f'output:={out}']
    for p in params:
        argv += ['-p', p]
    rec = procs.start('recorder', argv)
    procs.wait_log(rec, 'recording into')
    return rec


@pytest.fixture(scope='module')
def ten_second_bag(tmp_path_factory):
    """A 10 s, 100 Hz recording of every ndsmc topic, stopped with SIGINT."""
    tmp = tmp_path_factory.mktemp('ten_s')
    out = tmp / 'run10'
    with rosgraph.domain_id() as did:
        procs = bh.Procs(did, tmp / 'logs')
        try:
            rec = record(procs, out, "custom_data:=['mode=dsmc','timing=lockstep']",
                         "params_files:=['config/common.yaml']", 'rotate_s:=3.0')
            pub = procs.python('publisher', PUBLISHER, '--steps', '1000')
            assert pub.wait(60) == 0, procs.log(pub)
            code = procs.stop(rec, signal.SIGINT)
            yield {'bag': out, 'code': code, 'log': procs.log(rec)}
        finally:
            procs.close()


def test_sigint_exit_zero_and_complete_bag(ten_second_bag):
    assert ten_second_bag['code'] == 0, ten_second_bag['log']
    bag = ten_second_bag['bag']
    meta = bagmeta.read_metadata(bag)
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    # 10 s split every 3 s: several finished parts, all listed, no open part left behind.
    assert len(meta['relative_file_paths']) >= 3
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(meta['relative_file_paths'])
    assert bag_cli.verify(bag) == []


def test_every_topic_at_100hz_without_gap(ten_second_bag):
    bag = ten_second_bag['bag']
    for name in topics.LAYOUTS:
        stamps = bh.rosbags_stamps(bag, name)
        assert len(stamps) == 1000, name
        assert stamps == pytest.approx([k * DT for k in range(1000)], abs=1e-12), name
    report = json.loads(bagmeta.read_metadata(bag)['custom_data'][bagmeta.REPORT_KEY])
    assert report == json.loads((bag / bagmeta.REPORT_FILE).read_text())
    for name in topics.LAYOUTS:
        assert report[name]['count'] == 1000
        assert report[name]['gaps'] == 0 and report[name]['missing'] == 0
        assert report[name]['time_source'] == 'stamp'


def test_two_independent_readers_agree(ten_second_bag):
    bag = ten_second_bag['bag']
    by_rosbags = bh.rosbags_counts(bag)
    by_mcap = bh.mcap_counts(bag)
    assert by_rosbags == by_mcap
    meta = bagmeta.read_metadata(bag)
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert {k: v for k, v in listed.items() if v} == dict(by_mcap)
    for name in topics.LAYOUTS:
        assert by_mcap[name] == 1000


def test_metadata_holds_offered_qos_and_custom_data(ten_second_bag):
    meta = bagmeta.read_metadata(ten_second_bag['bag'])
    by_name = {t['topic_metadata']['name']: t['topic_metadata']
               for t in meta['topics_with_message_count']}
    for name in topics.LAYOUTS:
        qos = by_name[name]['offered_qos_profiles']
        assert isinstance(qos, list) and len(qos) == 1
        assert qos[0]['reliability'] == 'reliable' and qos[0]['durability'] == 'volatile'
        assert by_name[name]['type_description_hash'].startswith('RIHS01_')
    custom = meta['custom_data']
    assert custom['mode'] == 'dsmc' and custom['timing'] == 'lockstep'
    assert custom['params:config/common.yaml'] == (bh.ROOT / 'config/common.yaml').read_text()
    assert custom['ndsmc_version']
    assert 'git_sha' in custom


def test_info_names_every_topic_with_count_and_custom_data(ten_second_bag):
    text = bag_cli.info_text(ten_second_bag['bag'])
    for name in topics.LAYOUTS:
        line = next(ln for ln in text.splitlines() if f'Topic: {name} ' in ln)
        assert 'Count: 1000 ' in line and 'std_msgs/msg/Float64MultiArray' in line
    assert 'Storage id:        mcap' in text
    assert 'mode: dsmc' in text and 'timing: lockstep' in text
    assert 'ndsmc_version: ' in text
    assert 'Messages:' in text and 'Duration:' in text


def test_reindex_rebuilds_the_same_metadata(ten_second_bag, tmp_path):
    import shutil
    bag = tmp_path / 'copy'
    shutil.copytree(ten_second_bag['bag'], bag)
    before = bagmeta.read_metadata(bag)
    (bag / 'metadata.yaml').unlink()
    res = bagmeta.reindex(bag)
    after = bagmeta.read_metadata(bag)
    assert res['skipped'] == {}
    for key in ('relative_file_paths', 'files', 'message_count', 'duration', 'starting_time',
                'custom_data'):
        assert after[key] == before[key], key
    nonzero = [t for t in before['topics_with_message_count'] if t['message_count']]
    assert after['topics_with_message_count'] == nonzero


def test_sigterm_leaves_a_complete_bag(ros_domain, tmp_path):
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = record(procs, tmp_path / 'term')
        pub = procs.python('publisher', PUBLISHER, '--steps', '200')
        assert pub.wait(60) == 0, procs.log(pub)
        assert procs.stop(rec, signal.SIGTERM) == 0, procs.log(rec)
    finally:
        procs.close()
    assert bag_cli.verify(tmp_path / 'term') == []
    counts = bh.rosbags_counts(tmp_path / 'term')
    assert all(counts[name] == 200 for name in topics.LAYOUTS), counts


def test_sigkill_loses_at_most_one_rotation_interval(ros_domain, tmp_path):
    rotate = 1.0
    bag = tmp_path / 'killed'
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = record(procs, bag, f'rotate_s:={rotate}')
        pub = procs.python('publisher', PUBLISHER, '--steps', '800')
        procs.wait_log(pub, 'start')
        started = time.monotonic()
        time.sleep(4.5)
        rec.send_signal(signal.SIGKILL)
        killed_after = time.monotonic() - started
        assert rec.wait(10) == -signal.SIGKILL
        assert pub.wait(60) == 0, procs.log(pub)
    finally:
        procs.close()
    meta = bagmeta.read_metadata(bag)
    listed = meta['relative_file_paths']
    assert len(listed) >= 2
    # Every finished part is complete for both readers; the open one is left out.
    for name in listed:
        bagmeta.scan_part(bag / name)
    unlisted = sorted({p.name for p in bag.glob('*.mcap')} - set(listed))
    assert len(unlisted) <= 1
    by_rosbags = bh.rosbags_counts(bag)
    assert by_rosbags == bh.mcap_counts(bag)
    assert bag_cli.verify(bag) == []
    for name in topics.LAYOUTS:
        stamps = bh.rosbags_stamps(bag, name)
        # Contiguous from step 0, up to within one rotation interval (plus the rotation
        # check's 0.1 s spin period and a scheduling margin) of the kill.
        assert stamps == pytest.approx([k * DT for k in range(len(stamps))], abs=1e-12)
        lost_s = killed_after - (stamps[-1] + DT)
        assert lost_s <= rotate + 0.35, (name, lost_s)
    # reindex keeps the finished parts and reports the never-closed one. The kill can
    # fall between closing a part and listing it: that part is finished and reindex
    # keeps it too (replayed in test_bag_meta.py without a graph).
    res = bagmeta.reindex(bag)
    recovered = [n for n in res['included'] if n not in listed]
    assert res['included'][:len(listed)] == listed and set(recovered) <= set(unlisted)
    for name in recovered:
        bagmeta.scan_part(bag / name)
    assert sorted(res['skipped']) == sorted(set(unlisted) - set(recovered))


def test_best_effort_publisher_is_recorded(ros_domain, tmp_path):
    """A best-effort publisher (a hardware driver may use one) gets a compatible subscription."""
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = record(procs, tmp_path / 'be')
        pub = procs.python('publisher', PUBLISHER, '--steps', '200',
                           '--best-effort', '/plant/state')
        assert pub.wait(60) == 0, procs.log(pub)
        assert procs.stop(rec, signal.SIGINT) == 0
        assert '/plant/state: re-subscribing as BEST_EFFORT' in procs.log(rec)
    finally:
        procs.close()
    meta = bagmeta.read_metadata(tmp_path / 'be')
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in meta['topics_with_message_count']}
    assert qos['/plant/state'][0]['reliability'] == 'best_effort'
    assert qos['/plant/uncertainty'][0]['reliability'] == 'reliable'
    # Best effort on loopback at 100 Hz: nothing lost here, but it is not guaranteed.
    assert bh.rosbags_counts(tmp_path / 'be')['/plant/state'] >= 190


def test_replay_topics_remap_offset_clock(ten_second_bag, ros_domain, tmp_path):
    out = tmp_path / 'played'
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = record(procs, out, "regex:=^/replayed/|^/clock$", 'discovery_s:=0.2')
        play = procs.start('replay', [
            bh.exe('replay'), ten_second_bag['bag'], '--rate', '4', '--start-offset', '2.0',
            '--topics', '/plant/state', '--remap', '/plant/state:=/replayed/state',
            '--clock', '--wait-for-subscribers', '--delay', '0.5'])
        assert play.wait(60) == 0, procs.log(play)
        assert procs.stop(rec, signal.SIGINT) == 0
    finally:
        procs.close()
    counts = bh.rosbags_counts(out)
    assert set(counts) == {'/replayed/state', '/clock'}
    stamps = bh.rosbags_stamps(out, '/replayed/state')
    clock = clock_times(out)
    # /clock is the playback position: from the offset on, never back, never past the end.
    assert len(clock) >= len(stamps)
    assert all(a <= b for a, b in zip(clock, clock[1:]))
    bag_start, bag_end = bag_span(ten_second_bag['bag'])
    assert bag_start + 2e9 <= clock[0] and clock[-1] <= bag_end
    # The offset counts from the bag's start (its first message, of any topic), as in
    # ros2 bag play: the first replayed state is the first one logged >= start + 2 s.
    from rosbags.rosbag2 import Reader
    with Reader(ten_second_bag['bag']) as reader:
        conns = [c for c in reader.connections if c.topic == '/plant/state']
        first = next(bagmeta.stamp_of(c.msgtype, raw) for c, t, raw in
                     reader.messages(connections=conns) if t >= reader.start_time + 2e9)
    assert stamps[0] == first
    assert stamps == pytest.approx([stamps[0] + k * DT for k in range(len(stamps))],
                                   abs=1e-9)
    assert stamps[-1] == pytest.approx(9.99)
    assert f'published {len(stamps)} messages' in procs.log(play)


def clock_times(bag) -> list:
    """The /clock values (ns) of a bag in log-time order."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == '/clock']
        return [(m.clock.sec * 1_000_000_000 + m.clock.nanosec) for m in (
            store.deserialize_cdr(raw, c.msgtype) for c, _t, raw in
            reader.messages(connections=conns))]


def bag_span(bag):
    """(start, end) log times of a bag, ns."""
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        return reader.start_time, reader.end_time


def test_replay_refuses_bad_arguments(tmp_path):
    import subprocess
    for args in (['--rate', '0'], ['--rate', 'nan'], ['--rate', '1e300'], ['--remap', 'nope'],
                 ['--playback-duration', '-1'], ['--topics', '/not/there']):
        res = subprocess.run([bh.exe('replay'), str(tmp_path / 'missing'), *args],
                             capture_output=True, text=True, timeout=30)
        assert res.returncode == 2, (args, res.stdout, res.stderr)


@pytest.mark.parametrize('params, says', [
    (['custom_data:=mode=dsmc'], "parameter 'custom_data' = 'mode=dsmc' is refused: not a "
                                 'string array'),
    (["custom_data:=['nokey']"], "parameter 'custom_data' = ['nokey'] is refused: entry "
                                 "'nokey' is not 'key=value' (rule: "),
    (["params_files:=['no/such.yaml']"], "parameter 'params_files' = ['no/such.yaml'] is "
                                         "refused: entry 'no/such.yaml' is not a readable file"),
    (['rotate_s:=-1.0'], "parameter 'rotate_s' = -1.0 is refused: negative (rule: finite "
                         'and >= 0)'),
    (['depth:=0'], "parameter 'depth' = 0 is refused: not positive (rule: an integer > 0)"),
    (['regex:=(unclosed'], "parameter 'regex' = '(unclosed' is refused: not a regular "
                           'expression'),
    (['recorder:rotat_s:=1.0'], "parameter 'rotat_s' is refused: unknown parameter of "
                                'recorder'),
    (['qos_overrides./plant/state.subscription.depth:=5'],
     "parameter 'qos_overrides./plant/state.subscription.depth' is refused: qos_overrides"),
])
def test_recorder_refuses_bad_parameters(ros_domain, tmp_path, params, says):
    import subprocess
    argv = [bh.exe('recorder'), '--ros-args', '-p', f'output:={tmp_path / "bad"}']
    for p in params:
        argv += ['-p', p]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=30,
                         env=rosgraph.ros_env(ros_domain), cwd=bh.ROOT)
    assert res.returncode == 2, res.stderr
    assert says in res.stderr
    assert not (tmp_path / 'bad').exists()


def test_recorder_refuses_existing_output(ros_domain, tmp_path):
    import subprocess
    (tmp_path / 'exists').mkdir()
    res = subprocess.run([bh.exe('recorder'), '--ros-args', '-p',
                          f'output:={tmp_path / "exists"}'], capture_output=True, text=True,
                         timeout=30, env=rosgraph.ros_env(ros_domain))
    assert res.returncode == 2 and 'exists already' in res.stderr


def test_pause_resume_split_services(ros_domain, tmp_path):
    """Start paused, resume, split once, pause: only the resumed stretch is written."""
    caller = bh.ROOT / 'tests' / 'bag_call.py'
    bag = tmp_path / 'svc'
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = record(procs, bag, 'start_paused:=true', 'rotate_s:=0.0')
        # 24 s of publishing: each service call below starts a Python process, which
        # takes seconds on a loaded 2-core machine; the pause must come before the end.
        pub = procs.python('publisher', PUBLISHER, '--steps', '2400')
        procs.wait_log(pub, 'start')
        time.sleep(0.5)
        calls = [('/recorder/is_paused', 'True'), ('/recorder/resume', 'True')]
        c = procs.python('call1', caller, *[n for n, _ in calls])
        assert c.wait(30) == 0, procs.log(c)
        time.sleep(0.5)
        c = procs.python('call2', caller, '/recorder/split_bagfile')
        assert c.wait(30) == 0, procs.log(c)
        time.sleep(0.5)
        c = procs.python('call3', caller, '/recorder/pause', '/recorder/is_paused')
        assert c.wait(30) == 0, procs.log(c)
        paused_at = time.monotonic()
        assert pub.wait(60) == 0
        assert time.monotonic() - paused_at > 0.5, 'paused too late for this test'
        assert procs.stop(rec, signal.SIGINT) == 0
        log = procs.log(rec)
    finally:
        procs.close()
    out = ''.join(procs.log(p) for p in procs.procs if p.name.startswith('call'))
    assert '/recorder/is_paused True paused' in out
    assert '/recorder/resume True resumed' in out
    assert '/recorder/split_bagfile True finished svc_0.mcap' in out
    assert '/recorder/pause True paused' in out
    assert 'not written while paused' in log
    meta = bagmeta.read_metadata(bag)
    assert meta['relative_file_paths'] == ['svc_0.mcap', 'svc_1.mcap']
    assert bag_cli.verify(bag) == []
    stamps = bh.rosbags_stamps(bag, '/plant/state')
    # One contiguous stretch, starting after step 0 and ending before the last step.
    assert 0.5 < stamps[0] and stamps[-1] < 23.9 and len(stamps) > 50
    assert stamps == pytest.approx([stamps[0] + k * DT for k in range(len(stamps))],
                                   abs=1e-9)
    report = json.loads((bag / bagmeta.REPORT_FILE).read_text())
    assert report['/plant/state']['gaps'] == 0
