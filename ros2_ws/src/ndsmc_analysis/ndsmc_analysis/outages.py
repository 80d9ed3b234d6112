"""Gaps and outages of a run: from the stamps themselves and from run_loop's events.

Two sources, so that a bag without the events file still shows its holes:

- **Gaps** (:func:`find_gaps`), from the stamps alone: on ``/plant/state`` a step
  interval longer than the step (missing states), and on ``/observer/estimate`` and
  ``/controller/command`` a run of consecutive state stamps without a message of that
  stamp (the observer or the controller was silent). Only runs of at least
  :data:`GAP_MIN_STEPS` steps count: a lone lost message is in the counts, not a gap.
- **Outages** (:func:`find_outages`), from ``events.json`` that ``run_loop.sh
  --respawn`` writes into the log folder beside the bag (``BAGS/NAME.logs/events.json``;
  a copy inside the bag folder, ``BAGS/NAME/events.json``, is read too): which node
  died when and how (exit status, signal), when it was restarted, and when it came
  back, that is, the stamp of the first message its output topic carried after the
  restart.

Both give spans ``(t_from, t_to)`` on the loop's time axis (the stamps); wall-clock
event times are mapped onto it through ``/plant/timing`` (wall time each state was
published) or, without it, the states' receive times.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ndsmc_core import topics

__all__ = ['GAP_MIN_STEPS', 'EVENTS_NAME', 'NODE_OUTPUT', 'find_gaps', 'read_events',
           'find_outages', 'spans']

#: The shortest silence reported as a gap [steps].
GAP_MIN_STEPS = 3
EVENTS_NAME = 'events.json'
#: The topic that shows a node is back.
NODE_OUTPUT = {'controller': topics.COMMAND.topic, 'neural_observer': topics.ESTIMATE.topic,
               'plant_sim': topics.STATE.topic, 'recorder': None}


def _runs(mask: np.ndarray):
    """(start, stop) index pairs of the runs of True in ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def find_gaps(run, min_steps: int = GAP_MIN_STEPS) -> List[Dict]:
    """Gaps in the stamps of state, estimate and command (see the module docstring).

    Returns
    -------
    list of dict
        ``topic``, ``t_from`` (last stamp before), ``t_to`` (first stamp after; for a
        silence that lasts to the end, the last state stamp), ``steps`` missing.
    """
    dt = float(run.dt)
    out: List[Dict] = []
    st = run.topics.get(topics.STATE.topic)
    if st is None or st.count < 2:
        return out
    base = np.unique(st.t)
    d = np.diff(base)
    for i in np.flatnonzero(d > (min_steps + 0.5) * dt):
        out.append({'topic': topics.STATE.topic, 't_from': float(base[i]),
                    't_to': float(base[i + 1]), 'steps': int(round(d[i] / dt)) - 1})
    for topic in (topics.ESTIMATE.topic, topics.COMMAND.topic):
        td = run.topics.get(topic)
        if td is None:
            continue
        have = np.isin(base, np.unique(td.t))
        if not have.any():
            continue
        first = np.flatnonzero(have)[0]
        missing = ~have
        missing[:first] = False      # before the node's first message: start-up
        for a, b in _runs(missing):
            if b - a < min_steps:
                continue
            t_to = float(base[b]) if b < base.size else float(base[-1])
            out.append({'topic': topic, 't_from': float(base[a - 1]), 't_to': t_to,
                        'steps': int(b - a)})
    out.sort(key=lambda g: (g['t_from'], g['topic']))
    return out


def read_events(bag_path) -> Optional[List[Dict]]:
    """The events of run_loop.sh for this bag, or None if there is no events file."""
    p = Path(bag_path)
    if p.is_file():
        p = p.parent if p.name == 'metadata.yaml' else p.with_suffix('')
    for cand in (p.parent / f'{p.name}.logs' / EVENTS_NAME, p / EVENTS_NAME):
        if cand.is_file():
            try:
                doc = json.loads(cand.read_text())
            except (OSError, ValueError):
                return None
            events = doc.get('events') if isinstance(doc, dict) else doc
            return [e for e in events if isinstance(e, dict)] if isinstance(
                events, list) else None
    return None


def _wall_to_t(run):
    """A function mapping wall time [s since the epoch] to the loop's t, or None."""
    if run.timing is not None and 'state_pub_wall' in run.timing:
        t = np.asarray(run.timing['t'], dtype=float)
        w = np.asarray(run.timing['state_pub_wall'], dtype=float)
    else:
        st = run.topics.get(topics.STATE.topic)
        if st is None:
            return None
        t, w = st.t, st.log_ns * 1e-9
    ok = np.isfinite(t) & np.isfinite(w) & (w > 1e9)   # lockstep log times are sim time
    if ok.sum() < 2:
        return None
    order = np.argsort(w[ok])
    w, t = w[ok][order], t[ok][order]
    return lambda x: float(np.interp(x, w, t))


def find_outages(run, events: Optional[List[Dict]]) -> List[Dict]:
    """One entry per node death in ``events``: when (wall and t), how, when it came back.

    Returns
    -------
    list of dict
        ``node``, ``died_wall``, ``t_died``, ``exit_status``, ``signal``,
        ``restarted_wall``, ``t_back`` (stamp of the node's first output after the
        restart; None if it never came back), ``back`` (bool).
    """
    if not events:
        return []
    to_t = _wall_to_t(run)
    out = []
    for i, ev in enumerate(events):
        if ev.get('event') != 'died':
            continue
        node = ev.get('node')
        item = {'node': node, 'died_wall': ev.get('wall_time'), 't_died': None,
                'exit_status': ev.get('exit_status'), 'signal': ev.get('signal'),
                'restarted_wall': None, 't_back': None, 'back': False}
        if to_t is not None and isinstance(ev.get('wall_time'), (int, float)):
            item['t_died'] = to_t(ev['wall_time'])
        nxt = next((e for e in events[i + 1:] if e.get('node') == node
                    and e.get('event') in ('restarted', 'died')), None)
        if nxt is not None and nxt.get('event') == 'restarted':
            item['restarted_wall'] = nxt.get('wall_time')
            topic = NODE_OUTPUT.get(node)
            td = run.topics.get(topic) if topic else None
            if td is not None and isinstance(nxt.get('wall_time'), (int, float)):
                after = np.flatnonzero(td.log_ns * 1e-9 > nxt['wall_time'])
                if after.size:
                    item['t_back'] = float(td.t[after[0]])
                    item['back'] = True
        out.append(item)
    return out


def spans(gaps: List[Dict], outages: List[Dict], t_end: float) -> List[Dict]:
    """Spans to shade on the time-series figures: ``t_from``, ``t_to``, ``label``."""
    out = []
    for o in outages:
        if o['t_died'] is None:
            continue
        t_to = o['t_back'] if o['t_back'] is not None else t_end
        back = f'back at t = {o["t_back"]:.2f} s' if o['back'] else 'did not come back'
        out.append({'t_from': o['t_died'], 't_to': t_to, 'kind': 'outage',
                    'label': f'{o["node"]} died ({_how(o)}), {back}'})
    for g in gaps:
        out.append({'t_from': g['t_from'], 't_to': g['t_to'], 'kind': 'gap',
                    'label': f'gap in {g["topic"]} ({g["steps"]} steps)'})
    return out


def _how(o: Dict) -> str:
    if o.get('signal'):
        return str(o['signal'])
    return f'exit status {o.get("exit_status")}'
