"""The change log: every applied live change, mode switch and lifecycle transition.

The nodes publish each event as one JSON object in a ``std_msgs/String`` on their own
``~/events`` topic (``/controller/events``, ``/neural_observer/events``,
``/plant_sim/events``), reliable and transient-local so that a late recorder still gets
them; ``ndsmc-sim`` writes the same objects to ``events.json``; ``ndsmc-analyze``
reads them back (and ``/parameter_events`` for changes a node did not log) to mark the
figures and cut the run into segments (``metrics.segments``).

An event is a dict with:

- ``kind``: ``retune`` (parameters changed, same law), ``switch`` (the controller's
  ``mode`` changed), ``lifecycle`` (a managed-node transition) or ``refused`` (a live
  change that was not applied; not a segment boundary);
- ``node``: the node name;
- ``t``: the stamp of the step at which it took effect [s] (None for a lifecycle
  transition outside the loop's steps);
- ``changes``: ROS parameter name -> value (lists for arrays);
- for a switch: ``from_mode``, ``to_mode``, ``v_old``, ``v_new``, ``jump`` =
  v_new - v_old at the switch stamp, ``jump_bound`` (``controllers.switch_jump_bound``);
- for a lifecycle transition: ``transition`` (``configure``, ``activate`` ...) and
  ``state`` (the state reached);
- ``source``: who asked (``parameter service``, ``parameter 'schedule' ...``), and
  ``reason`` for a refused change;
- optional ``step`` (index) and ``wall`` (wall-clock time of publication, s).
"""

from __future__ import annotations

import json
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence

from .params.schedule_entries import format_value

__all__ = ['KINDS', 'SEGMENT_KINDS', 'TOPIC_SUFFIX', 'MSGTYPE', 'topic_of', 'encode',
           'decode', 'label', 'EventError', 'segment_events', 'first_mode']

KINDS = ('retune', 'switch', 'lifecycle', 'refused')
#: Events that start a new segment of the run.
SEGMENT_KINDS = ('retune', 'switch')
TOPIC_SUFFIX = '/events'
MSGTYPE = 'std_msgs/msg/String'


class EventError(ValueError):
    """A change-log message that is not a valid event (names what is wrong)."""


def topic_of(node_name: str) -> str:
    """Return the change-log topic of a node: ``/<node>/events``."""
    return '/' + node_name.strip('/') + TOPIC_SUFFIX


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def encode(event: Mapping[str, Any]) -> str:
    """One event as the JSON text of its message (non-finite numbers become null).

    Raises
    ------
    EventError
        Without a known ``kind`` or a ``node``.
    """
    ev = _plain(dict(event))
    if ev.get('kind') not in KINDS:
        raise EventError(f'event kind {ev.get("kind")!r}; expected one of {", ".join(KINDS)}')
    if not ev.get('node'):
        raise EventError('event without a node')
    return json.dumps(ev, sort_keys=True, allow_nan=False)


def decode(text: str) -> Dict[str, Any]:
    """Return the event of a change-log message.

    Raises
    ------
    EventError
        Not JSON, not an object, an unknown kind or a non-numeric ``t``.
    """
    try:
        ev = json.loads(text)
    except ValueError as exc:
        raise EventError(f'change-log message is not JSON ({exc}): {text[:80]!r}') from None
    if not isinstance(ev, dict):
        raise EventError(f'change-log message is not a JSON object: {text[:80]!r}')
    if ev.get('kind') not in KINDS:
        raise EventError(f'change-log event kind {ev.get("kind")!r}; expected one of '
                         f'{", ".join(KINDS)}')
    t = ev.get('t')
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float))
                          or not math.isfinite(t)):
        raise EventError(f'change-log event t = {t!r}; expected a finite stamp or null')
    ev.setdefault('changes', {})
    return ev


def label(event: Mapping[str, Any]) -> str:
    """Return a short marker label: ``-> smc``, ``h1=3``, ``deactivate``."""
    kind = event.get('kind')
    if kind == 'lifecycle':
        return f'{event.get("node", "")}: {event.get("transition", "?")}'
    parts = []
    if kind == 'switch':
        parts.append(f'-> {event.get("to_mode")}')
    for name, value in (event.get('changes') or {}).items():
        if kind == 'switch' and name == 'mode':
            continue
        parts.append(f'{name}={format_value(value)}')
    return ', '.join(parts) or kind or '?'


def segment_events(events: Sequence[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Return the events that start segments (retune, switch with a stamp), in time order."""
    out = [dict(e) for e in events
           if e.get('kind') in SEGMENT_KINDS and e.get('t') is not None]
    out.sort(key=lambda e: float(e['t']))
    return out


def first_mode(events: Sequence[Mapping[str, Any]], default: Optional[str]) -> Optional[str]:
    """Return the mode before the first switch (its ``from_mode``), else default."""
    for e in segment_events(events):
        if e.get('kind') == 'switch' and e.get('from_mode'):
            return e['from_mode']
    return default
