"""Synthetic ndsmc bags from known samples (tests and benchmarks).

`write_bag` turns the per-step samples of a run (the columns of ``ndsmc-sim``'s
samples.csv) into a genuine rosbag2 MCAP bag (metadata version 9), publishing the
topics stamp by stamp in the order the graph does (design.md, "The closed loop"):
state and uncertainty, then estimate and weights, then command and internals, then
the plant's timing record of the completed step. Each message is a
std_msgs/Float64MultiArray whose ``layout.dim[0].label`` is the topic layout's label
(ndsmc_core.topics), with log times from a deterministic wall-clock model, so that a
test knows every value the bag implies, including the timing metrics.

This is not the recorder (package ``ndsmc``); it has no ROS import.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from ndsmc_core import topics

__all__ = ['TimingModel', 'SynthBag', 'write_bag', 'MSGTYPE', 'DATA_QOS', 'serialize_rows',
           'raw_message']

MSGTYPE = 'std_msgs/msg/Float64MultiArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

#: The data topics' QoS (design.md): reliable, keep last 10, volatile.
DATA_QOS = Qos(
    history=QosHistory.KEEP_LAST, depth=10, reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE, deadline=QosTime(0, 0), lifespan=QosTime(0, 0),
    liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=QosTime(0, 0),
    avoid_ros_namespace_conventions=False)

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class TimingModel:
    """Deterministic wall-clock model of a real-time run.

    Parameters
    ----------
    start_wall_ns : int
        Wall time of the first state's publication (ns since the epoch).
    period_jitter_s : float
        Standard deviation of the state publication time about its nominal k * dt.
    latency_s : tuple of float
        (low, high) of the uniform state-to-command latency.
    stage_s : float
        Delay between the state and the estimate (and between estimate and command
        when the latency allows), so the log order is the graph's.
    misses : sequence of int
        Steps whose command arrives only after the next state was published (deadline
        misses: the timing record then says ``command_arrival_wall = -1``).
    lost : sequence of int
        Steps whose command never arrives (a controller that is down: drop the command
        and internals of these steps in ``write_bag``): the timing record says
        ``command_arrival_wall = -1`` and names the newest command received before, as
        the plant's ``stale_command: hold`` holds it (-1 when there is none).
    seed : int
        Random seed of the jitter and latency draws.
    """

    start_wall_ns: int = 1_765_000_000_000_000_000
    period_jitter_s: float = 50e-6
    latency_s: tuple = (0.4e-3, 2.0e-3)
    stage_s: float = 0.1e-3
    misses: Sequence[int] = ()
    lost: Sequence[int] = ()
    seed: int = 0


@dataclass
class SynthBag:
    """What `write_bag` wrote: the bag path and the ground truth behind it."""

    path: Path
    mode: str
    signals: Dict[str, np.ndarray]
    timing: Optional[Dict[str, np.ndarray]]
    counts: Dict[str, int]
    log_ns: Dict[str, np.ndarray]
    custom_data: Dict[str, str]


def _prefix(layout: topics.Layout) -> bytes:
    """CDR bytes of a message of ``layout`` up to its data, checked against rosbags."""
    f64 = _TYPESTORE.types[MSGTYPE]
    lay = _TYPESTORE.types['std_msgs/msg/MultiArrayLayout']
    dim = _TYPESTORE.types['std_msgs/msg/MultiArrayDimension']
    probe = np.arange(layout.size, dtype=float) + 0.5
    msg = f64(layout=lay(dim=[dim(label=layout.label, size=layout.size, stride=layout.size)],
                         data_offset=0), data=probe)
    raw = bytes(_TYPESTORE.serialize_cdr(msg, MSGTYPE))
    tail = probe.astype('<f8').tobytes()
    if not raw.endswith(tail):
        raise AssertionError('Float64MultiArray CDR does not end with its data')
    return raw[:-len(tail)]


def raw_message(values, label: Optional[str] = None, size: Optional[int] = None,
                data_offset: int = 0) -> bytes:
    """CDR bytes of one Float64MultiArray with any content (malformed on purpose): no
    dimension when ``label`` is None, else one labelled dimension."""
    f64 = _TYPESTORE.types[MSGTYPE]
    lay = _TYPESTORE.types['std_msgs/msg/MultiArrayLayout']
    dim = _TYPESTORE.types['std_msgs/msg/MultiArrayDimension']
    data = np.asarray(values, dtype=float)
    dims = [] if label is None else [dim(label=label, size=size if size is not None
                                         else data.size, stride=data.size)]
    msg = f64(layout=lay(dim=dims, data_offset=data_offset), data=data)
    return bytes(_TYPESTORE.serialize_cdr(msg, MSGTYPE))


def serialize_rows(layout: topics.Layout, rows: np.ndarray) -> List[bytes]:
    """Serialize an (n, size) array into Float64MultiArray CDR messages of ``layout``.

    The layout part of the message is the same for every row; it is serialized once by
    rosbags and the rows' data appended (identical bytes to serializing each message).
    """
    rows = np.ascontiguousarray(rows, dtype='<f8').reshape(-1, layout.size)
    prefix = _prefix(layout)
    blob = rows.tobytes()
    n = 8 * layout.size
    return [prefix + blob[i:i + n] for i in range(0, len(blob), n)]


def _columns_for(layout: topics.Layout, signals: Mapping[str, np.ndarray]) -> Optional[np.ndarray]:
    if not all(f in signals for f in layout.fields):
        return None
    return np.column_stack([np.asarray(signals[f], dtype=float) for f in layout.fields])


def _timing(t: np.ndarray, dt: float, model: TimingModel):
    """Log times (ns) of each stage of each step and the /plant/timing rows."""
    rng = np.random.default_rng(model.seed)
    n = t.size
    state_ns = (model.start_wall_ns + np.round(t * 1e9).astype(np.int64)
                + np.round(rng.normal(0.0, model.period_jitter_s, n) * 1e9).astype(np.int64))
    lat_ns = np.round(rng.uniform(*model.latency_s, n) * 1e9).astype(np.int64)
    misses = np.asarray(list(model.misses), dtype=int)
    # A missed deadline: the command comes a quarter period after the next state.
    lat_ns[misses] = int(round(1.25 * dt * 1e9))
    stage_ns = min(int(round(model.stage_s * 1e9)), int(lat_ns.min() // 3))
    cmd_ns = state_ns + lat_ns
    est_ns = state_ns + stage_ns
    pub = state_ns * 1e-9
    arrival = cmd_ns * 1e-9
    stamp = t.copy()
    arrival[misses] = -1.0
    # The plant held the previous command in a missed step.
    stamp[misses] = np.where(misses > 0, t[np.maximum(misses - 1, 0)], -1.0)
    lost = np.asarray(list(model.lost), dtype=int)
    got = np.ones(n, dtype=bool)
    got[lost] = False
    # the newest step before each lost one whose command came: its stamp is held
    last = np.maximum.accumulate(np.where(got, np.arange(n), -1))
    prev = np.where(lost > 0, last[np.maximum(lost - 1, 0)], -1)
    arrival[lost] = -1.0
    stamp[lost] = np.where(prev >= 0, t[np.maximum(prev, 0)], -1.0)
    rows = np.column_stack([t, pub, arrival, stamp])
    # The plant publishes a step's record when the step completes: at the command's
    # arrival, or for a missed deadline just before the next state.
    timing_ns = cmd_ns + stage_ns
    nxt = np.append(state_ns[1:], state_ns[-1] + int(round(dt * 1e9)))
    timing_ns[misses] = nxt[misses] - 1
    timing_ns[lost] = nxt[lost] - 1
    return state_ns, est_ns, cmd_ns, timing_ns, rows


def _write_part(path: Path, streams, custom_data: Mapping[str, str], clock: bool):
    """One bag directory with ``streams``: list of (topic, msgtype, log_ns, raws)."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in custom_data.items():
            writer.set_custom_data(key, value)
        conns = {}
        for topic, msgtype, _, _ in streams:
            if topic not in conns:   # extra messages of a topic share its connection
                conns[topic] = writer.add_connection(topic, msgtype, typestore=_TYPESTORE,
                                                     offered_qos_profiles=[DATA_QOS])
        # Merge all streams by log time (stable: within one ns the graph's order).
        order_ns = np.concatenate([s[2] for s in streams])
        which = np.concatenate([np.full(len(s[2]), i) for i, s in enumerate(streams)])
        index = np.concatenate([np.arange(len(s[2])) for s in streams])
        order = np.lexsort((which, order_ns))
        conn_list = [conns[s[0]] for s in streams]
        raw_list = [s[3] for s in streams]
        for j in order:
            i = which[j]
            writer.write(conn_list[i], int(order_ns[j]), raw_list[i][index[j]])


def write_bag(path, signals: Mapping[str, Iterable[float]], mode: str, *,
              dt: float = 0.01,
              omit: Sequence[str] = (),
              timing_model: Optional[TimingModel] = TimingModel(),
              custom_data: Optional[Mapping[str, str]] = None,
              clock: bool = True,
              split_steps: Optional[int] = None,
              drop: Mapping[str, Sequence[int]] = None,
              record_mode: bool = True,
              events: Sequence[Mapping] = (),
              extra_streams: Sequence[tuple] = (),
              extra: Optional[Mapping[str, Sequence[tuple]]] = None) -> SynthBag:
    """Write a rosbag2 MCAP bag (version 9) holding the run ``signals``.

    Parameters
    ----------
    path : path-like
        Bag directory to create (must not exist).
    signals : mapping of str to array
        Per-step columns keyed like samples.csv (``t``, ``x1``, ``x2``, ``g1`` ...). A
        topic is written when every field of its layout is present (internals: the
        layout of ``mode``).
    mode : str
        Controller mode, written into ``custom_data`` and choosing the internals layout.
    dt : float
        Nominal step, for the wall-clock model.
    omit : sequence of str
        Topics not to write (e.g. ``'/plant/uncertainty'`` and ``'/plant/timing'`` for
        a hardware-like bag).
    timing_model : TimingModel or None
        Wall-clock model; None writes log times equal to the stamps (lockstep-like)
        and no /plant/timing.
    custom_data : mapping, optional
        Extra ``custom_data`` (strings); ``mode`` is always set.
    clock : bool
        Also write /clock (rosgraph_msgs/Clock) per step, as a lockstep plant does.
    split_steps : int, optional
        Split the bag into files of this many steps (like a recorder's rotation); the
        result is one bag directory with several .mcap files and one metadata.yaml.
    drop : mapping of topic to step indices, optional
        Messages not to write (lost messages).
    record_mode : bool
        Write ``mode`` into ``custom_data`` (False: a bag that does not say its mode).
    events : sequence of dict
        Change-log events (``ndsmc_core.events``, e.g. ``loop.ClosedLoop.events``),
        written as std_msgs/String JSON on ``/<node>/events`` at the log time of the
        state of their step. With events that switch into or out of dsmc_ltro, the
        internals are written per step in the layout of the step (LTRO columns NaN
        where the law was not dsmc_ltro), as the controller node publishes them.
    extra_streams : sequence of (topic, msgtype, log_ns array, list of CDR bytes)
        Further topics to write as they are (e.g. /parameter_events).
    extra : mapping of topic to list of (log_ns, raw CDR bytes), optional
        More messages to write as they are (e.g. malformed ones, see ``raw_message``);
        not in ``counts``.

    Returns
    -------
    SynthBag
    """
    path = Path(path)
    sig = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
    if 't' not in sig:
        raise ValueError('signals need a "t" column')
    t = sig['t']
    n = t.size
    drop = {k: np.asarray(list(v), dtype=int) for k, v in (drop or {}).items()}

    if timing_model is not None:
        state_ns, est_ns, cmd_ns, timing_ns, timing_rows = _timing(t, dt, timing_model)
    else:
        state_ns = np.round(t * 1e9).astype(np.int64) + 1
        est_ns = cmd_ns = timing_ns = state_ns
        timing_rows = None

    plan = [
        (topics.STATE, state_ns), (topics.UNCERTAINTY, state_ns),
        (topics.ESTIMATE, est_ns), (topics.WEIGHTS, est_ns),
        (topics.COMMAND, cmd_ns), (topics.internals_layout(mode), cmd_ns),
    ]
    streams = []
    log_ns = {}
    ltro_cols = topics.INTERNALS_LTRO.fields[len(topics.INTERNALS.fields):]
    mixed = (all(c in sig for c in ltro_cols)
             and np.isnan(sig[ltro_cols[0]]).any() and np.isfinite(sig[ltro_cols[0]]).any())
    for layout, ns in plan:
        if layout.topic in omit:
            continue
        if mixed and layout.topic == topics.INTERNALS.topic:
            keep = np.setdiff1d(np.arange(n), drop.get(layout.topic, []))
            is_ltro = np.isfinite(sig[ltro_cols[0]])
            raws = [None] * n
            for lay, sel in ((topics.INTERNALS_LTRO, is_ltro), (topics.INTERNALS, ~is_ltro)):
                idx = np.flatnonzero(sel)
                for i, raw in zip(idx, serialize_rows(lay, _columns_for(lay, sig)[idx])):
                    raws[i] = raw
            streams.append((layout.topic, MSGTYPE, ns[keep], [raws[i] for i in keep]))
            log_ns[layout.topic] = ns[keep]
            continue
        rows = _columns_for(layout, sig)
        if rows is None:
            continue
        keep = np.setdiff1d(np.arange(n), drop.get(layout.topic, []))
        streams.append((layout.topic, MSGTYPE, ns[keep], serialize_rows(layout, rows[keep])))
        log_ns[layout.topic] = ns[keep]
    if events:
        from ndsmc_core import events as core_events
        string = _TYPESTORE.types['std_msgs/msg/String']
        per_topic: Dict[str, list] = {}
        for ev in events:
            k = int(np.searchsorted(t, float(ev['t']) - 1e-9)) if ev.get('t') is not None \
                else 0
            per_topic.setdefault(core_events.topic_of(ev['node']), []).append(
                (int(state_ns[min(k, n - 1)]) + 1, bytes(_TYPESTORE.serialize_cdr(
                    string(data=core_events.encode(ev)), 'std_msgs/msg/String'))))
        for topic, items in per_topic.items():
            streams.append((topic, 'std_msgs/msg/String',
                            np.array([i[0] for i in items], dtype=np.int64),
                            [i[1] for i in items]))
    for topic, msgtype, ns, raws in extra_streams:
        streams.append((topic, msgtype, np.asarray(ns, dtype=np.int64), list(raws)))
    timing = None
    if timing_rows is not None and topics.PLANT_TIMING.topic not in omit:
        keep = np.setdiff1d(np.arange(n), drop.get(topics.PLANT_TIMING.topic, []))
        streams.append((topics.PLANT_TIMING.topic, MSGTYPE, timing_ns[keep],
                        serialize_rows(topics.PLANT_TIMING, timing_rows[keep])))
        log_ns[topics.PLANT_TIMING.topic] = timing_ns[keep]
        timing = topics.PLANT_TIMING.columns(timing_rows[keep])
    if clock and '/clock' not in omit:
        clk = _TYPESTORE.types[CLOCK_TYPE]
        tm = _TYPESTORE.types['builtin_interfaces/msg/Time']
        ns_stamp = np.round(t * 1e9).astype(np.int64)
        raws = [bytes(_TYPESTORE.serialize_cdr(
            clk(clock=tm(sec=int(s // 1_000_000_000), nanosec=int(s % 1_000_000_000))),
            CLOCK_TYPE)) for s in ns_stamp]
        streams.insert(0, ('/clock', CLOCK_TYPE, state_ns - 1, raws))
        log_ns['/clock'] = state_ns - 1

    for topic, items in (extra or {}).items():
        ns = np.asarray([int(k) for k, _ in items], dtype=np.int64)
        streams.append((topic, MSGTYPE, ns, [bytes(r) for _, r in items]))
    cdata = {'mode': mode} if record_mode else {}
    cdata.update({'dt': repr(float(dt)), 'source': 'tests/synth.py'})
    cdata.update({k: str(v) for k, v in (custom_data or {}).items()})
    for k in [k for k, v in (custom_data or {}).items() if v is None]:
        del cdata[k]                     # None: leave the entry out (dt=None: no dt entry)

    if not split_steps or split_steps >= n:
        _write_part(path, streams, cdata, clock)
    else:
        _write_split(path, streams, cdata, clock, state_ns, split_steps)

    counts = {topic: int(len(ns)) for topic, ns in log_ns.items()}
    return SynthBag(path=path, mode=mode, signals=sig, timing=timing, counts=counts,
                    log_ns=log_ns, custom_data=cdata)


def _write_split(path: Path, streams, cdata, clock, state_ns, split_steps):
    """Write parts of ``split_steps`` steps and join them into one bag directory."""
    n = state_ns.size
    edges = [int(state_ns[i]) for i in range(0, n, split_steps)][1:]
    bounds = [-(2 ** 62)] + edges + [2 ** 62]
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    tmp = Path(tempfile.mkdtemp(prefix='synth-split-'))
    try:
        metas = []
        for i, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
            part = []
            for topic, msgtype, ns, raws in streams:
                sel = np.flatnonzero((ns >= lo) & (ns < hi))
                part.append((topic, msgtype, ns[sel], [raws[j] for j in sel]))
            pdir = tmp / f'part{i}'
            _write_part(pdir, part, cdata, clock)
            metas.append(yaml.load((pdir / 'metadata.yaml').read_text())
                         ['rosbag2_bagfile_information'])
        path.mkdir(parents=True)
        name = path.name
        merged = json.loads(json.dumps(metas[0]))
        merged['relative_file_paths'] = []
        merged['files'] = []
        total = 0
        start = min(m['starting_time']['nanoseconds_since_epoch'] for m in metas)
        end = max(m['starting_time']['nanoseconds_since_epoch'] + m['duration']['nanoseconds']
                  for m in metas)
        counts: Dict[str, int] = {}
        for i, meta in enumerate(metas):
            fname = f'{name}_{i}.mcap'
            shutil.move(str(tmp / f'part{i}' / meta['relative_file_paths'][0]), path / fname)
            merged['relative_file_paths'].append(fname)
            for f in meta['files']:
                f = dict(f)
                f['path'] = fname
                merged['files'].append(f)
            total += meta['message_count']
            for twc in meta['topics_with_message_count']:
                name_ = twc['topic_metadata']['name']
                counts[name_] = counts.get(name_, 0) + twc['message_count']
        for twc in merged['topics_with_message_count']:
            twc['message_count'] = counts[twc['topic_metadata']['name']]
        merged['message_count'] = total
        merged['starting_time']['nanoseconds_since_epoch'] = start
        merged['duration']['nanoseconds'] = end - start
        with (path / 'metadata.yaml').open('w') as fh:
            yaml.dump({'rosbag2_bagfile_information': merged}, fh)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
