"""The viewer's settings, as specs (the viewer has no math and no common parameters).

The viewer (ndsmc.viewer_node, docs/viewer.md) serves the loop's topics live over the
Foxglove WebSocket protocol; it is started beside a run and never takes part in it.
Its settings are declared read-only from these specs and validated by
node_settings('viewer', ...), like the recorder's.
"""

from __future__ import annotations

import ipaddress
from typing import Tuple

from .engine import ParamSpec
from .. import topics

VIEWER = 'viewer'
_WHY_VIEWER = 'the viewer opens its server at start-up; restart it to change them'


def _check_host(value, _source):
    text = str(value).strip()
    if not text:
        raise ValueError('empty')
    if text == 'localhost':
        return
    try:
        ipaddress.ip_address(text)
    except ValueError:
        raise ValueError('not an IP address or localhost') from None


def _check_topics(items, _source):
    unknown = [t for t in items if t not in topics.LAYOUTS]
    if unknown:
        raise ValueError(f'not ndsmc topics: {unknown}; known: {sorted(topics.LAYOUTS)}')


VIEWER_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('host', 'str', '127.0.0.1',
              'Address the WebSocket server listens on; 127.0.0.1 serves this machine '
              'only, 0.0.0.0 every interface (anyone on the network can then read the '
              'loop).', 'an IP address or localhost', read_only=True, reason=_WHY_VIEWER,
              check=_check_host),
    ParamSpec('port', 'int', 8765,
              'TCP port of the WebSocket server (ws://HOST:PORT); 0: any free port (the '
              'log says which).', 'an integer in [0, 65535]', nonnegative=True,
              maximum=65535, read_only=True, reason=_WHY_VIEWER),
    ParamSpec('http_port', 'int', 8766,
              'TCP port of the web page (http://HOST:HTTP_PORT/: y and its estimate, v, '
              's1, s2 plotted live); 0: any free port (the log says which); -1: no page.',
              'an integer in [-1, 65535]', minimum=-1, maximum=65535, read_only=True,
              reason=_WHY_VIEWER),
    ParamSpec('max_rate_hz', 'float', 50.0,
              'Most messages per second sent per topic [Hz]: each period one message '
              'of each topic with news is sent (of one stamp where the topics have it, '
              'else the newest), the ones in between are dropped.',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_VIEWER),
    ParamSpec('topics', 'str_array', [],
              'Serve these ndsmc topics only; empty: every topic of ndsmc_core.topics.',
              'a list of ndsmc topic names', read_only=True, reason=_WHY_VIEWER,
              check=_check_topics),
)
