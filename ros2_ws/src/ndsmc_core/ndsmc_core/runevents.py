"""A run's events and the plant's status: the files run_loop.sh and the plant write.

``events.json`` (:class:`Events`) holds every death and restart of a node during a
``scripts/run_loop.sh`` run (the analysis marks the outages from it, docs/analysis.md);
the plant's status file (:func:`write_status`, named by :data:`STATUS_ENV`) its progress,
which run_loop shows. Both are written with :mod:`json` at once (a reader never sees
half of one). Light on purpose (no numpy): run_loop runs the CLI at a death, between it
and the restart::

    python -m ndsmc_core.runevents FILE NODE EVENT WALL_TIME [KEY=N ...]

``exit_status=N`` (a shell's exit status) adds the signal's name where N > 128.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence

#: The environment variable naming the file the plant writes its progress to.
STATUS_ENV = 'NDSMC_STATUS_FILE'
EVENTS_NAME = 'events.json'
EVENTS_VERSION = 1


class Events:
    """Deaths and restarts of nodes during a run: ``events.json`` (docs/analysis.md).

    ``{"version": 1, "events": [{"node": ..., "event": "died"|"restarted",
    "wall_time": s, ...}, ...]}``, written with :mod:`json` (any node name or text is
    escaped).
    """

    def __init__(self):
        self.events: List[Dict[str, Any]] = []

    def add(self, node: str, event: str, wall_time: float, **fields: Any) -> Dict[str, Any]:
        """Append one event and return it."""
        if not math.isfinite(wall_time):
            raise ValueError(f'event {event!r} of {node!r}: wall_time {wall_time!r} '
                             'is not finite')
        e = {'node': node, 'event': event, 'wall_time': wall_time, **fields}
        self.events.append(e)
        return e

    def text(self) -> str:
        """Return the JSON document."""
        body = ',\n'.join('  ' + json.dumps(e) for e in self.events)
        return (f'{{"version": {EVENTS_VERSION}, "events": [\n' + body
                + ('\n' if body else '') + ']}\n')

    @classmethod
    def load(cls, path: str) -> 'Events':
        """Return the events of ``path`` (none if there is no such file yet)."""
        out = cls()
        if os.path.exists(path):
            with open(path, encoding='utf8') as f:
                doc = json.load(f)
            if doc.get('version') != EVENTS_VERSION:
                raise ValueError(f'{path}: events version {doc.get("version")!r}, not '
                                 f'{EVENTS_VERSION}')
            out.events = list(doc['events'])
        return out

    def write(self, path: str) -> None:
        """Write the document to ``path`` at once (a reader never sees half of it)."""
        tmp = path + '.tmp'
        with open(tmp, 'w', encoding='utf8') as f:
            f.write(self.text())
        os.replace(tmp, path)


def died_fields(returncode: int) -> Dict[str, Any]:
    """Return the fields of a ``died`` event from a process's return code.

    The exit status as a shell gives it (128 + N for signal N), and the signal's name.

    ``returncode`` is Python's (-N for signal N) or a shell's exit status (128 + N).
    """
    n = -returncode if returncode < 0 else returncode - 128 if returncode > 128 else 0
    if not n:
        return {'exit_status': returncode}
    try:
        name = signal.Signals(n).name
    except ValueError:
        name = f'SIG{n}'
    return {'exit_status': 128 + n, 'signal': name}


def write_status(path: str, t: float, total: Optional[float], step: int) -> None:
    """Write the plant's progress to ``path`` at once.

    Simulated t, the run's length (None: open-ended), the step and, as ``text``,
    :func:`progress_text`, as JSON on one line (run_loop.sh shows ``text``).
    """
    status = {'t': t, 'total': total, 'step': step}
    status['text'] = progress_text(status)
    tmp = f'{path}.{os.getpid()}.tmp'
    with open(tmp, 'w', encoding='utf8') as f:
        json.dump(status, f)
        f.write('\n')
    os.replace(tmp, path)


def read_status(path: str) -> Optional[Dict[str, Any]]:
    """Return the plant's last progress from ``path``, or None if there is none yet."""
    try:
        with open(path, encoding='utf8') as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def progress_text(status: Optional[Mapping[str, Any]]) -> str:
    """Return the progress as the plant logs it: ``progress t=1.23/10 s``."""
    if not status:
        return 'starting (waiting for the graph)'
    total = f'/{status["total"]:g}' if status.get('total') else ''
    return f'progress t={status["t"]:.2f}{total} s'


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m ndsmc_core.runevents FILE NODE EVENT WALL_TIME [KEY=N ...]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) < 4:
        print('runevents: expected FILE NODE EVENT WALL_TIME [KEY=N ...]', file=sys.stderr)
        return 2
    path, node, event, wall_time = argv[:4]
    fields: Dict[str, Any] = {}
    for kv in argv[4:]:
        key, _, value = kv.partition('=')
        if key == 'exit_status':
            fields.update(died_fields(int(value)))
        else:
            fields[key] = int(value)
    events = Events.load(path)
    events.add(node, event, float(wall_time), **fields)
    events.write(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
