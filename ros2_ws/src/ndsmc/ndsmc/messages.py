"""std_msgs/Float64MultiArray <-> the topic layouts of ``ndsmc_core.topics``.

Outgoing messages carry their layout in ``layout.dim[0]``: ``label`` is the
comma-separated field list (``topics.Layout.label``), ``size`` and ``stride`` the field
count. Incoming messages are checked against the layout the subscriber expects before
anything reaches the core: a wrong label, a wrong size or a non-finite value drops the
message with a warning (throttled per topic and kind of fault), and it is counted. A
dropped message is never propagated, so a NaN on the wire can not become a NaN command.

A message without any ``layout.dim`` (a hand-written publisher, ``ros2 topic pub``) is
accepted if its size fits; a message whose label names other fields is not.
"""

from __future__ import annotations

import array
import time
from typing import Dict, Iterable, Optional, Sequence

from ndsmc_core import topics
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

__all__ = ['to_msg', 'check_msg', 'InputGate', 'WarnThrottle']


def to_msg(layout: topics.Layout, data: Sequence[float]) -> Float64MultiArray:
    """Return a Float64MultiArray of ``data`` labelled with ``layout``.

    Parameters
    ----------
    layout : topics.Layout
        The topic's layout; ``len(data)`` must equal ``layout.size``.
    data : sequence of float
        Message values in layout order, ``data[0]`` the stamp t.

    Raises
    ------
    topics.LayoutError
        If the size is wrong (a programming error, never a message on the wire).
    """
    if len(data) != layout.size:
        raise topics.LayoutError(
            f'{layout.topic}: expected {layout.size} values ({layout.label}), got {len(data)}')
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(
        dim=[MultiArrayDimension(label=layout.label, size=layout.size, stride=layout.size)],
        data_offset=0)
    msg.data = array.array('d', data)
    return msg


def check_msg(msg: Float64MultiArray, layouts: Iterable[topics.Layout]) -> topics.Layout:
    """Return the layout among ``layouts`` that ``msg`` satisfies.

    Raises
    ------
    topics.LayoutError
        Naming what is wrong: label, size, data offset or a non-finite field.
    """
    layouts = tuple(layouts)
    dims = msg.layout.dim
    data = msg.data
    if msg.layout.data_offset != 0:
        raise topics.LayoutError(
            f'{layouts[0].topic}: data_offset {msg.layout.data_offset} is not supported')
    if dims:
        label = dims[0].label
        matching = [lay for lay in layouts if lay.label == label]
        if not matching:
            raise topics.LayoutError(
                f'{layouts[0].topic}: label {label!r} is not '
                f'{" or ".join(repr(lay.label) for lay in layouts)}')
        layout = matching[0]
    else:
        matching = [lay for lay in layouts if lay.size == len(data)]
        if not matching:
            raise topics.LayoutError(
                f'{layouts[0].topic}: {len(data)} values and no label; expected '
                f'{" or ".join(str(lay.size) for lay in layouts)}')
        layout = matching[0]
    layout.check(data)
    return layout


class WarnThrottle:
    """Log a repeated warning at most once per ``period_s`` per key, with the count."""

    def __init__(self, logger, period_s: float = 2.0):
        self._logger = logger
        self._period = period_s
        self._last: Dict[str, float] = {}
        self._suppressed: Dict[str, int] = {}

    def warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self._period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        more = self._suppressed.pop(key, 0)
        self._last[key] = now
        self._logger.warning(text + (f' ({more} more like this suppressed)' if more else ''))


class InputGate:
    """Validate incoming messages of one topic against its layout(s).

    ``accept(msg)`` returns the data as a float64 array, or None when the message was
    dropped (counted in ``dropped`` and warned about, throttled).
    """

    def __init__(self, layouts, logger, throttle: Optional[WarnThrottle] = None):
        if isinstance(layouts, topics.Layout):
            layouts = (layouts,)
        self.layouts = tuple(layouts)
        self.topic = self.layouts[0].topic
        self.dropped = 0
        self.accepted = 0
        self._throttle = throttle or WarnThrottle(logger)

    def accept(self, msg: Float64MultiArray) -> Optional[np.ndarray]:
        try:
            check_msg(msg, self.layouts)
        except topics.LayoutError as exc:
            self.dropped += 1
            text = str(exc)
            kind = ('non-finite' if 'non-finite' in text else 'label' if 'label' in text
                    else 'size')
            self._throttle.warn(f'drop {self.topic} {kind}',
                                f'dropped a message on {self.topic}: {exc} '
                                f'[{self.dropped} dropped so far]')
            return None
        self.accepted += 1
        return np.array(msg.data, dtype=float)
