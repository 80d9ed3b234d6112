"""neural_observer: the neural observer of ndsmc_core as a ROS node.

Subscribes ``/plant/state`` [t, x1, x2] (plant_sim or a hardware driver) and
``/controller/command`` [t, v]; publishes ``/observer/estimate`` and
``/observer/weights`` stamped with the state's t, ``/neural_observer/events`` (the
change log, ``ndsmc_core.events``) and ``/diagnostics``.

A managed (lifecycle) node (docs/nodes.md, "Lifecycle"; ``node_support.ManagedNode``):
parameters are validated in configure (a bad one fails the transition with the core's
message and nothing is created), activate starts the estimates, deactivate stops them
(inputs are ignored, nothing is published), activate again restarts the observer
cleanly at the first state (the learnt weights kept, as after a long gap), and
cleanup/shutdown release everything. With ``autostart`` (default) the node configures
and activates itself at start. The lifecycle state is on /diagnostics and every
transition in the change log.

Synchronisation by stamp (design.md): the observer steps on the state stamped t_k once
the command stamped t_{k-1} (the input applied over the interval) is in. With
``sync:=lockstep`` it always waits for that command; with ``sync:=real_time`` (for the
real-time simulator and hardware) it also steps when the next state
arrives first, with the latest command it has, and counts that as a late command. The
core integrates over the actual interval t_k - t_{k-1}, so jittered stamps work
unchanged. The default ``sync:=auto`` is lockstep under ``use_sim_time:=true`` and
real_time otherwise.

Every input goes through the pipeline of ``ndsmc_core.inputs`` (docs/nodes.md, "Input
gates"): states through layout, finiteness, ``state_limit`` and the stamp gate
(``max_stamp_gap``, re-synchronisation after ``resync_after_s``: the observer then
restarts cleanly); commands through layout, finiteness and ``command_limit``; the
state/command pairing is ``inputs.CommandPairing``. An interval longer than
``max_interval_s`` restarts the observer at the measured state with its weights kept
(a stalled driver), never one long Euler step; a first state stamped more than
``max_interval_s`` after t = 0 (a respawned observer joining a running loop) starts the
estimate at the measured state instead of xhat0.
"""

from __future__ import annotations

import time

from ndsmc import input_adapter, messages, node_support, params_ros
from ndsmc.executor import subscription_callback
from ndsmc_core import inputs, loop, observer, params, schedule, topics
import numpy as np
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'neural_observer'
_MAX_PENDING = 10000


class ObserverNode(node_support.ManagedNode):
    """The neural observer node, a managed (lifecycle) node (see the module docstring)."""

    #: What autostart waits for a publisher of (node_support.autostart).
    input_topics = (topics.STATE.topic, topics.COMMAND.topic)

    def __init__(self):
        super().__init__(NODE_NAME)
        self._src = params_ros.source_text()
        self._values = params_ros.declare_specs(self, params.SPECS[NODE_NAME], self._src)
        params_ros.check_unknown(self, NODE_NAME)
        self._start_lifecycle(bool(self._values['autostart']))

    # -------------------------------------------------------------- lifecycle
    def _activating(self):
        """After a deactivation, restart cleanly at the first state (time has passed).

        The pending states and commands and the stamp reference belong to the time
        before; the learnt weights are kept (as after a long gap, ``max_interval_s``).
        """
        if self.steps or self._pairing.pending:
            self._pairing.clear()
            if self._in_state.stamps is not None:
                self._in_state.stamps.clear()
            self._restart = True

    def _lifecycle_t(self):
        p = getattr(self, '_pairing', None)
        return None if p is None else p.prev_t

    def _configure(self):
        values, src = self._values, self._src
        self.common = params_ros.build(params.common_params, values, src)
        self.observer_params = params_ros.build(params.observer_params, values, src)
        st = self.settings = params_ros.build(
            lambda v, s: params.node_settings(NODE_NAME, v, s), values, src)
        self.sync = st.sync
        if self.sync == 'auto':
            sim = self.get_parameter('use_sim_time').value
            self.sync = 'lockstep' if sim else 'real_time'
        qos_pub, qos = node_support.qos_profiles(st.qos_publisher_depth, st.qos_depth,
                                                 st.qos_reliability)
        self.observer = observer.NeuralObserver(self.observer_params, self.common)
        self.schedule = params_ros.build(
            lambda v, s: schedule.Schedule(self.common.schedule, s, self.common,
                                           self.observer_params, None), values, src)
        self._cursor = self.schedule.cursor(NODE_NAME)
        self._events = node_support.EventLog(self)
        self._own('pub', self._events._pub)
        self._events_seen = 0
        self._echo = False
        self._live_cb = params_ros.live_parameters(self, params.SPECS[NODE_NAME],
                                                   self._live_change, self._refused)

        self._pub_est = self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, topics.ESTIMATE.topic, qos_pub))
        self._pub_w = self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, topics.WEIGHTS.topic, qos_pub))
        self._diag = node_support.Diagnostics(self, hardware_id='neural_observer')
        self._own('pub', self._diag._pub)
        log = self.get_logger()
        self._throttle = messages.WarnThrottle(log)
        self._in_state = input_adapter.StreamInput(
            'state', topics.STATE, log, self._throttle, st.state_limit, st.max_stamp_gap,
            st.resync_after_s, st.max_stamp_skip)
        self._in_cmd = input_adapter.StreamInput(
            'command', topics.COMMAND, log, self._throttle, [st.command_limit])
        self._in_applied = input_adapter.StreamInput(
            'timing', (topics.PLANT_TIMING, topics.PLANT_TIMING_ONSET), log, self._throttle)
        self._pairing = inputs.CommandPairing(self.sync, _MAX_PENDING)
        self._interval = inputs.IntervalRule(st.max_interval_s)
        self._pub_watch = input_adapter.SecondPublisherCheck(
            self, [topics.STATE.topic, topics.COMMAND.topic])
        self._own('sub', self.create_subscription(
            Float64MultiArray, topics.STATE.topic, subscription_callback(self._on_state), qos))
        self._own('sub', self.create_subscription(
            Float64MultiArray, topics.COMMAND.topic, self._on_command, qos))
        self._own('sub', self.create_subscription(
            Float64MultiArray, topics.PLANT_TIMING.topic, self._on_applied, qos))

        self._est_limit = np.asarray(st.estimate_limit, dtype=float)
        self._failed = False          # the last step attempt raised (diverging)
        self._first = True            # no step attempted yet (joins_late applies)
        self._restart = False         # re-activated: restart at the first state
        self.steps = 0
        self.errors = 0
        self.reinits = 0
        self.divergence_resets = 0
        self._overflow_seen = 0
        self._exec = node_support.PeriodStats(float(self.common.dt))
        self._own('timer', self.create_timer(st.diagnostics_period_s,
                                             self._publish_diagnostics,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME)))
        log.info(f'{self.observer_params.law} law, eta={self.observer_params.eta}, '
                 f'rho={self.observer_params.rho}, sync {self.sync}')

    def _live_change(self, changes, source):
        """Parameter service: validate and queue for the next step (or refuse)."""
        if self._echo:
            return
        self.observer.change(changes, source)

    def _refused(self, changes, source, reason):
        """Log a refused live change (any check: descriptor, type, core rules)."""
        if getattr(self, '_events', None) is not None:
            self._events.publish({'kind': 'refused', 't': self._pairing.prev_t,
                                  'changes': changes, 'source': source, 'reason': reason})

    def _after_step(self):
        new = self.observer.events[self._events_seen:]
        self._events_seen = self._events.publish_new(self.observer.events,
                                                     self._events_seen)
        for ev in new:
            if not str(ev.get('source', '')).startswith("parameter 'schedule'"):
                continue
            from rclpy.parameter import Parameter
            self._echo = True
            try:
                self.set_parameters([Parameter(n, value=(
                    [float(x) for x in v] if isinstance(v, list) else v))
                    for n, v in ev['changes'].items()])
            finally:
                self._echo = False

    def _on_state(self, msg, info):
        if not self._active:
            return
        data, verdict = self._in_state.accept(msg, info)
        if data is None:
            return
        if self._restart:
            self._restart = False
            self.observer.reinitialize(data[1:3], keep_weights=not self._failed)
            self.reinits += 1
            self._throttle.warn('activate', f'observer restarted at t={float(data[0])!r} '
                                'after a re-activation')
        elif verdict == inputs.RESYNC:
            # A new clock: what was pending belongs to the old one.
            self._pairing.clear()
            self.observer.reinitialize(data[1:3])
            self.reinits += 1
        t = float(data[0])
        if not self._pairing.add_state(t, data[1:3]):
            self._throttle.warn('order', f'dropped state stamped {t!r}: not newer than '
                                f'{self._pairing.prev_t!r} '
                                f'[{self._pairing.out_of_order} so far]')
            return
        if self._pairing.overflow != self._overflow_seen:
            self._overflow_seen = self._pairing.overflow
            self._throttle.warn('pending', f'more than {_MAX_PENDING} states waiting for '
                                'commands; dropping the oldest (is the controller running?)')
        self._process()

    def _on_applied(self, msg):
        """/plant/timing: which command the plant held over each step (and from when)."""
        if not self._active:
            return
        data, _verdict = self._in_applied.accept(msg)
        if data is None:
            return
        onset = float(data[4]) if len(data) > 4 else 0.0
        if self._pairing.add_applied(float(data[0]), float(data[3]), onset):
            self._process()

    def _on_command(self, msg):
        if not self._active:
            return
        data, _verdict = self._in_cmd.accept(msg)
        if data is None:
            return
        if not self._pairing.add_command(float(data[0]), float(data[1])):
            return
        self._process()

    def _process(self):
        while True:
            ready = self._pairing.pop_ready()
            if ready is None:
                return
            t, x, v_prev = ready
            v_mean = self._pairing.v_mean
            if self._pairing.last_late:
                self._throttle.warn('late', f'command for t={self._pairing.prev_t!r} missing '
                                    'when the next state arrived; using the latest '
                                    f'[{self._pairing.late_commands} so far]')
            if self._first and self._interval.joins_late(t):
                # The loop ran without this observer (a respawn, a driver started
                # earlier): xhat0 is the estimate of t = 0, not of now.
                self.observer.reinitialize(x)
                self.get_logger().warning(
                    f'joined a running loop at t={t!r} (> max_interval_s '
                    f'{self._interval.max_interval} after t = 0): the estimate starts at '
                    'the measured state, W = 0')
            self._first = False
            if self._interval.needs_reset(self._pairing.prev_t, t):
                # A stalled stream: start again at the measurement, keep the learnt W
                # (unless the steps were failing: then W is what diverged).
                self.observer.reinitialize(x, keep_weights=not self._failed)
                self.reinits += 1
                self._throttle.warn('gap', f'observer restarted at t={t!r}: '
                                    f'{t - self._pairing.prev_t:.3f} s since the last step '
                                    f'> max_interval_s {self._interval.max_interval}')
                v_prev = v_mean = None
            due = self._cursor.due(t)
            if due:
                try:
                    loop.apply_due(due, {NODE_NAME: self.observer})
                except params.ParameterError as exc:
                    self.get_logger().error(f'schedule: {exc}')
            began = time.monotonic()
            try:
                est = self.observer.step(t, x, v_prev, v_mean)
            except ValueError as exc:   # NonFiniteError: do not publish
                self.errors += 1
                self._failed = True
                self._throttle.warn('step', f'observer step at t={t!r} failed, nothing '
                                    f'published: {exc}')
                continue
            self._failed = False
            self._exec.busy(time.monotonic() - began)
            self._pairing.commit(t, v_prev)
            data = est.to_message(t)
            over = np.abs(data[1:]) > self._est_limit
            if over.any():
                # Diverged (finite nonsense the controller would drop anyway): restart
                # cleanly at the measurement rather than publish it and stay there.
                i = int(np.flatnonzero(over)[0])
                self.observer.reinitialize(x)
                self.divergence_resets += 1
                self._throttle.warn('diverged', f'observer estimate at t={t!r}: '
                                    f'{topics.ESTIMATE.fields[i + 1]} = {data[i + 1]!r} '
                                    f'beyond estimate_limit {float(self._est_limit[i])!r}, not '
                                    'published; observer restarted '
                                    f'[{self.divergence_resets} so far]')
                continue
            self._pub_est.publish(messages.to_msg(topics.ESTIMATE, data))
            self._pub_w.publish(messages.to_msg(topics.WEIGHTS, est.weights_message(t)))
            self.steps += 1
            if len(self.observer.events) != self._events_seen:
                self._after_step()

    def _publish_diagnostics(self):
        self._pub_watch.poll()
        s = self._exec.summary()
        s.pop('overruns', None)
        p = self._pairing
        s.update(lifecycle=self.lifecycle_state, steps=self.steps,
                 states_dropped=self._in_state.dropped,
                 commands_dropped=self._in_cmd.dropped,
                 late_commands=p.late_commands, out_of_order=p.out_of_order,
                 step_errors=self.errors, pending=len(p.pending))
        s.update(self._in_state.counters())
        s.update(self._in_cmd.counters())
        s.update(self._in_applied.counters())
        s['commands_evicted'] = p.commands_evicted
        s.update(resyncs=self._in_state.resyncs, gap_resets=self._interval.resets,
                 late_joins=self._interval.joins,
                 reinitialisations=self.reinits, divergence_resets=self.divergence_resets)
        s.update(self._pub_watch.counters())
        bad = (self._in_state.dropped or self._in_cmd.dropped or self.errors
               or self.divergence_resets)
        if any(len(w.current) > 1 for w in self._pub_watch.watches.values()):
            level, text = node_support.WARN, 'second publisher on an input topic'
        elif bad:
            level, text = node_support.WARN, 'invalid input dropped'
        else:
            level, text = node_support.OK, 'ok'
        self._diag.publish(level, text, s)


def main(args=None):
    node_support.run_node(ObserverNode, args)


ObserverNode.node_name = NODE_NAME

if __name__ == '__main__':
    main()
