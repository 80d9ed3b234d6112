"""neural_observer: the neural observer of ndsmc_core as a ROS node.

Subscribes ``/plant/state`` [t, x1, x2] (plant_sim or a hardware driver) and
``/controller/command`` [t, v]; publishes ``/observer/estimate`` and
``/observer/weights`` stamped with the state's t.

Synchronisation by stamp (design.md): the observer steps on the state stamped t_k once
the command stamped t_{k-1} (the input applied over the interval) is in. With
``sync:=lockstep`` it always waits for that command; with ``sync:=real_time`` (for the
real-time simulator and hardware) it also steps when the next state
arrives first, with the latest command it has, and counts that as a late command. The
core integrates over the actual interval t_k - t_{k-1}, so jittered stamps work
unchanged. States older than the last one used are dropped (out of order). The default
``sync:=auto`` is lockstep under ``use_sim_time:=true`` and real_time otherwise.
"""

from __future__ import annotations

from collections import OrderedDict
import time

from ndsmc import messages, node_support, params_ros
from ndsmc_core import observer, params, topics
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'neural_observer'
_MAX_PENDING = 10000


class ObserverNode(Node):
    """The neural observer node (see the module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        src = params_ros.source_text()
        values = params_ros.declare_specs(self, params.SPECS[NODE_NAME], src)
        self.common = params_ros.build(params.common_params, values, src)
        self.observer_params = params_ros.build(params.observer_params, values, src)
        self.sync = params_ros.declare_extra(
            self, 'sync', 'auto',
            "lockstep: always wait for the previous step's command; real_time: or step "
            'with the latest command when the next state arrives first; auto: lockstep '
            'when use_sim_time is true (the lockstep plant is the sim-time source).', src,
            choices=('auto', 'real_time', 'lockstep'))
        if self.sync == 'auto':
            sim = self.get_parameter('use_sim_time').value
            self.sync = 'lockstep' if sim else 'real_time'
        diag_period = float(params_ros.declare_extra(
            self, 'diagnostics_period_s', 1.0, 'Period of /diagnostics [s].', src))
        qos_pub, qos = node_support.declare_qos_parameters(self)
        params_ros.check_unknown(self, NODE_NAME)
        params_ros.refuse_runtime_changes(self)
        self.observer = observer.NeuralObserver(self.observer_params, self.common)

        self._pub_est = self.create_publisher(Float64MultiArray, topics.ESTIMATE.topic,
                                              qos_pub)
        self._pub_w = self.create_publisher(Float64MultiArray, topics.WEIGHTS.topic, qos_pub)
        self._diag = node_support.Diagnostics(self, hardware_id='neural_observer')
        self._throttle = messages.WarnThrottle(self.get_logger())
        self._gate_state = messages.InputGate(topics.STATE, self.get_logger(), self._throttle)
        self._gate_cmd = messages.InputGate(topics.COMMAND, self.get_logger(), self._throttle)
        self.create_subscription(Float64MultiArray, topics.STATE.topic, self._on_state, qos)
        self.create_subscription(Float64MultiArray, topics.COMMAND.topic, self._on_command, qos)

        self._pending = []                       # [(t, x)] sorted by t
        self._commands = OrderedDict()           # stamp -> v, newest last
        self._prev_t = None
        self._last_v = None
        self.steps = 0
        self.late_commands = 0
        self.out_of_order = 0
        self.errors = 0
        self._exec = node_support.PeriodStats(1.0)
        self.create_timer(diag_period, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'{self.observer_params.law} law, eta={self.observer_params.eta}, '
                               f'rho={self.observer_params.rho}, sync {self.sync}')

    def _on_state(self, msg):
        data = self._gate_state.accept(msg)
        if data is None:
            return
        t = float(data[0])
        if (self._prev_t is not None and t <= self._prev_t) or any(
                t == p for p, _x in self._pending):
            self.out_of_order += 1
            self._throttle.warn('order', f'dropped state stamped {t!r}: not newer than '
                                f'{self._prev_t!r} [{self.out_of_order} so far]')
            return
        self._pending.append((t, data[1:3].copy()))
        self._pending.sort(key=lambda p: p[0])
        if len(self._pending) > _MAX_PENDING:
            self._pending.pop(0)
            self._throttle.warn('pending', f'more than {_MAX_PENDING} states waiting for '
                                'commands; dropping the oldest (is the controller running?)')
        self._process()

    def _on_command(self, msg):
        data = self._gate_cmd.accept(msg)
        if data is None:
            return
        stamp = float(data[0])
        if self._prev_t is not None and stamp < self._prev_t:
            return   # the input of an interval already integrated
        self._commands[stamp] = float(data[1])
        while len(self._commands) > _MAX_PENDING:
            self._commands.popitem(last=False)
        self._process()

    def _input_for(self, prev_t, newer_state_waiting: bool):
        """Return the command applied since the state stamped prev_t, or None to wait."""
        v = self._commands.get(prev_t)
        if v is not None:
            return v
        if self.sync == 'real_time' and newer_state_waiting:
            older = [s for s in self._commands if s <= prev_t]
            self.late_commands += 1
            self._throttle.warn('late', f'command for t={prev_t!r} missing when the next '
                                f'state arrived; using the latest '
                                f'[{self.late_commands} so far]')
            if older:
                return self._commands[max(older)]
            return 0.0 if self._last_v is None else self._last_v
        return None

    def _process(self):
        while self._pending:
            t, x = self._pending[0]
            if self._prev_t is None:
                v_prev = None
            else:
                v_prev = self._input_for(self._prev_t, len(self._pending) > 1)
                if v_prev is None:
                    return
            self._pending.pop(0)
            began = time.monotonic()
            try:
                est = self.observer.step(t, x, v_prev)
            except ValueError as exc:   # NonFiniteError: do not publish
                self.errors += 1
                self._throttle.warn('step', f'observer step at t={t!r} failed, nothing '
                                    f'published: {exc}')
                continue
            self._exec.busy(time.monotonic() - began)
            self._prev_t = t
            if v_prev is not None:
                self._last_v = v_prev
            for s in [s for s in self._commands if s < t]:
                del self._commands[s]
            self._pub_est.publish(messages.to_msg(topics.ESTIMATE, est.to_message(t)))
            self._pub_w.publish(messages.to_msg(topics.WEIGHTS, est.weights_message(t)))
            self.steps += 1

    def _publish_diagnostics(self):
        s = self._exec.summary()
        s.pop('overruns', None)
        s.update(steps=self.steps, states_dropped=self._gate_state.dropped,
                 commands_dropped=self._gate_cmd.dropped, late_commands=self.late_commands,
                 out_of_order=self.out_of_order, step_errors=self.errors,
                 pending=len(self._pending))
        bad = self._gate_state.dropped or self._gate_cmd.dropped or self.errors
        self._diag.publish(node_support.WARN if bad else node_support.OK,
                           'invalid input dropped' if bad else 'ok', s)


def main(args=None):
    node_support.run_node(ObserverNode, args)


ObserverNode.node_name = NODE_NAME

if __name__ == '__main__':
    main()
