"""controller: SMC, DSMC or DSMC-LTRO of ndsmc_core as a ROS node (parameter ``mode``).

Subscribes ``/plant/state`` and ``/observer/estimate``; publishes
``/controller/command`` [t, v] (the plant input for the state stamped t),
``/controller/internals`` (its label says which fields, see
``topics.internals_layout``; it follows the law in force), ``/controller/events`` (the
change log, ``ndsmc_core.events``) and ``/diagnostics``.

A managed (lifecycle) node (docs/nodes.md, "Lifecycle"): parameters are validated in
configure (a bad one fails the transition with the core's message and nothing is
created), the publishers activate in activate, deactivate publishes the safe command
once and stops, cleanup/shutdown release everything. With ``autostart`` (default) the
node configures and activates itself at start. The lifecycle state is on /diagnostics
and every transition in the change log.

Live parameters (docs/nodes.md): every gain and law setting, ``mode`` included, may be
set through the parameter services while the loop runs. The core's
``SwitchingController`` validates a change like at start-up (a refusal is the
``SetParametersResult`` reason, and a ``refused`` event) and applies it at the next
step; a change of ``mode`` switches the law bumplessly. The ``schedule`` parameter's
controller entries are applied at the first state whose stamp reaches their time.

Synchronisation by stamp (design.md): the controller steps when the state and the
estimate with the same stamp are both in; in ``dsmc_ltro`` mode its own LTRO is the
observer and it steps on the state alone (a step that switches to or from another law
waits for the estimate of its stamp, which the new law starts from; the neural observer
runs in every mode, so both estimates are recorded). The core advances the controller
states over the actual interval between stamps.

Every input goes through the pipeline of ``ndsmc_core.inputs`` (docs/nodes.md, "Input
gates"): layout and finiteness, the magnitude gates ``state_limit`` and
``estimate_limit``, the stamp gate (``max_stamp_gap``, re-synchronisation after
``resync_after_s``), the state/estimate pairing, and the ``max_interval_s`` rule.
Watchdog (real time): when no pair was usable for ``input_timeout_s`` the node
publishes ``safe_command`` on a steady timer, stamped with the newest state stamp, and
freezes the controller; when inputs return it re-initialises bumplessly (the first
command equals the last one published). A second publisher on an input topic is
warned about and reported on /diagnostics.
"""

from __future__ import annotations

import time

from ndsmc import input_adapter, messages, node_support, params_ros
from ndsmc.executor import subscription_callback
from ndsmc_core import controllers, inputs, loop, observer, params, schedule, topics
import numpy as np
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'controller'
_MAX_PENDING = 100


class ControllerNode(node_support.ManagedNode):
    """The controller node, a managed (lifecycle) node (see the module docstring)."""

    #: What autostart waits for a publisher of (node_support.autostart).
    input_topics = (topics.STATE.topic, topics.ESTIMATE.topic)

    def __init__(self):
        super().__init__(NODE_NAME)
        self._src = params_ros.source_text()
        self._values = params_ros.declare_specs(self, params.SPECS[NODE_NAME], self._src)
        params_ros.check_unknown(self, NODE_NAME)
        self._start_lifecycle(bool(self._values['autostart']))

    # -------------------------------------------------------------- lifecycle
    def _activating(self):
        """After a deactivation the law restarts bumplessly from the last command published.

        That is the safe command.
        """
        if self.steps:
            self._reinit = True

    def _deactivating(self):
        """Publish the safe command once (stamped with the newest state)."""
        t = self._in_state.stamps.reference if self._in_state.stamps is not None else None
        if t is None:
            t = self._last_step_t
        if t is not None:
            v = float(self.settings.safe_command)
            self._pub_cmd.publish(messages.to_msg(topics.COMMAND, [t, v]))
            self._last_v = v
            self.safe_commands += 1

    def _lifecycle_t(self):
        return getattr(self, '_last_step_t', None)

    def _configure(self):
        values, src = self._values, self._src
        self.common = params_ros.build(params.common_params, values, src)
        self.controller_params = params_ros.build(params.controller_params, values, src)
        st = self.settings = params_ros.build(
            lambda v, s: params.node_settings(NODE_NAME, v, s), values, src)
        qos_pub, qos = node_support.qos_profiles(st.qos_publisher_depth, st.qos_depth,
                                                 st.qos_reliability)
        self.controller = controllers.SwitchingController(self.controller_params,
                                                          self.common)
        self.schedule = params_ros.build(
            lambda v, s: schedule.Schedule(self.common.schedule, s, self.common, None,
                                           self.controller_params), values, src)
        self._cursor = self.schedule.cursor(NODE_NAME)
        self._events = node_support.EventLog(self)
        self._own('pub', self._events._pub)
        self._events_seen = 0
        self._echo = False
        self._live_cb = params_ros.live_parameters(self, params.SPECS[NODE_NAME],
                                                   self._live_change, self._refused)

        self._pub_cmd = self.create_lifecycle_publisher(
            Float64MultiArray, topics.COMMAND.topic, qos_pub)
        self._pub_int = self.create_lifecycle_publisher(
            Float64MultiArray, topics.INTERNALS.topic, qos_pub)
        self._entities += [('lpub', self._pub_cmd), ('lpub', self._pub_int)]
        self._diag = node_support.Diagnostics(self, hardware_id='controller')
        self._entities.append(('pub', self._diag._pub))
        log = self.get_logger()
        self._throttle = messages.WarnThrottle(log)
        self._in_state = input_adapter.StreamInput(
            'state', topics.STATE, log, self._throttle, st.state_limit, st.max_stamp_gap,
            st.resync_after_s, st.max_stamp_skip)
        self._in_est = input_adapter.StreamInput(
            'estimate', topics.ESTIMATE, log, self._throttle, st.estimate_limit,
            st.max_stamp_gap, st.resync_after_s, st.max_stamp_skip)
        self._pairing = inputs.StatePairing(_MAX_PENDING)
        self._interval = inputs.IntervalRule(st.max_interval_s)
        sim = bool(self.get_parameter('use_sim_time').value)
        # Lockstep (sim time) waits by design; the plant's lockstep timeout guards it.
        self._watchdog = inputs.Watchdog(
            0.0 if sim else st.input_timeout_s,
            hold=inputs.WATCHDOG_HOLD_PERIODS * float(self.common.dt))
        self._pub_watch = input_adapter.SecondPublisherCheck(
            self, [topics.STATE.topic, topics.ESTIMATE.topic])
        self._entities.append(('sub', self.create_subscription(
            Float64MultiArray, topics.STATE.topic, subscription_callback(self._on_state),
            qos)))
        # The neural observer runs in every mode, so that a switch finds it ready.
        self._entities.append(('sub', self.create_subscription(
            Float64MultiArray, topics.ESTIMATE.topic,
            subscription_callback(self._on_estimate), qos)))

        self._last_step_t = None      # stamp of the last core step
        self._last_v = None           # last command published (bumpless re-init)
        self._reinit = False          # a re-synchronisation asks for a clean restart
        self.steps = 0
        self.errors = 0
        self.reinits = 0
        self.safe_commands = 0
        self._exec = node_support.PeriodStats(float(self.common.dt))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._entities.append(('timer', self.create_timer(
            st.diagnostics_period_s, self._publish_diagnostics, clock=steady)))
        if self._watchdog.timeout > 0:
            self._entities.append(('timer', self.create_timer(
                float(self.common.dt), self._on_watchdog, clock=steady)))
        log.info(f'mode {self.mode}'
                 + ('' if self.uses_observer else ' (LTRO, no neural observer)')
                 + (f', schedule {schedule.describe(self.schedule.for_node(NODE_NAME))}'
                    if self.schedule.for_node(NODE_NAME) else '')
                 + f', v_max {self.controller_params.v_max}, watchdog '
                 + (f'{self._watchdog.timeout} s -> v = {st.safe_command}'
                    if self._watchdog.timeout > 0 else 'off (sim time)' if sim else 'off'))

    @property
    def mode(self) -> str:
        """Return the law in force."""
        return self.controller.mode

    @property
    def uses_observer(self) -> bool:
        """Return True while the next step needs the neural observer's estimate."""
        return self.controller.needs_estimate()

    # ------------------------------------------------------------ live changes
    def _live_change(self, changes, source):
        """Parameter service: validate and queue for the next step (or refuse)."""
        if self._echo:      # our own set_parameters after a scheduled change
            return
        self.controller.change(changes, source)

    def _refused(self, changes, source, reason):
        """Log a refused live change (any check: descriptor, type, core rules)."""
        if self._events is not None:
            self._events.publish({'kind': 'refused', 't': self._last_step_t,
                                  'changes': changes, 'source': source, 'reason': reason})

    def _after_step(self):
        """Publish the applied changes; show scheduled ones as the parameters' values."""
        new = self.controller.events[self._events_seen:]
        self._events_seen = self._events.publish_new(self.controller.events,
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

    # ------------------------------------------------------------------ inputs
    def _resync(self, what: str):
        """Follow a re-synchronised stamp gate.

        Forget the pairing and the other stream's reference; the controller restarts
        cleanly at the next step.
        """
        self._pairing.clear()
        other = self._in_est if what == 'state' else self._in_state
        if other.stamps is not None:
            other.stamps.clear()
        self._reinit = True

    def _on_state(self, msg, info):
        if not self._active:
            return
        data, verdict = self._in_state.accept(msg, info)
        if data is None:
            return
        if verdict == inputs.RESYNC:
            self._resync('state')
        t = float(data[0])
        due = self._cursor.due(t)
        if due:
            try:
                loop.apply_due(due, {NODE_NAME: self.controller})
            except params.ParameterError as exc:   # validated at start-up; say so if not
                self.get_logger().error(f'schedule: {exc}')
        if not self.uses_observer:
            if not self._pairing.is_stale(t):
                self._step(t, data[1:3], None)
            return
        pair = self._pairing.add_state(t, data[1:3])
        self._report_unmatched(t)
        if pair is not None:
            self._step(*pair)

    def _on_estimate(self, msg, info):
        if not self._active:
            return
        # an estimate of a state already here is never a jump (StampGate.offer)
        data, verdict = self._in_est.accept(msg, info, ceiling=self._in_state.stamps.reference)
        if data is None:
            return
        if verdict == inputs.RESYNC:
            self._resync('estimate')
        t = float(data[0])
        if not self.uses_observer:
            # dsmc_ltro: its own LTRO is the observer; the newest estimate is kept for a
            # switch to a law that needs it, queued when the state of this stamp comes.
            self._pairing.remember_estimate(t, data)
            return
        pair = self._pairing.add_estimate(t, data)
        self._report_unmatched(t)
        if pair is not None:
            self._step(*pair)
        elif self._watchdog.tripped:
            # After its state got the safe command: the next state waits for its own.
            self._watchdog.late(t, time.monotonic())

    def _report_unmatched(self, t):
        if self._pairing.last_older:
            self._throttle.warn('unmatched', f'{self._pairing.last_older} state/estimate '
                                f'messages older than t={t!r} never found their pair')
            self._pairing.last_older = 0

    # ------------------------------------------------------------------ stepping
    def _step(self, t, x, est_data):
        began = time.monotonic()
        x = np.asarray(x, dtype=float)
        why = ('watchdog' if self._watchdog.tripped else 're-synchronisation' if self._reinit
               else 'gap' if self._interval.needs_reset(self._last_step_t, t) else None)
        if why is not None:
            # Bumpless: the integrated u starts where the last published command was.
            self.controller.reinitialize(self._last_v, x)
            self._reinit = False
            self.reinits += 1
            self._throttle.warn(f'reinit {why}', f'controller re-initialised at t={t!r} '
                                f'after a {why} [{self.reinits} so far]')
        est = None if est_data is None else observer.Estimate.from_message(est_data)
        try:
            out = self.controller.step(t, x, est)
        except ValueError as exc:   # NonFiniteError: publish nothing
            self.errors += 1
            self._throttle.warn('step', f'controller step at t={t!r} failed, no command '
                                f'published: {exc}')
            return
        self._pairing.consume(t)
        self._last_step_t = t
        self._watchdog.kick(time.monotonic())
        self._last_v = out.v
        self._pub_cmd.publish(messages.to_msg(topics.COMMAND, out.command_message(t)))
        self._pub_int.publish(messages.to_msg(topics.internals_layout(out.mode),
                                              out.internals_message(t)))
        self._exec.busy(time.monotonic() - began)
        self.steps += 1
        if len(self.controller.events) != self._events_seen:
            self._after_step()

    def _on_watchdog(self):
        """Steady timer: publish the safe command while the inputs are stale."""
        if not self._active:
            return
        was = self._watchdog.tripped
        if not self._watchdog.poll(time.monotonic()):
            return
        t = self._in_state.stamps.reference
        if t is None:
            return
        if not was:
            self.get_logger().warning(
                f'watchdog: no usable state/estimate for more than {self._watchdog.timeout} '
                f's (last step t={self._last_step_t!r}); publishing the safe command '
                f'v = {self.settings.safe_command}, controller frozen '
                f'[{self._watchdog.trips} trips]')
        # The state stamped t gets the safe command; its late estimate is not used.
        self._pairing.consume(t)
        v = float(self.settings.safe_command)
        self._last_v = v
        self._pub_cmd.publish(messages.to_msg(topics.COMMAND, [t, v]))
        self._watchdog.answered(t)
        self.safe_commands += 1

    def _publish_diagnostics(self):
        self._pub_watch.poll()
        s = self._exec.summary()
        s.update(lifecycle=self.lifecycle_state, mode=self.mode, steps=self.steps,
                 states_dropped=self._in_state.dropped,
                 estimates_dropped=self._in_est.dropped, unmatched=self._pairing.unmatched,
                 step_errors=self.errors)
        s.update(self._in_state.counters())
        s.update(self._in_est.counters())
        s.update(resyncs=self._in_state.resyncs + self._in_est.resyncs,
                 gap_resets=self._interval.resets, reinitialisations=self.reinits,
                 watchdog_trips=self._watchdog.trips, watchdog_active=self._watchdog.tripped,
                 safe_commands=self.safe_commands, watchdog_holds=self._watchdog.holds)
        s.update(self._pub_watch.counters())
        bad = (self._in_state.dropped or self._in_est.dropped or self.errors)
        if self._watchdog.tripped:
            level, text = node_support.WARN, 'watchdog: inputs stale, safe command'
        elif self._pub_watch.events and any(
                len(w.current) > 1 for w in self._pub_watch.watches.values()):
            level, text = node_support.WARN, 'second publisher on an input topic'
        elif bad:
            level, text = node_support.WARN, 'invalid input dropped'
        else:
            level, text = node_support.OK, 'ok'
        self._diag.publish(level, text, s)


def main(args=None):
    node_support.run_node(ControllerNode, args)


ControllerNode.node_name = NODE_NAME

if __name__ == '__main__':
    main()
