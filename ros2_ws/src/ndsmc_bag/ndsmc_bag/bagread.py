"""Reading an ndsmc bag: its rosbag2 parts and the ndsmc topics decoded by their layouts.

`read_bag(path, topic_names)` opens a bag (a rosbag2 directory with metadata.yaml and
one or more storage files, MCAP or sqlite3, a bare ``.mcap`` file, or a directory of
``.mcap`` parts whose metadata.yaml is missing because the recorder was killed), reads
every message of the named ndsmc topics (std_msgs/Float64MultiArray), checks each
message's ``layout.dim[0].label`` against the layouts of ``ndsmc_core.topics`` and
returns a `BagContents`: per topic the good messages (`TopicData`), the messages left
out (`REJECT_REASONS`), the counts of the other topics, ``custom_data`` and what the
bag is made of. :func:`recorded_params` reads the parameter files the recorder stored
in ``custom_data``. Joining the topics into the signals of a run is the analysis'
(``ndsmc_analysis.signals``).

Decoding: the first message of each connection (and of each distinct message size) is
deserialized by rosbags' typestore and its label matched to a layout; every other
message is checked to carry byte-for-byte the same layout header, and the data of all
of them is read in one vectorised step. A message whose header differs is deserialized
on its own. So a 10 min bag needs no Python work per message besides the read itself.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from ndsmc_core import topics
import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

__all__ = ['BagError', 'TopicData', 'BagContents', 'read_bag', 'MSGTYPE', 'REJECT_REASONS',
           'recorded_params']

MSGTYPE = 'std_msgs/msg/Float64MultiArray'

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class BagError(ValueError):
    """The input is not an ndsmc bag, or lacks what the analysis needs.

    The message names what was wrong and what was expected.
    """


@dataclass
class TopicData:
    """All messages of one ndsmc topic, in log-time order.

    Attributes
    ----------
    layout : topics.Layout
        The layout every message's label matched.
    log_ns : ndarray of int64
        Receive (log) time of each message, ns since the epoch.
    rows : ndarray, shape (n, layout.size)
        The message data.
    """

    layout: topics.Layout
    msgtype: str
    log_ns: np.ndarray
    rows: np.ndarray
    #: Fields NaN in part of the messages: /controller/internals of a run that switched
    #: into or out of dsmc_ltro holds both layouts (the LTRO fields only in its segments).
    optional: Tuple[str, ...] = ()

    @property
    def topic(self) -> str:
        return self.layout.topic

    @property
    def count(self) -> int:
        return int(self.rows.shape[0])

    @property
    def t(self) -> np.ndarray:
        return self.rows[:, 0]

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, self.layout.index(name)]

    def columns(self) -> Dict[str, np.ndarray]:
        return self.layout.columns(self.rows)


@dataclass
class BagContents:
    """The ndsmc topics of one bag, decoded, and what the bag says about itself.

    Attributes
    ----------
    topics : dict
        Topic -> `TopicData` of its good messages, in the order of ``topic_names``;
        a topic without a good message is absent.
    other_topics : dict
        Every other topic of the bag -> (message type, message count).
    rejected : dict
        Topic -> reason (`REJECT_REASONS`) -> count of the messages left out.
    custom_data : dict
        ``custom_data`` of metadata.yaml; empty for parts read without it.
    bag : dict
        What the bag is made of: ``metadata`` (read through metadata.yaml), ``paths``
        opened, ``storage_files``, ``size_bytes``, ``ros_distro``, ``start_ns`` and
        ``end_ns`` (None for a bag without messages).
    warnings : list of str
        What was skipped or left out, and why.
    """

    topics: Dict[str, TopicData]
    other_topics: Dict[str, Tuple[str, int]]
    rejected: Dict[str, Dict[str, int]]
    custom_data: Dict[str, str]
    bag: Dict[str, object]
    warnings: List[str]


def _storage_paths(path: Path) -> Tuple[List[Path], bool]:
    """Return the paths to open, and whether they form one rosbag2 directory."""
    if not path.exists():
        raise BagError(f'{path}: no such file or directory; expected a rosbag2 bag '
                       f'directory (with metadata.yaml) or an .mcap file')
    if path.is_dir():
        if (path / 'metadata.yaml').is_file():
            return [path], True
        parts = sorted(path.glob('*.mcap'), key=_part_key)
        if parts:
            return parts, False
        raise BagError(f'{path}: not a bag: no metadata.yaml and no .mcap file in it; '
                       f'expected a rosbag2 bag directory')
    if path.suffix == '.mcap':
        return [path], False
    if path.name == 'metadata.yaml':
        return [path.parent], True
    raise BagError(f'{path}: not a bag: expected a rosbag2 bag directory (with '
                   f'metadata.yaml) or an .mcap file, got a {path.suffix or "plain"} file')


def _part_key(p: Path):
    """Sort ``name_10.mcap`` after ``name_9.mcap``."""
    stem = p.stem
    head, _, tail = stem.rpartition('_')
    return (head, int(tail)) if tail.isdigit() else (stem, -1)


def _open_reader(p: Path) -> Reader:
    try:
        reader = Reader(p)
        reader.open()
    except BagError:
        raise
    except Exception as exc:  # rosbags raises ReaderError, KeyError, OSError, struct errors
        raise BagError(f'{p}: cannot be read as a rosbag2 bag ({type(exc).__name__}: '
                       f'{exc}); expected a rosbag2 MCAP or sqlite3 bag') from None
    return reader


#: Why a message is left out of the analysis (metrics.json ``messages_rejected``).
REJECT_REASONS = {
    'undecodable': 'does not deserialize as std_msgs/msg/Float64MultiArray',
    'data_offset': 'layout.data_offset is not 0',
    'unknown_label': 'layout label is not one of ndsmc_core.topics for this topic',
    'no_label': 'no layout label, and its size fits no single layout of the topic',
    'wrong_size': 'number of values differs from what its label says',
    'other_layout': 'a valid layout, but not the one the rest of the topic has',
    'non_finite': 'a NaN or infinite value',
    'stamp_outlier': 'stamp far outside the run (e.g. 1e12 among stamps of seconds)',
}


class _Rejected(Exception):
    """One message fails the layout check; ``reason`` is a key of REJECT_REASONS."""

    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason = reason


#: Layouts one topic may mix (a run switching into or out of dsmc_ltro): the wide one
#: extends the narrow one's fields; the rows take the wide layout, NaN where absent.
_MIXABLE = {topics.INTERNALS.topic: (topics.INTERNALS, topics.INTERNALS_LTRO)}


class _RawTopic:
    """The raw messages of one topic as read: one byte buffer, their lengths, log times.

    Held as a list of ``bytes`` (and of ints) a long bag took twice its payload: each
    small object's header and the list's pointer (a 10 min bag at 100 Hz, 420,000
    messages of 60 bytes on average: 53 MB of bytes objects and 14 MB of ints).
    """

    def __init__(self):
        self.buf = bytearray()
        self.lengths = array('q')
        self.log_ns = array('q')

    def add(self, log_ns: int, raw: bytes) -> None:
        self.buf += raw
        self.lengths.append(len(raw))
        self.log_ns.append(log_ns)


def _decode(topic: str, raw_topic: _RawTopic, warn: List[str], rejected: Dict[str, int]):
    """Decode all raw messages of one topic; see the module docstring.

    Messages that fail the layout check, carry a non-finite value or an outlying stamp
    are left out and counted in ``rejected`` (reason -> count). Returns ``(layout,
    log_ns, rows)`` of the good messages in log-time order, or None if none is good.
    """
    lengths = np.frombuffer(raw_topic.lengths, dtype=np.int64)
    log_ns = np.frombuffer(raw_topic.log_ns, dtype=np.int64)
    n = lengths.size
    offsets = np.zeros(n, dtype=np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    whole = memoryview(raw_topic.buf)
    lay_of: List[Optional[topics.Layout]] = [None] * n
    data_of: Dict[int, np.ndarray] = {}
    blocks = []   # (indices, layout, rows) decoded in one vectorised step
    first_detail: Dict[str, str] = {}

    def raw(i: int) -> bytes:
        return bytes(whole[offsets[i]:offsets[i] + lengths[i]])

    def one(i):
        try:
            lay_of[i], data_of[i] = _decode_one(topic, raw(i), warn)
        except _Rejected as rej:
            rejected[rej.reason] = rejected.get(rej.reason, 0) + 1
            first_detail.setdefault(rej.reason, str(rej))

    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        i0 = int(idx[0])
        one(i0)
        layout = lay_of[i0]
        if layout is None or idx.size == 1:
            for i in idx[1:]:
                one(int(i))
            continue
        nbytes = 8 * layout.size
        head = int(length) - nbytes
        if idx.size == n:      # every message of the topic is this long: the buffer as is
            buf = np.frombuffer(raw_topic.buf, dtype=np.uint8)
        else:
            buf = np.frombuffer(b''.join(whole[o:o + length] for o in offsets[idx]),
                                dtype=np.uint8)
        buf = buf.reshape(idx.size, int(length))
        same = np.all(buf[:, :head] == buf[0, :head], axis=1)
        dtype = '<f8' if buf[0, 1] == 1 else '>f8'
        good = idx[same]
        rows = np.ascontiguousarray(buf[same, head:]).view(dtype).reshape(-1, layout.size)
        blocks.append((good, layout, rows.astype(float)))
        for i in good:
            lay_of[int(i)] = layout
        data_of.pop(i0, None)
        for i in idx[~same]:
            one(int(i))
    # The topic's layout: the one most of its messages carry (ties: the first logged).
    votes: Dict[str, List[int]] = {}
    order_log = np.argsort(log_ns, kind='stable')
    for i in order_log:
        lay = lay_of[int(i)]
        if lay is not None:
            votes.setdefault(lay.label, []).append(int(i))
    if not votes:
        _warn_rejected(topic, rejected, first_detail, warn)
        return None
    label = max(votes, key=lambda k: (len(votes[k]), -votes[k][0]))
    layout = next(lay_of[i] for i in votes[label])
    accepted = (layout,)
    optional: Tuple[str, ...] = ()
    mix = _MIXABLE.get(topic)
    if mix is not None and set(votes) == {lay.label for lay in mix}:
        # a switching run: both internals layouts are the topic's; LTRO fields optional
        accepted = mix
        layout = mix[1]
        optional = mix[1].fields[mix[0].size:]
        label = None
    other = sum(len(v) for k, v in votes.items() if k != label and label is not None)
    if other:
        rejected['other_layout'] = rejected.get('other_layout', 0) + other
        first_detail.setdefault('other_layout', f'{topic}: layouts {sorted(votes)}; '
                                                f'{label!r} kept')
    keep = np.zeros(n, dtype=bool)
    rows_out = np.full((n, layout.size), np.nan)
    for idx_b, lay_b, rows_b in blocks:
        if lay_b in accepted:
            rows_out[idx_b, :lay_b.size] = rows_b
            keep[idx_b] = True
    for i, data in data_of.items():
        if lay_of[i] in accepted:
            rows_out[i, :lay_of[i].size] = data
            keep[i] = True
    if layout is topics.PLANT_TIMING:
        # NaN is a value of /plant/timing: the arrival of a command that never came.
        finite = np.isfinite(rows_out[:, 0])
    else:
        finite = np.isfinite(rows_out[:, :layout.size - len(optional)]).all(axis=1)
    bad = keep & ~finite
    if bad.any():
        rejected['non_finite'] = rejected.get('non_finite', 0) + int(bad.sum())
        cols = sorted({layout.fields[j] for j in np.flatnonzero(
            (~np.isfinite(rows_out[bad])).any(axis=0))})
        first_detail.setdefault('non_finite', f'{topic}: non-finite values in {cols}')
    keep &= finite
    out = _stamp_outliers(rows_out[:, 0], keep)
    if out.any():
        rejected['stamp_outlier'] = rejected.get('stamp_outlier', 0) + int(out.sum())
        first_detail.setdefault('stamp_outlier', f'{topic}: stamp '
                                                 f'{rows_out[np.flatnonzero(out)[0], 0]:g} s')
    keep &= ~out
    _warn_rejected(topic, rejected, first_detail, warn)
    if not keep.any():
        return None
    sel = np.flatnonzero(keep)
    log = log_ns[sel]
    order = np.argsort(log, kind='stable')
    return layout, log[order], rows_out[sel][order], optional


def _stamp_outliers(t: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Flag the stamps far outside the bulk of the topic's stamps.

    Robust: 1st-99th percentile, then a margin of that span, at least 1 s. A run with a
    gap or a restarted clock keeps all its stamps, a lone 1e12 among seconds does not.
    """
    out = np.zeros(t.size, dtype=bool)
    if keep.sum() < 10:
        return out
    lo, hi = np.percentile(t[keep], [1.0, 99.0])
    margin = max(1.0, hi - lo)
    out[keep] = (t[keep] < lo - margin) | (t[keep] > hi + margin)
    return out


def _warn_rejected(topic, rejected, detail, warn) -> None:
    if rejected:
        parts = ', '.join(f'{k} {v}' for k, v in sorted(rejected.items()))
        eg = '; '.join(detail[k] for k in sorted(detail))
        warn.append(f'{topic}: {sum(rejected.values())} message(s) rejected ({parts}) and '
                    f'left out of the analysis; e.g. {eg}')


def _decode_one(topic: str, raw: bytes, warn: List[str]) -> Tuple[topics.Layout, np.ndarray]:
    """Deserialize one message and check its layout; raise _Rejected if it fails."""
    try:
        msg = _TYPESTORE.deserialize_cdr(raw, MSGTYPE)
    except Exception as exc:
        raise _Rejected('undecodable', f'{topic}: a message does not deserialize as '
                                       f'{MSGTYPE} ({exc})') from None
    data = np.asarray(msg.data, dtype=float)
    dims = msg.layout.dim
    if msg.layout.data_offset != 0:
        raise _Rejected('data_offset', f'{topic}: data_offset {msg.layout.data_offset}; '
                                       f'expected 0')
    if dims and dims[0].label:
        try:
            layout = topics.layout_for_label(topic, dims[0].label)
        except topics.LayoutError as exc:
            raise _Rejected('unknown_label', str(exc)) from None
    else:
        # A hand-written publisher without a label: accepted when the size is unambiguous.
        fits = [lay for lay in (*topics.LAYOUTS.values(), topics.INTERNALS_LTRO)
                if lay.topic == topic and lay.size == data.size]
        if len(fits) != 1:
            raise _Rejected('no_label', f'{topic}: message without layout label and '
                                        f'{data.size} values; expected the label of '
                                        f'ndsmc_core.topics')
        layout = fits[0]
        msg_ = f'{topic}: messages carry no layout label; read by size as {layout.label!r}'
        if msg_ not in warn:
            warn.append(msg_)
    if data.size != layout.size:
        raise _Rejected('wrong_size', f'{topic}: label says {layout.size} fields '
                                      f'({layout.label}) but the message has {data.size} '
                                      f'values')
    return layout, data


def recorded_params(custom: Dict[str, str], node_name: str):
    """Return what ``node_name`` took from the parameter files the bag records.

    The recorder stores each file's text as ``params:<name>`` and their order as
    ``params_files`` (a JSON list); they are merged as ROS merges the files, in that
    order, later files winning and in each the node's own section over ``/**``
    (:func:`ndsmc_core.params.load_texts`, the loader of the nodes' files). A bag without
    ``params_files`` gives them in the order its ``custom_data`` lists them.

    Returns
    -------
    ndsmc_core.params.ParamValues
        Empty if the bag records no file.

    Raises
    ------
    ndsmc_core.params.ParameterError
        A recorded text is not a parameter file.
    """
    import json

    from ndsmc_core import params
    keys = [k for k in custom if k.startswith('params:')]
    try:
        order = [f'params:{n}' for n in json.loads(custom.get('params_files', '[]'))]
    except (TypeError, ValueError):
        order = []
    if sorted(order) == sorted(keys):
        keys = order
    return params.load_texts([(k[len('params:'):], custom[k]) for k in keys], node_name)


def _storage_files(path: Path, paths: Sequence[Path], is_dir_bag: bool) -> List[Path]:
    if not is_dir_bag:
        return list(paths)
    return sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3', '.zstd'))


def read_bag(path, topic_names: Sequence[str]) -> BagContents:
    """Read and decode the ndsmc topics ``topic_names`` of a bag.

    Parameters
    ----------
    path : path-like
        A rosbag2 bag directory, a bare .mcap file, or a directory of .mcap parts.
    topic_names : sequence of str
        The ndsmc topics to read (std_msgs/msg/Float64MultiArray, layouts of
        ``ndsmc_core.topics``), in the order of `BagContents.topics`; the other topics
        are only counted.

    Returns
    -------
    BagContents

    Raises
    ------
    BagError
        Not a bag, unreadable, or one of ``topic_names`` of another message type.
    """
    path = Path(path)
    wanted = tuple(topic_names)
    paths, is_dir_bag = _storage_paths(path)
    warn: List[str] = []
    custom: Dict[str, str] = {}
    per_topic_raw: Dict[str, _RawTopic] = {}
    msgtypes: Dict[str, str] = {}
    other: Dict[str, Tuple[str, int]] = {}
    bag_info: Dict[str, object] = {'storage': None, 'files': [], 'ros_distro': None,
                                   'metadata': is_dir_bag}
    starts, ends = [], []
    if not is_dir_bag and path.is_dir():
        warn.append(f'{path}: no metadata.yaml (recorder killed?); read the {len(paths)} '
                    f'.mcap part(s) directly; custom_data unknown')
    for p in paths:
        try:
            reader = _open_reader(p)
        except BagError as err:
            if is_dir_bag or len(paths) == 1:
                raise
            warn.append(f'{p.name}: skipped, not a finished bag part ({err})')
            continue
        try:
            meta = getattr(reader.storage, 'metadata', None)
            if is_dir_bag and meta is not None and meta.custom:
                custom.update({str(k): str(v) for k, v in meta.custom.items()})
            bag_info['ros_distro'] = bag_info['ros_distro'] or reader.ros_distro
            if reader.message_count:
                starts.append(reader.start_time)
                ends.append(reader.end_time)
            conns = []
            for conn in reader.connections:
                if conn.topic in wanted:
                    if conn.msgtype != MSGTYPE:
                        raise BagError(f'{p}: topic {conn.topic} has type {conn.msgtype}; '
                                       f'expected {MSGTYPE}')
                    conns.append(conn)
                    msgtypes[conn.topic] = conn.msgtype
            for conn in reader.connections:
                if conn.topic not in wanted:
                    typ, cnt = other.get(conn.topic, (conn.msgtype, 0))
                    other[conn.topic] = (typ, cnt)
            if conns:
                for conn, ts, raw in reader.messages(connections=conns):
                    acc = per_topic_raw.get(conn.topic)
                    if acc is None:
                        acc = per_topic_raw[conn.topic] = _RawTopic()
                    acc.add(ts, raw)
            # Counts of the other topics from the reader's index, without reading them.
            for conn in reader.connections:
                if conn.topic not in wanted:
                    typ, cnt = other[conn.topic]
                    other[conn.topic] = (typ, cnt + int(conn.msgcount))
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f'{p}: reading failed ({type(exc).__name__}: {exc}); the file is '
                           f'damaged or not a rosbag2 bag') from None
        finally:
            reader.close()
    bag_info['paths'] = [str(p) for p in paths]
    bag_info['storage_files'] = _storage_files(path, paths, is_dir_bag)
    bag_info['size_bytes'] = int(sum(f.stat().st_size for f in bag_info['storage_files']))
    bag_info['start_ns'] = int(min(starts)) if starts else None
    bag_info['end_ns'] = int(max(ends)) if ends else None

    tdata: Dict[str, TopicData] = {}
    rejected: Dict[str, Dict[str, int]] = {}
    for topic in wanted:
        if topic in per_topic_raw:
            rej: Dict[str, int] = {}
            got = _decode(topic, per_topic_raw.pop(topic), warn, rej)
            if rej:
                rejected[topic] = dict(sorted(rej.items()))
            if got is not None:
                layout, log, rows, optional = got
                tdata[topic] = TopicData(layout=layout, msgtype=msgtypes[topic], log_ns=log,
                                         rows=rows, optional=optional)
    return BagContents(topics=tdata, other_topics=other, rejected=rejected, custom_data=custom,
                       bag=bag_info, warnings=warn)
