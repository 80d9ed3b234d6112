"""std_msgs/Float64MultiArray <-> the topic layouts of ``ndsmc_core.topics``.

Outgoing messages carry their layout in ``layout.dim[0]``: ``label`` is the
comma-separated field list (``topics.Layout.label``), ``size`` and ``stride`` the field
count. Incoming messages are checked by ``ndsmc_core.inputs`` (the ROS-free pipeline,
where every decision lives) against the layout the subscriber expects before anything
reaches the core: a wrong label, a wrong size, a non-finite value or a value beyond its
magnitude limit drops the message with a warning (throttled per topic and reason), and
it is counted per reason. A dropped message is never propagated, so a NaN on the wire
can not become a NaN command.

A message without any ``layout.dim`` (a hand-written publisher, ``ros2 topic pub``) is
accepted if its size fits; a message whose label names other fields is not.
"""

from __future__ import annotations

import array
import time
from typing import Dict, Iterable, Optional, Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ndsmc_core import inputs, topics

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


def _label(msg: Float64MultiArray) -> Optional[str]:
    dims = msg.layout.dim
    return dims[0].label if dims else None


def check_msg(msg: Float64MultiArray, layouts: Iterable[topics.Layout]) -> topics.Layout:
    """Return the layout among ``layouts`` that ``msg`` satisfies.

    The decision is ``ndsmc_core.inputs.check_layout``; this only unpacks the message.

    Raises
    ------
    topics.LayoutError
        Naming what is wrong: label, size, data offset or a non-finite field.
    """
    return inputs.check_layout(msg.data, _label(msg), msg.layout.data_offset, layouts)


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
    """Validate incoming messages of one topic: layout, finiteness and magnitude.

    An adapter over ``ndsmc_core.inputs.MessageCheck``: ``accept(msg)`` returns the
    data as a float64 array, or None when the message was dropped (counted in
    ``dropped`` and per reason in ``counts``, and warned about, throttled).

    Parameters
    ----------
    layouts : topics.Layout or sequence of them
    logger
        The node's logger (``warning``).
    throttle : WarnThrottle, optional
    limits : sequence of float, optional
        Magnitude limit per field after t (the ``state_limit`` parameter and friends).
    """

    def __init__(self, layouts, logger, throttle: Optional[WarnThrottle] = None,
                 limits: Optional[Sequence[float]] = None):
        self.check = inputs.MessageCheck(layouts, limits)
        self.layouts = self.check.layouts
        self.topic = self.check.topic
        self._throttle = throttle or WarnThrottle(logger)

    @property
    def dropped(self) -> int:
        return self.check.dropped

    @property
    def accepted(self) -> int:
        return self.check.accepted

    @property
    def counts(self) -> Dict[str, int]:
        return self.check.counts

    def accept(self, msg: Float64MultiArray) -> Optional[np.ndarray]:
        try:
            return self.check.check(msg.data, _label(msg), msg.layout.data_offset)
        except inputs.InputRejected as exc:
            self._throttle.warn(f'drop {self.topic} {exc.reason}',
                                f'dropped a message on {self.topic}: {exc} '
                                f'[{self.dropped} dropped so far]')
            return None
