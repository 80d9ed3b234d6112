"""ndsmc_bag.bagmeta without ROS: CDR stamps, gap report, parts, reindex, verify."""

import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from ndsmc_bag import bag_cli, bagmeta
from ndsmc_core import topics

STORE = get_typestore(Stores.ROS2_JAZZY)
F64 = STORE.types['std_msgs/msg/Float64MultiArray']
DIM = STORE.types['std_msgs/msg/MultiArrayDimension']
LAYOUT = STORE.types['std_msgs/msg/MultiArrayLayout']


def f64(label, data):
    import numpy as np
    n = len(data)
    msg = F64(layout=LAYOUT(dim=[DIM(label=label, size=n, stride=n)] if label is not None
                            else [], data_offset=0), data=np.array(data, dtype=float))
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))


@pytest.mark.parametrize('label', [None, '', 't', 't,x1,x2', topics.INTERNALS_LTRO.label])
@pytest.mark.parametrize('t', [0.0, 0.01, 1234.5678])
def test_stamp_read_from_cdr_for_any_label_length(label, t):
    assert bagmeta.stamp_of(bagmeta.FLOAT64_MULTIARRAY, f64(label, [t, 1.0, 2.0])) == t


def test_stamp_of_clock_and_empty_and_unknown():
    clock = STORE.types['rosgraph_msgs/msg/Clock']
    time_ = STORE.types['builtin_interfaces/msg/Time']
    raw = bytes(STORE.serialize_cdr(clock(clock=time_(sec=12, nanosec=340_000_000)),
                                    'rosgraph_msgs/msg/Clock'))
    assert bagmeta.stamp_of(bagmeta.CLOCK, raw) == pytest.approx(12.34, abs=1e-12)
    assert bagmeta.stamp_of(bagmeta.FLOAT64_MULTIARRAY, f64('t', [])) is None
    assert bagmeta.stamp_of('std_msgs/msg/String', b'\x00\x01\x00\x00') is None
    assert bagmeta.stamp_of(bagmeta.FLOAT64_MULTIARRAY, b'\x00\x01') is None


def test_gap_tracker_counts_missing_steps():
    g = bagmeta.GapTracker(0.01)
    for k in [0, 1, 2, 5, 6, 6, 10]:
        g.update(k * 0.01)
    r = g.report()
    assert r['count'] == 7
    assert r['gaps'] == 2 and r['missing'] == 2 + 3
    assert r['non_increasing'] == 1
    assert r['gap_list'] == [[0.02, 0.05], [0.06, 0.1]]


def test_gap_tracker_late_message_fills_its_gap():
    g = bagmeta.GapTracker(0.01)
    for k in [0, 1, 3, 4, 2, 5, 9, 7]:
        g.update(k * 0.01)
    r = g.report()
    assert r['count'] == 8 and r['late'] == 2 and r['non_increasing'] == 0
    assert r['gaps'] == 2 and r['missing'] == 2   # 6 and 8 never came
    assert r['gap_list'] == [[0.05, 0.07], [0.07, 0.09]]


def test_gap_tracker_receive_times_aperiodic():
    g = bagmeta.GapTracker(0.01, source='receive')
    for k in range(5):
        g.update(k * 1.0)
    r = g.report()
    assert r['periodic'] is False and r['missing'] is None


def write_bag(tmp_path, name, parts, close_last=True):
    """A split bag written with PartWriter: ``parts`` = messages per part."""
    bag = tmp_path / name
    bag.mkdir()
    msgdef, _ = STORE.generate_msgdef(bagmeta.FLOAT64_MULTIARRAY, ros_version=2)
    entry = bagmeta.TopicEntry('/plant/state', bagmeta.FLOAT64_MULTIARRAY,
                               STORE.hash_rihs01(bagmeta.FLOAT64_MULTIARRAY),
                               [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                                 'durability': 'volatile',
                                 'deadline': {'sec': 0, 'nsec': 0},
                                 'lifespan': {'sec': 0, 'nsec': 0},
                                 'liveliness': 'automatic',
                                 'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
                                 'avoid_ros_namespace_conventions': False}])
    finished, k = [], 0
    custom = {'mode': 'dsmc'}
    for i, n in enumerate(parts):
        part = bagmeta.PartWriter(bag, bagmeta.part_name(name, i))
        part.add_topic(entry, msgdef)
        for _ in range(n):
            part.write('/plant/state', k * 10_000_000, f64('t,x1,x2', [k * 0.01, 0, 0]))
            k += 1
        entry.message_count += n
        if i == len(parts) - 1 and not close_last:
            part._storage.bio.flush()  # what a killed recorder leaves: header, no summary
            entry.message_count -= n
            break
        finished.append(part.close([entry], custom))
        bagmeta.write_metadata(bag, bagmeta.metadata_dict(finished, [entry], custom))
    return bag


def test_split_parts_read_by_rosbags_and_verify_ok(tmp_path):
    from rosbags.rosbag2 import Reader
    bag = write_bag(tmp_path, 'b', [3, 4, 5])
    with Reader(bag) as reader:
        assert reader.message_count == 12
        assert sum(1 for _ in reader.messages()) == 12
    assert bag_cli.verify(bag) == []
    meta = bagmeta.read_metadata(bag)
    assert meta['relative_file_paths'] == ['b_0.mcap', 'b_1.mcap', 'b_2.mcap']
    assert isinstance(meta['topics_with_message_count'][0]['topic_metadata']
                      ['offered_qos_profiles'], list)


def test_reindex_skips_the_unfinished_part_and_keeps_custom_data(tmp_path):
    bag = write_bag(tmp_path, 'k', [3, 4, 5], close_last=False)
    (bag / 'metadata.yaml').unlink()
    res = bagmeta.reindex(bag)
    assert res['included'] == ['k_0.mcap', 'k_1.mcap']
    assert list(res['skipped']) == ['k_2.mcap']
    meta = bagmeta.read_metadata(bag)
    assert meta['message_count'] == 7
    assert meta['custom_data']['mode'] == 'dsmc'
    assert 'k_2.mcap' in meta['custom_data']['ndsmc.reindex_skipped']
    assert bag_cli.verify(bag) == []


def test_reindex_keeps_a_part_finished_after_the_last_metadata_update(tmp_path):
    """A recorder killed between closing a part and listing it (the SIGKILL test's race).

    Replayed without a graph: three finished parts, metadata.yaml as it was before the
    third was listed. reindex lists the finished third part too: nothing recorded is lost.
    """
    (tmp_path / 'before').mkdir()
    old = write_bag(tmp_path / 'before', 'r', [3, 4])
    bag = write_bag(tmp_path, 'r', [3, 4, 5])
    (bag / 'metadata.yaml').write_text((old / 'metadata.yaml').read_text())
    assert bagmeta.read_metadata(bag)['relative_file_paths'] == ['r_0.mcap', 'r_1.mcap']
    res = bagmeta.reindex(bag)
    assert res['included'] == ['r_0.mcap', 'r_1.mcap', 'r_2.mcap']
    assert res['skipped'] == {}
    assert bagmeta.read_metadata(bag)['message_count'] == 12
    assert bag_cli.verify(bag) == []


def test_verify_finds_a_wrong_count(tmp_path):
    bag = write_bag(tmp_path, 'w', [3])
    doc = yaml.safe_load((bag / 'metadata.yaml').read_text())
    doc['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] = 4
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(doc))
    problems = bag_cli.verify(bag)
    assert any('/plant/state: metadata count 4' in p for p in problems)
    assert bag_cli.main(['verify', str(bag)]) == 1


def test_info_cli_prints_topics_and_custom_data(tmp_path, capsys):
    bag = write_bag(tmp_path, 'i', [2, 2])
    assert bag_cli.main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'Files:             i_0.mcap' in out and 'i_1.mcap' in out
    assert 'Topic: /plant/state | Type: std_msgs/msg/Float64MultiArray | Count: 4 |' in out
    assert 'mode: dsmc' in out
    assert bag_cli.main(['info', str(tmp_path / 'nope')]) == 2


def test_stored_file_names_hold_no_absolute_path(tmp_path, monkeypatch):
    """Parameter files are stored relative to the working directory, or by file name."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'cfg').mkdir()
    inside = tmp_path / 'cfg' / 'common.yaml'
    other = tmp_path.parent / 'elsewhere' / 'common.yaml'
    names = bagmeta.stored_file_names([str(inside), 'cfg/plant.yaml', str(other),
                                       '/x/y/common.yaml'])
    assert names == ['cfg/common.yaml', 'cfg/plant.yaml', 'common.yaml', 'common.yaml (2)']


def _reference_bags():
    import pathlib
    root = pathlib.Path(__file__).resolve().parents[1] / 'bags' / 'reference'
    return sorted(p for p in root.iterdir() if (p / 'metadata.yaml').exists())


def test_every_file_of_a_committed_bag_folder_is_listed_in_its_metadata():
    """A stale part in a bag folder is counted by any reader that opens the folder."""
    bags = _reference_bags()
    assert [b.name for b in bags] == ['dsmc', 'dsmc_ltro', 'smc']
    for bag in bags:
        meta = bagmeta.read_metadata(bag)
        listed = set(meta['relative_file_paths'])
        parts = {p.name for p in bag.glob('*.mcap')}
        assert parts == listed, (bag.name, sorted(parts - listed), sorted(listed - parts))
        others = {p.name for p in bag.iterdir()} - parts
        assert others <= {'metadata.yaml', bagmeta.REPORT_FILE}, (bag.name, others)


def test_no_committed_bag_stores_an_absolute_path():
    import json
    for bag in _reference_bags():
        custom = bagmeta.read_metadata(bag)['custom_data']
        names = [k[len('params:'):] for k in custom if k.startswith('params:')]
        assert names and json.loads(custom['params_files']) == names, bag.name
        for name in names:
            assert not name.startswith('/') and ':' not in name.split('/')[0], (bag.name, name)
