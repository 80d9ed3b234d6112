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
- **a limited rate**: :meth:`LiveView.take` gives, at most once per slot of
  ``1 / max_rate_hz`` seconds (:class:`RateLimit`), the newest message of each topic
  that has a new one; the ones in between are dropped;
- **never a non-finite value**: a message with NaN or inf (which JSON cannot carry)
  or of the wrong size is refused by :meth:`LiveView.offer` and counted, never sent;
- **the layout a message says it has**: a message is read with the layout of its
  label (``/controller/internals`` has two); a topic whose layout changes gets a new
  channel (:attr:`Outgoing.new_layout`).

The viewer's web page (:class:`PageServer`, standard library only) serves the fixed
files of the page (:data:`PAGE_FILES`, the ``web/`` folder of the ndsmc package: the
page, its script and the vendored uPlot with its license) and ``config.json`` (the
WebSocket port) over HTTP; nothing else, and nothing from elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
import http.server
import json
import math
import pathlib
import threading
from typing import Dict, Iterable, List, Optional, Sequence

from . import topics

__all__ = ['json_schema', 'schema_name', 'message_of', 'RateLimit', 'Outgoing', 'LiveView',
           'PAGE_FILES', 'PageServer']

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
    """The newest message of each served topic, handed out at a limited rate.

    Parameters
    ----------
    max_rate_hz : float
        Most :meth:`take` results per second that are not empty.
    served : iterable of str, optional
        The topics served; default every topic of :data:`ndsmc_core.topics.LAYOUTS`.
    """

    def __init__(self, max_rate_hz: float, served: Optional[Iterable[str]] = None):
        self.rate = RateLimit(max_rate_hz)
        self.topics = tuple(served) if served else tuple(topics.LAYOUTS)
        unknown = [t for t in self.topics if t not in topics.LAYOUTS]
        if unknown:
            raise ValueError(f'not ndsmc topics: {unknown}')
        self._pending: Dict[str, Outgoing] = {}
        self._sent_layout: Dict[str, topics.Layout] = {}
        #: topic -> messages offered (accepted or not)
        self.offered: Dict[str, int] = {t: 0 for t in self.topics}
        #: topic -> messages refused (non-finite, wrong size, unknown label)
        self.refused: Dict[str, int] = {t: 0 for t in self.topics}
        #: topic -> messages handed out by take()
        self.sent: Dict[str, int] = {t: 0 for t in self.topics}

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
        self._pending[topic] = Outgoing(layout, values, False)
        return None

    def take(self, now: float) -> List[Outgoing]:
        """Return the messages to send now (empty unless a period has passed).

        Each topic with a message newer than the last one taken gives its newest, in
        the order of :attr:`topics`; the pending messages are then cleared.
        """
        if not self._pending or not self.rate.due(now):
            return []
        out = []
        for topic in self.topics:
            item = self._pending.pop(topic, None)
            if item is None:
                continue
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
