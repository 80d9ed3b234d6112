"""ROS adapters of the ROS-free runners (``ndsmc_core.runners``) shared by the loop nodes.

:class:`RunnerAdapter` unpacks a message, hands it to a runner with its receive time
and carries out the runner's actions (publish, throttled warnings, log lines, the
change log). :class:`SecondPublisherCheck` asks the graph who publishes the input
topics and warns about a second publisher. No decision is taken here: the runners and
the classes of ``ndsmc_core.inputs`` decide.
"""

from __future__ import annotations

import time
from typing import Callable, Dict, Iterable

from ndsmc import messages
from ndsmc_core import inputs, runners

__all__ = ['RunnerAdapter', 'SecondPublisherCheck', 'received_steady']


class RunnerAdapter:
    """Feed messages to a runner of ``ndsmc_core.runners`` and carry out its actions.

    Parameters
    ----------
    node
        The ROS node (its logger).
    publishers : dict
        Topic name -> publisher, for the runner's ``Publish`` actions.
    on_changed : callable
        Called for a ``Changed`` action (publish the core's new change-log events).
    """

    def __init__(self, node, publishers: Dict[str, object], on_changed: Callable[[], None]):
        self._logger = node.get_logger()
        self.throttle = messages.WarnThrottle(self._logger)
        self.publishers = publishers
        self._on_changed = on_changed
        self._silent: set = set()

    def callback(self, method, topic: str) -> Callable:
        """Return ``fn(msg, info)`` feeding ``method`` (for ``executor.subscription_callback``).

        The first message of ``topic`` this process receives is logged with its stamp:
        after a respawn the log shows when each input began to flow (DDS matching).
        """
        self._silent.add(topic)

        def fn(msg, info):
            if topic in self._silent:
                self._silent.discard(topic)
                off = msg.layout.data_offset
                stamp = float(msg.data[off]) if 0 <= off < len(msg.data) else None
                self._logger.info(f'first message on {topic} (stamp {stamp!r})')
            self.feed(method, msg, info)
        return fn

    def feed(self, method, msg, info=None) -> None:
        """Unpack ``msg`` (and rclpy's message ``info``), call ``method``, carry it out."""
        dims = msg.layout.dim
        self.carry_out(method(msg.data, dims[0].label if dims else None,
                              msg.layout.data_offset, received_steady(info),
                              time.monotonic()))

    def carry_out(self, actions: Iterable) -> None:
        for a in actions:
            if isinstance(a, runners.Publish):
                self.publishers[a.layout.topic].publish(messages.to_msg(a.layout, a.data))
            elif isinstance(a, runners.Warn):
                self.throttle.warn(a.key, a.text)
            elif isinstance(a, runners.Log):
                getattr(self._logger, a.level)(a.text)
            elif isinstance(a, runners.Changed):
                self._on_changed()
            else:   # a runner's action this adapter does not know: a programming error
                raise TypeError(f'unknown runner action {a!r}')


def received_steady(info) -> float:
    """When DDS received the message (rclpy's ``info``), in steady seconds, else now.

    ``info['received_timestamp']`` is on the system clock; the runners' times are
    steady, so the message's age is taken off the steady now. A node that was
    descheduled and then works off its queue thus gives each message its arrival, and
    the queued stamps are no jump.
    """
    try:
        ns = info['received_timestamp']
    except (TypeError, KeyError):
        ns = 0
    now = time.monotonic()
    return now - max(0.0, time.time() - ns * 1e-9) if ns else now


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
    def second_publisher(self) -> bool:
        """More than one publisher on an input topic at the last poll."""
        return any(len(w.current) > 1 for w in self.watches.values())

    @property
    def events(self) -> int:
        return sum(w.events for w in self.watches.values())

    def counters(self) -> Dict[str, object]:
        out: Dict[str, object] = {'second_publisher_events': self.events}
        for tp, w in self.watches.items():
            out[f'publishers {tp}'] = ', '.join(w.current)
        return out
