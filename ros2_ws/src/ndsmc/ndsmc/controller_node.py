"""controller: SMC, DSMC or DSMC-LTRO of ndsmc_core as a ROS node (parameter ``mode``).

Subscribes ``/plant/state`` and, in ``smc`` and ``dsmc`` modes, ``/observer/estimate``;
publishes ``/controller/command`` [t, v] (the plant input for the state stamped t),
``/controller/internals`` (its label says which fields, see
``topics.internals_layout``) and ``/diagnostics``.

Synchronisation by stamp (design.md): the controller steps when the state and the
estimate with the same stamp are both in; in ``dsmc_ltro`` mode its own LTRO is the
observer and it steps on the state alone (the neural observer may keep running, so both
estimates are recorded). States or estimates older than the last stamp used are
discarded and counted as unmatched. The core advances the controller states over the
actual interval between stamps.
"""

from __future__ import annotations

import time
from typing import Dict

from ndsmc import messages, node_support, params_ros
from ndsmc_core import controllers, observer, params, topics
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'controller'
_MAX_PENDING = 100


class ControllerNode(Node):
    """The controller node (see the module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        src = params_ros.source_text()
        values = params_ros.declare_specs(self, params.SPECS[NODE_NAME], src)
        self.common = params_ros.build(params.common_params, values, src)
        self.controller_params = params_ros.build(params.controller_params, values, src)
        diag_period = float(params_ros.declare_extra(
            self, 'diagnostics_period_s', 1.0, 'Period of /diagnostics [s].', src))
        qos_pub, qos = node_support.declare_qos_parameters(self)
        params_ros.check_unknown(self, NODE_NAME)
        params_ros.refuse_runtime_changes(self)
        self.controller = controllers.make_controller(self.controller_params, self.common)
        self.mode = self.controller.mode
        self.uses_observer = self.mode != 'dsmc_ltro'
        self._internals = topics.internals_layout(self.mode)

        self._pub_cmd = self.create_publisher(Float64MultiArray, topics.COMMAND.topic,
                                              qos_pub)
        self._pub_int = self.create_publisher(Float64MultiArray, self._internals.topic,
                                              qos_pub)
        self._diag = node_support.Diagnostics(self, hardware_id='controller')
        self._throttle = messages.WarnThrottle(self.get_logger())
        self._gate_state = messages.InputGate(topics.STATE, self.get_logger(), self._throttle)
        self._gate_est = messages.InputGate(topics.ESTIMATE, self.get_logger(), self._throttle)
        self.create_subscription(Float64MultiArray, topics.STATE.topic, self._on_state, qos)
        if self.uses_observer:
            self.create_subscription(Float64MultiArray, topics.ESTIMATE.topic,
                                     self._on_estimate, qos)

        self._states: Dict[float, np.ndarray] = {}
        self._estimates: Dict[float, np.ndarray] = {}
        self._last_t = None
        self.steps = 0
        self.unmatched = 0
        self.errors = 0
        self._exec = node_support.PeriodStats(float(self.common.dt))
        self.create_timer(diag_period, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'mode {self.mode}'
                               + ('' if self.uses_observer else ' (LTRO, no neural observer)'))

    def _stale(self, t: float, what: str) -> bool:
        if self._last_t is not None and t <= self._last_t:
            self.unmatched += 1
            self._throttle.warn('old', f'discarded {what} stamped {t!r}: not newer than '
                                f'{self._last_t!r}')
            return True
        return False

    def _on_state(self, msg):
        data = self._gate_state.accept(msg)
        if data is None or self._stale(float(data[0]), 'state'):
            return
        t = float(data[0])
        if not self.uses_observer:
            self._step(t, data[1:3], None)
            return
        self._states[t] = data[1:3].copy()
        self._match(t)

    def _on_estimate(self, msg):
        data = self._gate_est.accept(msg)
        if data is None or self._stale(float(data[0]), 'estimate'):
            return
        t = float(data[0])
        self._estimates[t] = data
        self._match(t)

    def _match(self, t: float):
        if t in self._states and t in self._estimates:
            x = self._states.pop(t)
            est = observer.Estimate.from_message(self._estimates.pop(t))
            older = [s for s in self._states if s < t] + [s for s in self._estimates if s < t]
            for s in older:
                self._states.pop(s, None)
                self._estimates.pop(s, None)
            if older:
                self.unmatched += len(older)
                self._throttle.warn('unmatched', f'{len(older)} state/estimate messages '
                                    f'older than t={t!r} never found their pair')
            self._step(t, x, est)
        else:
            for d in (self._states, self._estimates):
                while len(d) > _MAX_PENDING:
                    d.pop(min(d))

    def _step(self, t, x, est):
        began = time.monotonic()
        try:
            out = self.controller.step(t, np.asarray(x, dtype=float), est)
        except ValueError as exc:   # NonFiniteError: publish nothing
            self.errors += 1
            self._throttle.warn('step', f'controller step at t={t!r} failed, no command '
                                f'published: {exc}')
            return
        self._last_t = t
        self._pub_cmd.publish(messages.to_msg(topics.COMMAND, out.command_message(t)))
        self._pub_int.publish(messages.to_msg(self._internals, out.internals_message(t)))
        self._exec.busy(time.monotonic() - began)
        self.steps += 1

    def _publish_diagnostics(self):
        s = self._exec.summary()
        s.update(mode=self.mode, steps=self.steps, states_dropped=self._gate_state.dropped,
                 estimates_dropped=self._gate_est.dropped, unmatched=self.unmatched,
                 step_errors=self.errors)
        bad = self._gate_state.dropped or self._gate_est.dropped or self.errors
        self._diag.publish(node_support.WARN if bad else node_support.OK,
                           'invalid input dropped' if bad else 'ok', s)


def main(args=None):
    node_support.run_node(ControllerNode, args)


ControllerNode.node_name = NODE_NAME

if __name__ == '__main__':
    main()
