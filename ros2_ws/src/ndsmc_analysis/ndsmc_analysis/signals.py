"""An ndsmc run from its rosbag2 bag: the topics joined on the stamp into its signals.

`read_run(path)` reads a bag's ndsmc topics through the bag layer
(:func:`ndsmc_bag.bagread.read_bag`: opening the bag, decoding every message through the
layouts of ``ndsmc_core.topics``, leaving out the bad ones), joins them on the stamp and
returns a `Run`:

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
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, List, Optional, Tuple
import warnings as _warnings

from ndsmc_bag import bagread
from ndsmc_bag.bagread import BagError, MSGTYPE, recorded_params, REJECT_REASONS, TopicData
from ndsmc_core import metrics as core_metrics, topics
from ndsmc_core.params import MODES
import numpy as np

__all__ = ['BagError', 'TopicData', 'Run', 'read_run', 'STEP_TOPICS', 'MSGTYPE',
           'timing_from_log_times', 'MODES', 'REJECT_REASONS']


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
    (same stamp) for its arrival at the plant (docs/design.md, "8. Timing and metrics
    from a ROS run"). Both are the recorder's take-up times (docs/bags.md), not the
    plant's: a recorder that was descheduled logs a burst of messages at one time,
    which makes a latency too small or too large, and the jitter includes the
    recorder's own. A command received after the next state is a missed deadline for
    ``compute_metrics`` (it compares against the next state's time).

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
    bag = bagread.read_bag(path, _NDSMC_TOPICS)
    warn, custom, tdata = bag.warnings, bag.custom_data, bag.topics
    other, rejected, bag_info = bag.other_topics, bag.rejected, bag.bag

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
