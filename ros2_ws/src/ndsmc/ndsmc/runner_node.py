"""The ROS side shared by the loop nodes whose decisions are a ``ndsmc_core`` runner's.

The neural observer and the controller are the same adapter around different runners
(``ndsmc_core.runners.ObserverRunner``, ``ControllerRunner``): parameters declared from
the node's specs, the lifecycle transitions handed to the runner, the change log, the
live parameters, /diagnostics, a second-publisher check of the inputs, and one
subscription per input whose message goes to one runner method. :class:`RunnerNode`
holds that once; each node's module keeps what differs (its runner, its topics, its
timers, its log line).
"""

from __future__ import annotations

from typing import Callable, Iterable, Tuple

from ndsmc import input_adapter, live_params, node_support, params_ros
from ndsmc.executor import subscription_callback
from ndsmc_core import params, topics
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Float64MultiArray


class RunnerNode(node_support.ManagedNode):
    """A managed loop node that carries out what its runner (``self.runner``) returns.

    A subclass sets ``node_name`` and ``input_topics`` (the inputs autostart waits for a
    publisher of, and whose second publishers are reported), builds ``self.runner`` in
    ``_configure`` and then calls :meth:`_wire`.
    """

    node_name: str
    input_topics: Tuple[str, ...]
    #: Keys of the period statistics left out of /diagnostics.
    diagnostics_skip: Tuple[str, ...] = ()

    def __init__(self):
        super().__init__(self.node_name)
        self._src = params_ros.source_text()
        self._values = params_ros.declare_specs(self, params.SPECS[self.node_name],
                                                self._src)
        params_ros.check_unknown(self, self.node_name)
        self._start_lifecycle(bool(self._values['autostart']))

    def _activating(self):
        """Carry out the runner's activation (a restart from where the node stopped)."""
        self._io.carry_out(self.runner.activate())

    def _deactivating(self):
        """Carry out the runner's deactivation (the controller's safe command)."""
        self._io.carry_out(self.runner.deactivate())

    def _lifecycle_t(self):
        r = getattr(self, 'runner', None)
        return None if r is None else r.t

    def _wire(self, core, settings, outputs: Iterable[topics.Layout],
              inputs: Iterable[Tuple[topics.Layout, Callable]]) -> None:
        """Create the node's entities around ``self.runner`` (all owned, inactive).

        ``core`` is the object whose parameters change live, ``outputs`` the layouts
        published (lifecycle publishers), ``inputs`` (layout, runner method) pairs.
        """
        qos_pub, qos = node_support.qos_profiles(settings.qos_publisher_depth,
                                                 settings.qos_depth, settings.qos_reliability)
        self._events = node_support.EventLog(self)
        self._own('pub', self._events._pub)
        self._live = live_params.LiveParameters(self, params.SPECS[self.node_name], core,
                                                self._events, lambda: self.runner.t)
        pubs = {lay.topic: self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, lay.topic, qos_pub)) for lay in outputs}
        self._diag = node_support.Diagnostics(self, hardware_id=self.node_name)
        self._own('pub', self._diag._pub)
        self._io = input_adapter.RunnerAdapter(self, pubs, self._live.after_step)
        self._pub_watch = input_adapter.SecondPublisherCheck(self, list(self.input_topics))
        for lay, method in inputs:
            self._own('sub', self.create_subscription(
                Float64MultiArray, lay.topic,
                subscription_callback(self._io.callback(method, lay.topic)), qos))
        self._own('timer', self.create_timer(settings.diagnostics_period_s,
                                             self._publish_diagnostics,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME)))

    def _publish_diagnostics(self):
        self._pub_watch.poll()
        s = self._exec.summary()
        for key in self.diagnostics_skip:
            s.pop(key, None)
        s.update(lifecycle=self.lifecycle_state)
        s.update(self.runner.counters())
        s.update(self._pub_watch.counters())
        level, text = self.runner.health(self._pub_watch.second_publisher)
        self._diag.publish(node_support.LEVELS[level], text, s)
