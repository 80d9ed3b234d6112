"""ROS adapters of the ROS-free input pipeline (``ndsmc_core.inputs``) shared by the nodes.

:class:`StreamInput` runs one input topic through the layout/magnitude check and the
stamp gate, warns (throttled) about each drop and once per re-synchronisation, and
gives the counters for /diagnostics. :class:`SecondPublisherCheck` asks the graph who
publishes the input topics and warns about a second publisher. No decision is taken
here: the classes of ``ndsmc_core.inputs`` decide.
"""

from __future__ import annotations

import time
from typing import Dict, Iterable, Optional, Sequence, Tuple

from ndsmc import messages
from ndsmc_core import inputs
import numpy as np

__all__ = ['StreamInput', 'SecondPublisherCheck']


class StreamInput:
    """One input topic: message check, magnitude gate, stamp gate.

    Parameters
    ----------
    name : str
        Short name for messages and diagnostics keys (``state``, ``estimate``, ...).
    layouts : topics.Layout or sequence of them
    logger
    throttle : messages.WarnThrottle
    limits : sequence of float, optional
        Magnitude limit per field after t.
    max_gap, resync_after, max_skip : float, optional
        The stamp gate (``inputs.StampGate``); max_gap None: no stamp gate (the caller
        judges stamps itself).
    """

    def __init__(self, name: str, layouts, logger, throttle: messages.WarnThrottle,
                 limits: Optional[Sequence[float]] = None, max_gap: Optional[float] = None,
                 resync_after: float = 0.0, max_skip: float = 0.0):
        self.name = name
        self.gate = messages.InputGate(layouts, logger, throttle, limits)
        self.stamps = (None if max_gap is None
                       else inputs.StampGate(max_gap, resync_after, max_skip))
        self._logger = logger
        self._throttle = throttle
        self.topic = self.gate.topic

    def accept(self, msg, info=None,
               ceiling: Optional[float] = None) -> Tuple[Optional[np.ndarray], str]:
        """Check one message; return ``(data, verdict)``.

        ``ceiling``: the newest stamp of the stream this one answers (``StampGate.offer``).

        data is None if dropped; verdict is that of the stamp gate (``inputs.FIRST``,
        ``ACCEPT``, ``RESYNC``) or ``'drop'``.

        ``info`` is rclpy's message info (a subscription callback with two arguments):
        its ``received_timestamp`` (when DDS received the message, system clock) is the
        gate's time, so a node that was descheduled and then works off its queue does
        not see the queued stamps as a jump.
        """
        data = self.gate.accept(msg)
        if data is None:
            return None, 'drop'
        if self.stamps is None:
            return data, inputs.ACCEPT
        ref, ref_at = self.stamps.reference, self.stamps.reference_time
        now = _arrival(info)
        verdict = self.stamps.offer(float(data[0]), now, ceiling)
        if verdict in (inputs.OLD, inputs.JUMP):
            why = ('does not advance' if verdict == inputs.OLD
                   else f'jumps forward by more than max_stamp_gap {self.stamps.max_gap} s '
                        'plus the time elapsed')
            n = self.stamps.counts[verdict]
            self._throttle.warn(f'stamp {self.topic} {verdict}',
                                f'dropped a message on {self.topic}: stamp {float(data[0])!r} '
                                f'{why} (reference {ref!r}, received '
                                f'{now - ref_at:.3f} s before) [{n} so far]')
            return None, 'drop'
        if verdict == inputs.RESYNC:
            self._logger.warning(
                f're-synchronised to {self.topic}: stamps rejected for more than '
                f'{self.stamps.resync_after} s formed one consistent stream; new reference '
                f'{float(data[0])!r} (was {ref!r}); integrators reset '
                f'[{self.stamps.resyncs} re-synchronisations so far]')
        return data, verdict

    @property
    def dropped(self) -> int:
        """Every message dropped on this topic (layout, magnitude and stamp)."""
        extra = 0 if self.stamps is None else sum(self.stamps.counts.values())
        return self.gate.dropped + extra

    @property
    def resyncs(self) -> int:
        return 0 if self.stamps is None else self.stamps.resyncs

    def counters(self) -> Dict[str, int]:
        """``<name>_<reason>`` -> count, for /diagnostics (every reason, zeros too)."""
        out = {f'{self.name}_{r}': n for r, n in self.gate.counts.items()}
        if self.stamps is not None:
            for r, n in self.stamps.counts.items():
                out[f'{self.name}_{r}'] = n
        return out


def _arrival(info) -> float:
    """Seconds (system clock) the message was received by DDS, else now."""
    try:
        ns = info['received_timestamp']
    except (TypeError, KeyError):
        ns = 0
    return ns * 1e-9 if ns else time.time()


class SecondPublisherCheck:
    """Warn (and report) when an input topic has more than one publisher.

    ``poll()`` (from the diagnostics timer) reads ``get_publishers_info_by_topic`` of
    each topic and hands the node names to ``inputs.PublisherWatch``.
    """

    def __init__(self, node, topic_names: Iterable[str]):
        self._node = node
        self.watches = {tp: inputs.PublisherWatch(tp) for tp in topic_names}

    def poll(self) -> None:
        for tp, watch in self.watches.items():
            try:
                infos = self._node.get_publishers_info_by_topic(tp)
            except Exception:  # noqa: BLE001 - graph queries fail while shutting down
                return
            names = [(i.node_namespace.rstrip('/') + '/' + i.node_name).lstrip('/')
                     for i in infos]
            text = watch.update(names)
            if text:
                self._node.get_logger().warning(text)

    @property
    def events(self) -> int:
        return sum(w.events for w in self.watches.values())

    def counters(self) -> Dict[str, object]:
        out: Dict[str, object] = {'second_publisher_events': self.events}
        for tp, w in self.watches.items():
            out[f'publishers {tp}'] = ', '.join(w.current)
        return out
