"""The change log of a run: read from its bag, drawn on the figures, cut into segments.

Sources, in a bag (see ``ndsmc_core.events``):

- the nodes' own change logs ``/<node>/events`` (std_msgs/String, one JSON event each):
  the applied changes with the stamp of the step they took effect at, the switches with
  their command jump, the lifecycle transitions;
- ``/parameter_events`` (rcl_interfaces/ParameterEvent): what ``ros2 param set`` changed
  on a node that has no change log of its own in the bag. Such a change has a wall-clock
  stamp only; it is placed at the first ``/plant/state`` recorded after it (the nodes
  apply a change at their next step), marked ``approximate``.

Events of a node that has its own log are taken from the log only (its parameter events
would repeat them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence

from ndsmc_core import events as core_events
from ndsmc_core import metrics as core_metrics
from ndsmc_core import topics
import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

__all__ = ['read_events', 'draw_markers', 'run_segments', 'PARAM_EVENTS']

PARAM_EVENTS = '/parameter_events'
_PARAM_TYPE = 'rcl_interfaces/msg/ParameterEvent'
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_IGNORED_PARAMS = ('use_sim_time',)


def _param_value(v):
    # rcl_interfaces/ParameterValue: type tag and one field per type.
    return {1: lambda: v.bool_value, 2: lambda: int(v.integer_value),
            3: lambda: float(v.double_value), 4: lambda: v.string_value,
            5: lambda: list(v.byte_array_value), 6: lambda: list(v.bool_array_value),
            7: lambda: [int(x) for x in v.integer_array_value],
            8: lambda: [float(x) for x in v.double_array_value],
            9: lambda: list(v.string_array_value)}.get(int(v.type), lambda: None)()


def _storage(path: Path) -> List[Path]:
    path = Path(path)
    if path.is_file():
        return [path.parent] if path.name == 'metadata.yaml' else [path]
    if (path / 'metadata.yaml').exists():
        return [path]
    return sorted(path.glob('*.mcap'))


def read_events(path, run=None, warnings: Optional[List[str]] = None) -> List[Dict]:
    """Return the change log of the bag at ``path``, in time order.

    Parameters
    ----------
    path : path-like
        As for ``signals.read_run``.
    run : signals.Run, optional
        Gives the /plant/state log times to place /parameter_events at a step.
    warnings : list, optional
        Bad change-log messages are reported here (and skipped).

    Returns
    -------
    list of dict
        Events as in ``ndsmc_core.events``; events from /parameter_events carry
        ``source = '/parameter_events'`` and ``approximate = True``.
    """
    warn = warnings if warnings is not None else []
    logged: List[Dict] = []
    params_raw: List[tuple] = []
    nodes_with_log = set()
    for p in _storage(path):
        try:
            reader = Reader(p)
            reader.open()
        except Exception:   # read_run has already said what is wrong with the bag
            continue
        try:
            conns = [c for c in reader.connections
                     if (c.topic.endswith(core_events.TOPIC_SUFFIX)
                         and c.msgtype == core_events.MSGTYPE)
                     or (c.topic == PARAM_EVENTS and c.msgtype == _PARAM_TYPE)]
            for c in conns:
                if c.topic != PARAM_EVENTS:
                    nodes_with_log.add(c.topic[:-len(core_events.TOPIC_SUFFIX)].strip('/'))
            if not conns:
                continue
            for conn, ts, raw in reader.messages(connections=conns):
                msg = _TYPESTORE.deserialize_cdr(raw, conn.msgtype)
                if conn.topic == PARAM_EVENTS:
                    params_raw.append((ts, msg))
                    continue
                try:
                    ev = core_events.decode(msg.data)
                except core_events.EventError as exc:
                    warn.append(f'{conn.topic}: {exc}; skipped')
                    continue
                ev.setdefault('node', conn.topic[:-len(core_events.TOPIC_SUFFIX)].strip('/'))
                ev['log_ns'] = int(ts)
                logged.append(ev)
        finally:
            reader.close()
    out = logged + _from_parameter_events(params_raw, nodes_with_log, run)
    out.sort(key=lambda e: (e.get('t') is None, e.get('t') or 0.0, e.get('log_ns', 0)))
    return out


def _from_parameter_events(raw, nodes_with_log, run) -> List[Dict]:
    if not raw:
        return []
    state_log = state_t = None
    if run is not None and topics.STATE.topic in run.topics:
        td = run.topics[topics.STATE.topic]
        state_log, state_t = td.log_ns, td.t
    out = []
    for ts, msg in sorted(raw, key=lambda r: r[0]):
        node = msg.node.strip('/')
        if node in nodes_with_log:
            continue
        changes = {p.name: _param_value(p.value) for p in msg.changed_parameters
                   if p.name not in _IGNORED_PARAMS}
        if not changes:
            continue
        t = None
        if state_log is not None:
            i = int(np.searchsorted(state_log, ts, side='left'))
            t = float(state_t[i]) if i < state_t.size else None
        kind = 'switch' if 'mode' in changes else 'retune'
        ev = {'kind': kind, 'node': node, 't': t, 'changes': changes, 'log_ns': int(ts),
              'source': PARAM_EVENTS, 'approximate': True}
        if kind == 'switch':
            ev['to_mode'] = changes['mode']
        out.append(ev)
    return out


def run_segments(run, events: Sequence[Dict], t_tail_rel=None,
                 controller=None) -> List[Dict]:
    """``metrics.segments`` of a run from its change log (retunes and switches).

    The initial mode is the ``from_mode`` of the first logged switch, else the run's.
    A switch read from /parameter_events has no ``from_mode``: it is filled in here.
    ``controller``, the controller's parameters at the start (``analyze.run_controller``:
    the recorded parameter files), gives each segment's surface gains, for its
    true-surface metrics (None: those are null).
    """
    seg_events = core_events.segment_events(events)
    mode = core_events.first_mode(seg_events, run.mode)
    current = mode
    for e in seg_events:
        if e['kind'] == 'switch':
            e.setdefault('from_mode', current)
            current = e.get('to_mode', current)
    segs = core_metrics.segments(run.signals, seg_events, mode, controller=controller)
    v = run.signals['v']
    t = run.signals['t']
    for s in segs:
        if s['switch'] is None:
            continue
        k = int(np.searchsorted(t, s['t_start']))
        if 0 < k < t.size:
            s['switch']['dv'] = float(v[k] - v[k - 1])
    return segs


def draw_markers(fig, events: Sequence[Dict]) -> int:
    """Draw a labelled vertical line at each event on every time axis of ``fig``.

    Time axes are those labelled ``t [s]`` (``figures.common.time_axis``). Returns the
    number of markers drawn per axis.
    """
    shown = [e for e in events if e.get('t') is not None and e.get('kind') != 'refused']
    if not shown:
        return 0
    colors = {'switch': 'tab:red', 'retune': 'tab:purple', 'lifecycle': 'tab:gray'}
    for ax in fig.get_axes():
        if not ax.get_xlabel().startswith('t ['):
            continue
        lo, hi = ax.get_xlim()
        for e in shown:
            t = float(e['t'])
            if not lo <= t <= hi:
                continue
            c = colors.get(e.get('kind'), 'k')
            ax.axvline(t, color=c, lw=0.9, ls='--', alpha=0.8, zorder=0.5)
            ax.text(t, 1.0, ' ' + core_events.label(e), transform=ax.get_xaxis_transform(),
                    rotation=90, va='top', ha='left', fontsize=6.5, color=c, clip_on=True)
        ax.set_xlim(lo, hi)
    return len(shown)
