"""What the viewer sends to a live client, and when; its web page. No ROS here.

The viewer node (``ndsmc.viewer_node``, docs/viewer.md) subscribes the loop's topics
and serves them over the Foxglove WebSocket protocol as JSON channels. The decisions
are made here, so that they are tested without ROS or a socket:

- **one channel per topic, its fields named**: :func:`json_schema` turns a
  :class:`~ndsmc_core.topics.Layout` into a JSON schema with one ``number`` property
  per field (the layout's label), so a client shows ``/plant/state.x1``, not ``[1]``;
- **newest message only**: a ROS callback only hands its message to
  :meth:`LiveView.offer`, which keeps the newest per topic (nothing queues up behind
  a slow client, and the loop's callbacks never wait for the network);
- **a limited rate, one stamp**: :meth:`LiveView.take` gives, at most once per slot of
  ``1 / max_rate_hz`` seconds (:class:`RateLimit`), one message of each topic that has
  a new one, all of the same stamp where they can be (the newest stamp every such
  topic has: the state, its estimate and its command together, so that a client can
  take differences); the ones in between are dropped;
- **never a non-finite value**: a message with NaN or inf (which JSON cannot carry)
  or of the wrong size is refused by :meth:`LiveView.offer` and counted, never sent;
- **the layout a message says it has**: a message is read with the layout of its
  label (``/controller/internals`` has two); a topic whose layout changes gets a new
  channel (:attr:`Outgoing.new_layout`);
- **the change log and the mode**: the nodes' change-log events (``ndsmc_core.events``)
  and the controller's mode go out on one more channel, :data:`EVENTS_CHANNEL`, every
  one (they are rare), each as a :func:`marker` with a short label; at most
  :data:`MAX_PENDING_EVENTS` wait between two sends, the oldest dropped first.

The viewer's web page (:class:`PageServer`, standard library only) serves the fixed
files of the page (:data:`PAGE_FILES`, the ``web/`` folder of the ndsmc package: the
page, its script and the vendored uPlot with its license) and ``config.json`` (the
WebSocket port) over HTTP; nothing else, and nothing from elsewhere.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import http.server
import json
import math
import pathlib
import threading
from typing import Dict, Iterable, List, Optional, Sequence

from . import events, params, topics

__all__ = ['json_schema', 'schema_name', 'message_of', 'RateLimit', 'Outgoing', 'LiveView',
           'CONTROLLER', 'EVENT_TOPICS', 'EVENTS_CHANNEL', 'EVENTS_SCHEMA',
           'MAX_PENDING_EVENTS', 'marker', 'mode_marker', 'PAGE_FILES', 'PageServer']

#: Prefix of the schema names (``ndsmc.plant.state`` for /plant/state).
SCHEMA_PREFIX = 'ndsmc'


def schema_name(layout: topics.Layout) -> str:
    """Return the schema name of a layout: ``ndsmc.`` and the topic's parts, dotted.

    A topic with two layouts gets two names (``ndsmc.controller.internals`` and
    ``ndsmc.controller.internals.ltro``), so a client never mixes them up.
    """
    base = '.'.join([SCHEMA_PREFIX] + [p for p in layout.topic.split('/') if p])
    if layout is topics.INTERNALS_LTRO:
        return base + '.ltro'
    if layout is topics.PLANT_TIMING_ONSET:
        return base + '.onset'
    return base


def json_schema(layout: topics.Layout) -> dict:
    """Return the JSON schema of a layout's messages: one number per field, all required."""
    props = {}
    for f in layout.fields:
        what = ('step time of the plant state this message belongs to [s]' if f == 't'
                else f'field {f} of {layout.topic}')
        props[f] = {'type': 'number', 'description': what}
    return {'type': 'object', 'title': schema_name(layout),
            'description': layout.description, 'properties': props,
            'required': list(layout.fields), 'additionalProperties': False}


def message_of(layout: topics.Layout, data: Sequence[float]) -> Dict[str, float]:
    """Return a message as field name -> value; LayoutError if not all finite or mis-sized."""
    return layout.unpack(data)


class RateLimit:
    """At most one ``due`` per slot of ``1 / rate_hz`` seconds of a fixed time grid.

    The grid is centred on the first ``due``: a caller polling once per period (the
    viewer's timer) is due at every poll even when its polls jitter by up to half a
    period, and more polls than that in a slot never give more than one ``due``. So
    over any stretch of time the dues are at most ``rate_hz`` per second (plus one).
    """

    def __init__(self, rate_hz: float):
        rate_hz = float(rate_hz)
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f'rate {rate_hz!r} Hz: must be finite and > 0')
        self.period = 1.0 / rate_hz
        self._origin: Optional[float] = None
        self._slot = 0

    def due(self, now: float) -> bool:
        """Return True (once per slot) if no due was given in the slot of ``now`` yet."""
        if self._origin is None:
            self._origin = now
            return True
        slot = math.floor((now - self._origin) / self.period + 0.5)
        if slot <= self._slot:
            return False
        self._slot = slot
        return True


#: The node whose mode the viewer reports.
CONTROLLER = params.NODE_NAMES[2]
#: The change-log topics the viewer serves (one per loop node).
EVENT_TOPICS = tuple(events.topic_of(n) for n in params.NODE_NAMES)
#: The viewer's channel of change-log events and mode reports (not a ROS topic).
EVENTS_CHANNEL = '/ndsmc/events'
#: Most events kept between two sends; older ones are dropped (and counted).
MAX_PENDING_EVENTS = 100
#: The JSON schema of :data:`EVENTS_CHANNEL`'s messages (:func:`marker`).
EVENTS_SCHEMA = {
    'type': 'object', 'title': f'{SCHEMA_PREFIX}.events',
    'description': 'A change-log event of a loop node (ndsmc_core.events) or the '
                   "controller's mode, with a short label to mark it by.",
    'properties': {
        'kind': {'type': 'string', 'description': 'retune, switch, lifecycle, refused, or '
                                                  "mode (the controller's mode, reported)"},
        'node': {'type': 'string', 'description': 'the node it happened in'},
        't': {'type': ['number', 'null'],
              'description': 'step time it took effect [s]; null outside the steps'},
        'label': {'type': 'string', 'description': 'a short marker label'},
        'mode': {'type': ['string', 'null'],
                 'description': "the controller's mode from then on (switch, mode), else "
                                'null'},
    },
    'required': ['kind', 'node', 't', 'label', 'mode'], 'additionalProperties': False}


def marker(event) -> Dict[str, object]:
    """Return a change-log event (a dict of ``ndsmc_core.events``) as sent to a client."""
    t = event.get('t')
    return {'kind': event['kind'], 'node': str(event.get('node', '')),
            't': None if t is None else float(t), 'label': events.label(event),
            'mode': event.get('to_mode') if event['kind'] == 'switch' else None}


def mode_marker(mode: str) -> Dict[str, object]:
    """Return the report of the controller's mode (asked of the controller) as sent."""
    return {'kind': 'mode', 'node': CONTROLLER, 't': None, 'label': f'mode {mode}',
            'mode': str(mode)}


@dataclass(frozen=True)
class Outgoing:
    """One message to send: its topic's layout and the named values.

    ``new_layout``: the topic's layout differs from the one of the last message sent on
    it (a new channel is needed; True for a topic's first message).
    """

    layout: topics.Layout
    values: Dict[str, float]
    new_layout: bool


class LiveView:
    """The recent messages of each served topic, one stamp handed out at a limited rate.

    Parameters
    ----------
    max_rate_hz : float
        Most :meth:`take` results per second that are not empty.
    served : iterable of str, optional
        The topics served; default every topic of :data:`ndsmc_core.topics.LAYOUTS`.
    """

    #: Messages kept per topic between two takes (the newest ones).
    RECENT = 32

    def __init__(self, max_rate_hz: float, served: Optional[Iterable[str]] = None):
        self.rate = RateLimit(max_rate_hz)
        self.topics = tuple(served) if served else tuple(topics.LAYOUTS)
        unknown = [t for t in self.topics if t not in topics.LAYOUTS]
        if unknown:
            raise ValueError(f'not ndsmc topics: {unknown}')
        #: topic -> the last RECENT accepted messages since the last take, by stamp
        self._pending: Dict[str, Dict[float, Outgoing]] = {}
        self._last_t: Dict[str, float] = {}
        self._sent_layout: Dict[str, topics.Layout] = {}
        #: topic -> messages offered (accepted or not)
        self.offered: Dict[str, int] = {t: 0 for t in self.topics}
        #: topic -> messages refused (non-finite, wrong size, unknown label)
        self.refused: Dict[str, int] = {t: 0 for t in self.topics}
        #: topic -> messages handed out by take()
        self.sent: Dict[str, int] = {t: 0 for t in self.topics}
        self._events: deque = deque(maxlen=MAX_PENDING_EVENTS)
        #: True while the controller's mode should be asked of it (at the start, and
        #: after the controller configured again: a restart may run another mode)
        self.mode_wanted = True
        #: change-log messages offered, refused (not an event), dropped (too many waiting)
        self.events_offered = self.events_refused = self.events_dropped = 0

    def announce(self) -> List[topics.Layout]:
        """Return the layouts of the served topics that have only one, taken as sent.

        The viewer advertises their channels at its start, before a client connects, and
        :meth:`take` does not flag them as new. A channel first advertised while a client
        is connected can be lost to that client (seen with the Foxglove SDK on a loaded
        machine: the page's subscription to /plant/state was refused as an unknown
        channel, and the page showed no y); only the topics whose layout follows the run
        (the controller's internals, the plant's timing) are still advertised later.
        """
        out = [topics.LAYOUTS[t] for t in self.topics if len(topics.layouts_of(t)) == 1]
        for layout in out:
            self._sent_layout[layout.topic] = layout
        return out

    def offer(self, topic: str, label: str, data: Sequence[float]) -> Optional[str]:
        """Keep ``data`` as the newest message of ``topic``; return why not, or None.

        ``label`` is the message's ``layout.dim[0].label`` (empty: the topic's fixed
        layout). A refused message leaves the newest accepted one in place.
        """
        self.offered[topic] += 1
        try:
            layout = (topics.layout_for_label(topic, label) if label
                      else topics.LAYOUTS[topic])
            values = message_of(layout, data)
        except topics.LayoutError as exc:
            self.refused[topic] += 1
            return str(exc)
        recent = self._pending.setdefault(topic, {})
        recent.pop(values['t'], None)           # a stamp again: the newer message wins
        recent[values['t']] = Outgoing(layout, values, False)
        if len(recent) > self.RECENT:
            del recent[next(iter(recent))]
        return None

    def offer_event(self, text: str) -> Optional[str]:
        """Queue a change-log message (its JSON text); return why not, or None."""
        self.events_offered += 1
        try:
            ev = events.decode(text)
        except events.EventError as exc:
            self.events_refused += 1
            return str(exc)
        if (ev['kind'] == 'lifecycle' and ev.get('node') == CONTROLLER
                and ev.get('transition') == 'configure'):
            self.mode_wanted = True
        self._queue(marker(ev))
        return None

    def offer_mode(self, mode: str) -> None:
        """Queue the controller's mode, as asked of it (:func:`mode_marker`)."""
        self.mode_wanted = False
        self._queue(mode_marker(mode))

    def _queue(self, item) -> None:
        if len(self._events) == self._events.maxlen:
            self.events_dropped += 1
        self._events.append(item)

    def take_events(self) -> List[Dict[str, object]]:
        """Return the queued events and mode reports, oldest first, and clear them."""
        out = list(self._events)
        self._events.clear()
        return out

    def take(self, now: float) -> List[Outgoing]:
        """Return the messages to send now (empty unless a period has passed).

        Each topic with news since the last take gives one message, in the order of
        :attr:`topics`: the one stamped t*, the oldest of the newest stamps of these
        topics, if it has it (so they show one instant), else its newest; its newest
        too where t* is not after the last it gave (unless all its news is older: the
        stamps started again, a new run). The pending messages are then cleared.
        """
        if not self._pending or not self.rate.due(now):
            return []
        newest = {tp: max(r) for tp, r in self._pending.items()}
        t_star = min(newest.values())
        out = []
        for topic in self.topics:
            recent = self._pending.pop(topic, None)
            if recent is None:
                continue
            t = t_star if t_star in recent else newest[topic]
            last = self._last_t.get(topic)
            if last is not None and t <= last < newest[topic]:
                t = newest[topic]           # no step back in time on a topic
            self._last_t[topic] = t
            item = recent[t]
            new = self._sent_layout.get(topic) != item.layout
            self._sent_layout[topic] = item.layout
            self.sent[topic] += 1
            out.append(Outgoing(item.layout, item.values, new))
        return out


#: The files of the web page, by URL path, with their content types.
PAGE_FILES: Dict[str, str] = {
    'index.html': 'text/html; charset=utf-8',
    'viewer.js': 'text/javascript; charset=utf-8',
    'uPlot.iife.min.js': 'text/javascript; charset=utf-8',
    'uPlot.min.css': 'text/css; charset=utf-8',
    'uPlot.LICENSE': 'text/plain; charset=utf-8',
}


class PageServer:
    """The viewer's web page over HTTP, in a thread of its own.

    Parameters
    ----------
    host, port : str, int
        Where to listen; port 0 takes a free one (:attr:`port` says which).
    web_dir : path-like
        The folder with :data:`PAGE_FILES`; every one must be there.
    ws_port : int
        The WebSocket server's port, given to the page as ``config.json``.
    """

    def __init__(self, host: str, port: int, web_dir, ws_port: int):
        web = pathlib.Path(web_dir)
        missing = [n for n in PAGE_FILES if not (web / n).is_file()]
        if missing:
            raise FileNotFoundError(f'{web}: the web page lacks {missing}')
        files = {n: (t, (web / n).read_bytes()) for n, t in PAGE_FILES.items()}
        files['config.json'] = ('application/json',
                                json.dumps({'ws_port': int(ws_port)}).encode())
        files[''] = files['index.html']

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - the name http.server calls
                name = self.path.split('?', 1)[0].lstrip('/')
                if name not in files:
                    self.send_error(404)
                    return
                ctype, body = files[name]
                self.send_response(200)
                self.send_header('Content-Type', ctype)
                self.send_header('Content-Length', str(len(body)))
                self.send_header('Cache-Control', 'no-store')
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *_args):
                pass

        self._httpd = http.server.ThreadingHTTPServer((host, int(port)), Handler)
        self._httpd.daemon_threads = True
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        name='ndsmc-viewer-page', daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop serving and close the socket."""
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(2.0)
