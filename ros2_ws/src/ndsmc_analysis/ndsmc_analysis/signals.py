"""Reading an ndsmc run from its rosbag2 bag, through the topic layouts.

`read_run(path)` opens a bag (a rosbag2 directory with metadata.yaml and one or more
storage files, a bare ``.mcap`` file, or a directory of ``.mcap`` parts whose
metadata.yaml is missing because the recorder was killed), reads every ndsmc topic
(std_msgs/Float64MultiArray), checks each message's ``layout.dim[0].label`` against the
layouts of ``ndsmc_core.topics`` and returns a `Run`:

- ``topics``: per topic, the message rows (n, layout size) and their receive (log) times;
- ``signals``: the per-step columns keyed like ``ndsmc-sim``'s samples.csv (``t``,
  ``x1``, ``x2``, ``g1`` ... ``v`` ... ``s1``, ``s2``), the topics joined on the stamp t
  (element 0 of every message), complete steps only (what the metrics use);
- ``record``: the same columns for every state step, NaN where another step topic has
  no message of that stamp (an outage: the plant's states go on, the command is
  missing), with ``complete`` (the mask that gives ``signals``) and ``v_applied`` (the
  command the plant applied over each step, held or not, from /plant/timing);
- ``timing``: the /plant/timing columns, or for a bag without that topic (hardware)
  the same columns rebuilt from the log times of state and command with equal stamps;
- ``counts``: messages expected (one per step per topic over the run's span of steps)
  and recorded, per topic and in total;
- ``custom_data`` (metadata.yaml) and the mode.

Decoding: the first message of each connection (and of each distinct message size) is
deserialized by rosbags' typestore and its label matched to a layout; every other
message is checked to carry byte-for-byte the same layout header, and the data of all
of them is read in one vectorised step. A message whose header differs is deserialized
on its own. So a 10 min bag needs no Python work per message besides the read itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple
import warnings as _warnings

from ndsmc_core import metrics as core_metrics, topics
import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

__all__ = ['BagError', 'TopicData', 'Run', 'read_run', 'STEP_TOPICS', 'MSGTYPE',
           'timing_from_log_times', 'MODES', 'REJECT_REASONS']

MSGTYPE = 'std_msgs/msg/Float64MultiArray'
MODES = ('smc', 'dsmc', 'dsmc_ltro')

#: Topics published once per control step, in graph order; their fields make ``signals``.
STEP_TOPICS = (topics.STATE.topic, topics.UNCERTAINTY.topic, topics.ESTIMATE.topic,
               topics.WEIGHTS.topic, topics.COMMAND.topic, topics.INTERNALS.topic)
#: Topics a run cannot be analysed without: the plant's state and its input.
REQUIRED_TOPICS = (topics.STATE.topic, topics.COMMAND.topic)
#: What is lost without each optional step topic (warning text).
#: (/plant/uncertainty is absent from every hardware bag: not warned, the report says it.)
_WITHOUT = {
    topics.ESTIMATE.topic: 'no neural observer estimate: obs_err_tail_max is null '
                           '(except dsmc_ltro), no estimate in the figures',
    topics.WEIGHTS.topic: 'no observer weights W',
    topics.INTERNALS.topic: 'no controller internals: s1, s2, u metrics are null, '
                            'Figs. 12-17 and 21-22 are not drawn',
}
_NDSMC_TOPICS = STEP_TOPICS + (topics.PLANT_TIMING.topic,)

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
class Run:
    """One run read from a bag. See the module docstring."""

    path: Path
    name: str
    mode: str
    dt: float
    custom_data: Dict[str, str]
    topics: Dict[str, TopicData]
    other_topics: Dict[str, Tuple[str, int]]
    signals: Dict[str, np.ndarray]
    signals_log_ns: Dict[str, np.ndarray]
    timing: Optional[Dict[str, np.ndarray]]
    timing_source: Optional[str]
    counts: Dict[str, object]
    bag: Dict[str, object]
    warnings: List[str] = field(default_factory=list)
    #: Messages left out: topic -> reason (REJECT_REASONS) -> count.
    rejected: Dict[str, Dict[str, int]] = field(default_factory=dict)
    #: Every state step, keyed like ``signals``: the other topics' columns NaN where the
    #: topic has no message of that stamp (a controller that was down, a lost message).
    record: Dict[str, np.ndarray] = field(default_factory=dict)
    #: Log times of ``record`` per step topic, ns; -1 where the topic has no message.
    record_log_ns: Dict[str, np.ndarray] = field(default_factory=dict)
    #: Over ``record``: True where the step is complete (so ``signals`` is
    #: ``record[complete]``).
    complete: Optional[np.ndarray] = None
    #: Over ``record``: the command v the plant applied over the step after the state
    #: (/plant/timing's ``command_stamp``: its own, a held one, 0 for none); NaN where
    #: unknown; None for a bag without /plant/timing.
    v_applied: Optional[np.ndarray] = None
    #: Over ``record``: state publication to the arrival of the step's own command [ms]
    #: (``ndsmc_core.metrics.loop_latency_ms`` of ``timing``); NaN where it did not
    #: arrive or the step has no timing; None without timing.
    latency_ms: Optional[np.ndarray] = None

    @property
    def has_truth(self) -> bool:
        """Return True if the bag holds the true uncertainty g (a simulator run)."""
        return topics.UNCERTAINTY.topic in self.topics

    @property
    def steps(self) -> int:
        return int(self.signals['t'].size)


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


def _decode(topic: str, log_ns: List[int], raws: List[bytes], warn: List[str],
            rejected: Dict[str, int]):
    """Decode all raw messages of one topic; see the module docstring.

    Messages that fail the layout check, carry a non-finite value or an outlying stamp
    are left out and counted in ``rejected`` (reason -> count). Returns ``(layout,
    log_ns, rows)`` of the good messages in log-time order, or None if none is good.
    """
    n = len(raws)
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    lay_of: List[Optional[topics.Layout]] = [None] * n
    data_of: Dict[int, np.ndarray] = {}
    blocks = []   # (indices, layout, rows) decoded in one vectorised step
    first_detail: Dict[str, str] = {}

    def one(i):
        try:
            lay_of[i], data_of[i] = _decode_one(topic, raws[i], warn)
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
        first = raws[i0]
        nbytes = 8 * layout.size
        head = int(length) - nbytes
        buf = np.frombuffer(b''.join(raws[i] for i in idx), dtype=np.uint8)
        buf = buf.reshape(idx.size, int(length))
        same = np.all(buf[:, :head] == buf[0, :head], axis=1)
        dtype = '<f8' if first[1] == 1 else '>f8'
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
    order_log = np.argsort(np.asarray(log_ns, dtype=np.int64), kind='stable')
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
    log = np.asarray(log_ns, dtype=np.int64)[sel]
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


def _unique_first(t: np.ndarray) -> np.ndarray:
    """Return the indices of the first occurrence of each stamp, in stamp order."""
    _, first = np.unique(t, return_index=True)
    return first


def _custom_mode(custom: Dict[str, str]) -> Optional[str]:
    mode = custom.get('mode')
    return mode.strip() if isinstance(mode, str) else None


def _positive(value) -> Optional[float]:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value > 0 else None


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


def _dt_from_custom(custom: Dict[str, str]) -> Optional[float]:
    """Return dt from ``custom_data``.

    A ``dt`` entry, else the ``dt`` plant_sim took from the recorded parameter files
    (:func:`recorded_params`); None if neither says it or a file does not parse.
    """
    from ndsmc_core import params
    dt = _positive(custom.get('dt'))
    if dt is not None:
        return dt
    try:
        return _positive(recorded_params(custom, 'plant_sim').get('dt'))
    except params.ParameterError:
        return None


def timing_from_log_times(t: np.ndarray, state_log_ns: np.ndarray,
                          command_log_ns: np.ndarray) -> Dict[str, np.ndarray]:
    """Rebuild /plant/timing columns from receive times (bags without /plant/timing).

    The state's receive time stands for its publication, the command's receive time
    (same stamp) for its arrival at the plant (design.md, "Timing and metrics"). Both
    are the recorder's take-up times (docs/bags.md), not the plant's: a recorder that
    was descheduled logs a burst of messages at one time, which makes a latency too
    small or too large, and the jitter includes the recorder's own. A command received
    after the next state is a missed deadline for ``compute_metrics`` (it compares
    against the next state's time).

    Parameters
    ----------
    t : ndarray
        Stamps of the steps, increasing.
    state_log_ns, command_log_ns : ndarray of int64
        Receive times of the state and command stamped ``t``.

    Returns
    -------
    dict
        Columns of ``topics.PLANT_TIMING`` (``command_stamp`` = ``t``), wall times in
        seconds since the first state's receive time.
    """
    t = np.asarray(t, dtype=float)
    # Seconds since the first state, not since the epoch: float64 keeps ns resolution
    # there (epoch seconds would round to 0.2 us); the metrics use differences only.
    ns0 = int(state_log_ns[0]) if len(state_log_ns) else 0
    pub = (np.asarray(state_log_ns, dtype=np.int64) - ns0) * 1e-9
    arr = (np.asarray(command_log_ns, dtype=np.int64) - ns0) * 1e-9
    return {'t': t, 'state_pub_wall': pub, 'command_arrival_wall': arr,
            'command_stamp': t.copy()}


def read_run(path, mode: Optional[str] = None) -> Run:
    """Read an ndsmc run from a bag.

    Parameters
    ----------
    path : path-like
        A rosbag2 bag directory, a bare .mcap file, or a directory of .mcap parts.
    mode : str, optional
        Controller mode; overrides the bag's ``custom_data['mode']``. Needed only for a
        bag that does not say its mode.

    Returns
    -------
    Run

    Raises
    ------
    BagError
        Not a bag, unreadable, an ndsmc topic of another type or layout, a required
        topic missing or empty, or the mode unknown.
    """
    path = Path(path)
    paths, is_dir_bag = _storage_paths(path)
    warn: List[str] = []
    custom: Dict[str, str] = {}
    per_topic_ns: Dict[str, List[int]] = {}
    per_topic_raw: Dict[str, List[bytes]] = {}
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
                if conn.topic in _NDSMC_TOPICS:
                    if conn.msgtype != MSGTYPE:
                        raise BagError(f'{p}: topic {conn.topic} has type {conn.msgtype}; '
                                       f'expected {MSGTYPE}')
                    conns.append(conn)
                    msgtypes[conn.topic] = conn.msgtype
            for conn in reader.connections:
                if conn.topic not in _NDSMC_TOPICS:
                    typ, cnt = other.get(conn.topic, (conn.msgtype, 0))
                    other[conn.topic] = (typ, cnt)
            if conns:
                for conn, ts, raw in reader.messages(connections=conns):
                    per_topic_ns.setdefault(conn.topic, []).append(ts)
                    per_topic_raw.setdefault(conn.topic, []).append(raw)
            # Counts of the other topics from the reader's index, without reading them.
            for conn in reader.connections:
                if conn.topic not in _NDSMC_TOPICS:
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
    for topic in _NDSMC_TOPICS:
        if topic in per_topic_raw:
            rej: Dict[str, int] = {}
            got = _decode(topic, per_topic_ns.pop(topic), per_topic_raw.pop(topic), warn,
                          rej)
            if rej:
                rejected[topic] = dict(sorted(rej.items()))
            if got is not None:
                layout, log, rows, optional = got
                tdata[topic] = TopicData(layout=layout, msgtype=msgtypes[topic], log_ns=log,
                                         rows=rows, optional=optional)

    missing = [tp for tp in REQUIRED_TOPICS if tp not in tdata]
    if missing:
        present = sorted(set(tdata) | set(other))
        unusable = [tp for tp in missing if tp in rejected]
        if unusable:
            why = ' '.join(w for w in warn if any(w.startswith(f'{tp}: ') and 'rejected' in w
                                                  for tp in unusable))
            raise BagError(f'{path}: no usable message on {unusable}, every one was rejected: '
                           f'{why}; an ndsmc run needs {list(REQUIRED_TOPICS)}')
        raise BagError(f'{path}: missing topic(s) {missing} (no messages); an ndsmc run needs '
                       f'{list(REQUIRED_TOPICS)}; the bag has {present or "no topics"}')

    run_mode = _resolve_mode(path, mode, custom, tdata)
    for topic, lost in _WITHOUT.items():
        if topic not in tdata:
            warn.append(f'{topic} not in the bag: {lost}')
    t_state = tdata[topics.STATE.topic].t
    dt = _dt_from_custom(custom)
    if dt is None:
        diffs = np.diff(np.unique(t_state))
        if diffs.size == 0:
            raise BagError(f'{path}: {topics.STATE.topic} has a single stamp; a run needs '
                           f'at least two steps')
        dt = float(np.median(diffs))
        warn.append(f'dt not in custom_data; taken as the median state period {dt:g} s')

    record, record_log, complete = _align(tdata, warn)
    signals = {k: v[complete] for k, v in record.items()}
    signals_log = {k: v[complete] for k, v in record_log.items()}
    if signals['t'].size < 2:
        raise BagError(f'{path}: fewer than two complete steps (a message of every step '
                       f'topic with equal stamps); nothing to analyse')
    timing, timing_source = _timing(tdata, signals, signals_log, warn)
    counts = _counts(tdata, dt)
    name = path.stem if path.suffix == '.mcap' else path.name
    return Run(path=path, name=name, mode=run_mode, dt=dt, custom_data=custom,
               topics=tdata, other_topics=other, signals=signals,
               signals_log_ns=signals_log, timing=timing, timing_source=timing_source,
               counts=counts, bag=bag_info, warnings=warn, rejected=rejected,
               record=record, record_log_ns=record_log, complete=complete,
               v_applied=_applied_command(record, tdata),
               latency_ms=(None if timing is None else _on_record(
                   record['t'], timing['t'], core_metrics.loop_latency_ms(
                       timing['state_pub_wall'], timing['command_arrival_wall']))))


def _on_record(t: np.ndarray, keys: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Place ``values`` (stamped ``keys``) on the record's stamps ``t``.

    The first value of each key is used; NaN where a stamp of ``t`` has none.
    """
    out = np.full(t.size, np.nan)
    uf = _unique_first(keys)
    pos_c = np.minimum(np.searchsorted(t, keys[uf]), t.size - 1)
    hit = t[pos_c] == keys[uf]
    out[pos_c[hit]] = values[uf[hit]]
    return out


def _storage_files(path: Path, paths: Sequence[Path], is_dir_bag: bool) -> List[Path]:
    if not is_dir_bag:
        return list(paths)
    return sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3', '.zstd'))


def _resolve_mode(path: Path, mode: Optional[str], custom: Dict[str, str],
                  tdata: Dict[str, TopicData]) -> str:
    td = tdata.get(topics.INTERNALS.topic)
    internals = td.layout if td is not None else None
    stored = _custom_mode(custom)
    chosen = mode or stored
    if chosen is None:
        if internals is topics.INTERNALS_LTRO:
            return 'dsmc_ltro'
        raise BagError(f'{path}: the bag does not say its controller mode (custom_data has '
                       f'no "mode"); pass --mode with one of {list(MODES)}')
    if chosen not in MODES:
        raise BagError(f'{path}: mode {chosen!r} is not one of {list(MODES)}')
    if internals is not None and not td.optional and \
            internals is not topics.internals_layout(chosen):
        raise BagError(f'{path}: mode {chosen!r} but /controller/internals has the layout '
                       f'{internals.label!r}; expected {topics.internals_layout(chosen).label!r}')
    if mode and stored and mode != stored:
        _warnings.warn(f"{path}: --mode {mode} overrides the bag's mode {stored}")
    return chosen


def _align(tdata: Dict[str, TopicData], warn: List[str]):
    """Join the step topics on the stamp.

    Returns the record (one row per state stamp, the first message of each; a column of
    another step topic NaN where that topic has no message of the stamp), its log times
    (-1 where missing) and the mask of the complete steps (every step topic present
    and finite).
    """
    state = tdata[topics.STATE.topic]
    first = _unique_first(state.t)
    if first.size != state.count:
        warn.append(f'{topics.STATE.topic}: {state.count - first.size} duplicate stamp(s); '
                    f'the first message of each stamp is used')
    base = state.t[first]
    n = base.size
    complete = np.isfinite(state.rows[first]).all(axis=1)
    cols: Dict[str, np.ndarray] = {'t': base}
    logs: Dict[str, np.ndarray] = {}
    for topic in STEP_TOPICS:
        td = tdata.get(topic)
        if td is None:
            continue
        if topic == topics.STATE.topic:
            rows = td.rows[first]
            log = td.log_ns[first]
        else:
            uf = _unique_first(td.t)
            if uf.size != td.count:
                why = (' (the controller watchdog repeats its safe command while its '
                       'inputs are stale, e.g. after the plant stopped)'
                       if topic == topics.COMMAND.topic else '')
                warn.append(f'{topic}: {td.count - uf.size} duplicate stamp(s){why}; the '
                            f'first message of each stamp is used')
            st = td.t[uf]
            pos = np.searchsorted(base, st)
            pos_c = np.minimum(pos, n - 1)
            hit = base[pos_c] == st
            if (~hit).any():
                warn.append(f'{topic}: {int((~hit).sum())} message(s) stamped with no '
                            f'{topics.STATE.topic} of that stamp; ignored')
            rows = np.full((n, td.layout.size), np.nan)
            rows[pos_c[hit]] = td.rows[uf[hit]]
            log = np.full(n, -1, dtype=np.int64)
            log[pos_c[hit]] = td.log_ns[uf[hit]]
            complete &= np.isfinite(rows[:, :td.layout.size - len(td.optional)]).all(axis=1)
        logs[topic] = log
        for j, name in enumerate(td.layout.fields):
            if name == 't':
                continue
            cols[name] = rows[:, j]
    dropped = int(n - complete.sum())
    if dropped:
        lost = np.flatnonzero(~complete)
        warn.append(f'{dropped} of {n} step(s) incomplete (a step topic missing or '
                    f'non-finite at that stamp, e.g. t = {base[lost[0]]:g} s); the metrics '
                    f'use the {n - dropped} complete steps, signals.csv and the figures '
                    f'every state with the missing values empty')
    return cols, logs, complete


def _applied_command(record: Dict[str, np.ndarray], tdata: Dict[str, TopicData]
                     ) -> Optional[np.ndarray]:
    """Return the command the plant applied over the step after each state of the record.

    From /plant/timing's ``command_stamp``: the stamp of the command the plant applied
    (its own when it came in time, the one it held otherwise, -1 for none: v = 0). NaN
    where the step has no /plant/timing row or the command it names is not in the bag;
    None without /plant/timing (hardware).
    """
    timing = tdata.get(topics.PLANT_TIMING.topic)
    if timing is None:
        return None
    t = record['t']
    out = np.full(t.size, np.nan)
    stamp = _on_record(t, timing.t, timing.column('command_stamp'))
    out[stamp == -1] = 0.0
    cmd = tdata[topics.COMMAND.topic]
    cf = _unique_first(cmd.t)
    ct, cv = cmd.t[cf], cmd.column('v')[cf]
    order = np.argsort(ct, kind='stable')
    ct, cv = ct[order], cv[order]
    named = np.isfinite(stamp) & (stamp != -1)
    if ct.size and named.any():
        j = np.minimum(np.searchsorted(ct, stamp[named]), ct.size - 1)
        found = ct[j] == stamp[named]
        idx = np.flatnonzero(named)
        out[idx[found]] = cv[j[found]]
    return out


def _timing(tdata, signals, signals_log, warn):
    td = tdata.get(topics.PLANT_TIMING.topic)
    if td is not None:
        uf = _unique_first(td.t)
        return {k: v[uf] for k, v in td.columns().items()}, topics.PLANT_TIMING.topic
    if not signals_log:
        return None, None
    warn.append(f'no {topics.PLANT_TIMING.topic}: latency, jitter and deadline misses from '
                f'the receive times of {topics.STATE.topic} and {topics.COMMAND.topic} '
                f"(approximations: the recorder's take-up times, not the plant's)")
    return (timing_from_log_times(signals['t'], signals_log[topics.STATE.topic],
                                  signals_log[topics.COMMAND.topic]),
            'log times')


def _counts(tdata: Dict[str, TopicData], dt: float) -> Dict[str, object]:
    """Messages expected and recorded per ndsmc topic.

    Every ndsmc topic is published once per step, so over the run's span of steps (the
    first to the last stamp seen on any ndsmc topic) each topic is expected once per
    step; what the recorder did not write shows as the difference. A message repeating
    the stamp of an earlier one (the controller's watchdog repeats its safe command for
    the newest state while its inputs are stale, e.g. after the plant stopped) is no
    further step: ``recorded`` counts each stamp once, ``repeated`` the repetitions.
    """
    stamps = np.concatenate([td.t[np.isfinite(td.t)] for td in tdata.values()])
    t0, t1 = float(stamps.min()), float(stamps.max())
    steps = int(round((t1 - t0) / dt)) + 1
    per_topic = {}
    for topic, td in tdata.items():
        distinct = int(np.unique(td.t).size)
        per_topic[topic] = {'expected': steps, 'recorded': distinct,
                            'repeated': int(td.count) - distinct}
    return {
        'expected': steps * len(tdata),
        'recorded': int(sum(c['recorded'] for c in per_topic.values())),
        'steps': steps,
        'per_topic': per_topic,
    }
