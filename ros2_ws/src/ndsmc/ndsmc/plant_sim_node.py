"""plant_sim: the simulated plant of ndsmc_core (``model``, docs/plants.md) as a ROS node.

Publishes ``/plant/state`` [t, x1, x2], ``/plant/uncertainty`` [t, g1, g2] (the ground
truth for analysis), ``/plant/timing`` (one message per completed step, see
``topics.PLANT_TIMING``), ``/plant_sim/events`` (the change log, ``ndsmc_core.events``),
``/diagnostics`` and, in lockstep, ``/clock``. Subscribes ``/controller/command`` [t, v].

A managed (lifecycle) node (docs/nodes.md, "Lifecycle"; ``node_support.ManagedNode``):
parameters are validated in configure (a bad one fails the transition with the core's
message and nothing is created); activate starts the run (after the start gate below)
or resumes it; deactivate pauses it: no step, no state, no ``/clock``, the state and
time stay where they were (commands that arrive meanwhile are still taken, the newest
held), and activate resumes at the next step. cleanup releases everything (a configure
after it starts a new run); shutdown releases everything and ends the process (exit 0).
With ``autostart`` (default) the node configures and activates itself at start. The
lifecycle state is on /diagnostics and every transition in the change log.

Timing modes (parameter ``timing``):

``lockstep``
    Step k (t_k = k dt) is published, then the plant waits for the command stamped t_k,
    (and the messages stamped t_k of the other ``lockstep_sync`` topics) and integrates
    to t_{k+1} with it (RK4, v held) and publishes step k+1 at once. The
    plant owns time: it publishes ``/clock`` = t_k before each state, so every other node
    runs with ``use_sim_time:=true``. Deterministic and faster than real time: the run
    equals ``ndsmc-sim`` with the same parameters. If no command comes for
    ``lockstep_timeout_s`` of wall time the run is aborted (exit status 1).
``real_time``
    A 100 Hz wall-clock timer (period dt, steady clock). Each tick first integrates the
    previous step with the latest command received (held), then publishes the new state.
    A command that has not arrived by the next tick is a deadline miss: the plant holds
    the last command it got.

Command watchdog (real time): when the held command is older than
``command_timeout_s`` the command is stale. The plant keeps holding the last command
(``stale_command:=hold``, the default: a zero input is not a safe state of this plant,
it is chaotic unforced) or applies v = 0 (``stale_command:=zero``); either way each
stale step is counted, warned about (throttled) and reported on /diagnostics.

Start: before step 0 the plant waits until the graph is ready (every node named in
``wait_for`` subscribed to /plant/state and, if it is a managed node, active, every
discovered subscriber of the plant's topics matched, the ``wait_for_recorder`` node
subscribed to every published topic, the graph unchanged for ``settle_s``, and then
the recorder's ``~/is_ready`` service, if it has one, reporting every publisher
DDS-matched), so no message of the run is lost.
If that takes longer than ``wait_timeout_s`` the node exits with status 1.

Stop: after N = round(duration / dt) steps (the command of step N-1 closes the run) the
node exits 0; ``duration`` 0 runs until stopped.
"""

from __future__ import annotations

import os
import time
from typing import Dict

from lifecycle_msgs.srv import GetState
from ndsmc import input_adapter, messages, node_support, params_ros
from ndsmc_core import params, plant, plant_stepping, runevents, topics
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

NODE_NAME = 'plant_sim'
_IGNORED_TOPICS = ('/rosout', '/parameter_events')


class PlantSim(node_support.ManagedNode):
    """The plant simulator node, a managed (lifecycle) node (see the module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self._src = params_ros.source_text()
        self._values = params_ros.declare_specs(self, params.SPECS[NODE_NAME], self._src)
        # the plant's own parameters (plant.NAME), by the specs of its model
        own = params_ros.declare_specs(
            self, params.declared_model_specs(self._values['model']), self._src)
        self._values.update(own)
        self._values.origin.update(own.origin)
        params_ros.check_unknown(self, NODE_NAME)
        params_ros.refuse_runtime_changes(self)
        # The run's end (run_node spins until it is done): one per process, a cleanup
        # and configure starts a new run but the process still ends with the first.
        self.finished = Future()
        self.exit_code = 0
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub_state = self._pub_unc = self._pub_timing = self._pub_clock = None
        self._start_lifecycle(bool(self._values['autostart']))

    # -------------------------------------------------------------- lifecycle
    def _configure(self):
        src = self._src
        values = params.ParamValues(self._values, origin=self._values.origin)
        self.common = params_ros.build(params.common_params, values, src)
        # duration 0 means "until stopped" on the graph; the core's rule (> 0) is for a
        # finite run, so 0 is validated as the default and the run is left open.
        self.run_forever = values.get('duration') == 0
        if self.run_forever:
            values['duration'] = params.defaults(NODE_NAME)['duration']
        self.plant_params = params_ros.build(params.plant_params, values, src)
        self.timing = self.plant_params.timing
        self.duration = 0.0 if self.run_forever else float(self.plant_params.duration)
        st = self.settings = params_ros.build(
            lambda v, s: params.node_settings(NODE_NAME, v, s), values, src)
        self.wait_for = [n for n in st.wait_for if n]
        self.wait_recorder = st.wait_for_recorder
        if self.wait_recorder and self.wait_recorder not in self.wait_for:
            self.wait_for.append(self.wait_recorder)
        self.wait_timeout = st.wait_timeout_s
        self.settle = st.settle_s
        self.command_timeout = st.command_timeout_s
        self.stale_command = st.stale_command
        self.lockstep_sync = [tp for tp in st.lockstep_sync if tp]
        self.lockstep_timeout = st.lockstep_timeout_s
        self.diag_period = st.diagnostics_period_s
        qos_pub, qos = node_support.qos_profiles(st.qos_publisher_depth, st.qos_depth,
                                                 st.qos_reliability)

        self.dt = float(self.common.dt)
        self.n_steps = int(round(self.duration / self.dt)) if self.duration > 0 else None
        self.model = plant.PlantModel(self.plant_params)

        # Publishers only now: invalid parameters have failed the configure before.
        self._events = node_support.EventLog(self)
        self._own('pub', self._events._pub)
        self._pub_state = self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, topics.STATE.topic, qos_pub))
        self._pub_unc = self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, topics.UNCERTAINTY.topic, qos_pub))
        self._pub_timing = self._own('lpub', self.create_lifecycle_publisher(
            Float64MultiArray, topics.PLANT_TIMING.topic, qos_pub))
        self._pub_clock = (self._own('lpub', self.create_lifecycle_publisher(
            ClockMsg, '/clock', qos_pub)) if self.timing == 'lockstep' else None)
        self._diag = node_support.Diagnostics(self, hardware_id='plant_sim')
        # run_loop.sh shows the progress from this file (runevents.STATUS_ENV)
        self._status_file = os.environ.get(runevents.STATUS_ENV)
        self._own('pub', self._diag._pub)
        self._throttle = messages.WarnThrottle(self.get_logger())
        self._gate = messages.InputGate(topics.COMMAND, self.get_logger(), self._throttle,
                                        [st.command_limit])
        self._pub_watch = input_adapter.SecondPublisherCheck(self, [topics.COMMAND.topic])
        self._own('sub', self.create_subscription(
            Float64MultiArray, topics.COMMAND.topic, self._on_command, qos))
        self._sync_gates = {}
        if self.timing == 'lockstep':
            for tp in self.lockstep_sync:
                if tp == topics.COMMAND.topic:
                    continue
                layouts = [lay for lay in (*topics.LAYOUTS.values(), topics.INTERNALS_LTRO)
                           if lay.topic == tp]
                self._sync_gates[tp] = messages.InputGate(layouts, self.get_logger(),
                                                          self._throttle)
                self._own('sub', self.create_subscription(
                    Float64MultiArray, tp, lambda m, tp=tp: self._on_sync(tp, m), qos))
        # The stepping decisions (ndsmc_core.plant_stepping): lockstep, real time, start-up.
        self._lockstep = plant_stepping.LockstepScheduler(self._sync_gates)
        self._rt = plant_stepping.RealTimeCommands(self.command_timeout, self.stale_command)
        self._start_gate = plant_stepping.StartGate(self.wait_for, self.wait_recorder, self.settle)

        self.stats = node_support.PeriodStats(self.dt)
        self.k = -1                      # index of the last published state
        self.x = self.model.x0
        self._pub_wall: Dict[int, float] = {}
        self._last_command_wall = time.monotonic()
        self.deadline_misses = 0
        self._started = False
        self._run_began = time.monotonic()
        self._wait_began = time.monotonic()
        self._step_timer = None
        self._ready_timer = None
        self._ready_cli = (self._own('client', self.create_client(
            Trigger, f'/{self.wait_recorder}/is_ready')) if self.wait_recorder else None)
        self._ready_future = None
        self._ready_warned = False
        self._recorder_msg = ''
        self._managed = {}               # wait_for node -> [GetState client, future, label]
        self._own('timer', self.create_timer(self.diag_period, self._publish_diagnostics,
                                             clock=self._wall))
        self.get_logger().info(
            f'{self.timing}, dt={self.dt} s, '
            + (f'{self.n_steps} steps ({self.duration} s)' if self.n_steps else 'until stopped')
            + (f', waiting for {self.wait_for}' if self.wait_for else ''))

    def _activating(self):
        """Wait for the graph (the first time), or resume stepping where the run paused."""
        if self.finished.done():
            return
        if not self._started:
            self._wait_began = time.monotonic()
            self._ready_timer = self._own('timer', self.create_timer(
                0.05, self._check_ready, clock=self._wall))
            return
        self.get_logger().info(f'resuming the run at step {self.k + 1} '
                               f't={self._t(self.k + 1):.2f}')
        self._resume()

    def _deactivating(self):
        """Stop stepping: the plant holds its state and time until activated again.

        Commands that arrive meanwhile are still taken (the newest is held; in lockstep
        the one for the step the plant waits at), so the resumed step uses it.
        """
        for timer in (self._ready_timer, self._step_timer):
            if timer is not None:
                timer.cancel()
        self.stats.pause()
        if self._started and not self.finished.done():
            self.get_logger().info(f'paused at step {self.k} t={self._t(self.k):.2f}')

    def on_shutdown(self, state):
        """Release everything and end the process (exit 0): the plant owns the run."""
        done = super().on_shutdown(state)
        if not self.finished.done():
            self.get_logger().info('shut down: ending the run')
            self.finished.set_result(self.exit_code)
        return done

    def _released(self):
        self._pub_state = self._pub_unc = self._pub_timing = self._pub_clock = None
        self._step_timer = self._ready_timer = None
        self._started = False

    def _lifecycle_t(self):
        k = getattr(self, 'k', -1)
        return self._t(k) if k >= 0 else None

    # ---------------------------------------------------------------- start-up
    def _graph(self):
        names = {n for n, _ns in self.get_node_names_and_namespaces()}
        eps = set()
        for topic, _types in self.get_topic_names_and_types():
            if topic in _IGNORED_TOPICS:
                continue
            for info in self.get_publishers_info_by_topic(topic):
                eps.add((topic, 'pub', info.node_name))
            for info in self.get_subscriptions_info_by_topic(topic):
                eps.add((topic, 'sub', info.node_name))
        return names, frozenset(eps)

    def _lifecycle_states(self):
        """Ask the managed nodes of ``wait_for`` (those with a ``~/get_state``) their state.

        Returns node -> state label (``unknown`` until the first answer); a node without
        that service (a recorder, a hardware driver) is not in it.
        """
        services = {n for n, _types in self.get_service_names_and_types()}
        states = {}
        for name in self.wait_for:
            if f'/{name}/get_state' not in services:
                continue
            entry = self._managed.get(name)
            if entry is None:
                entry = self._managed[name] = [self._own('client', self.create_client(
                    GetState, f'/{name}/get_state')), None, 'unknown']
            cli, fut, _label = entry
            if fut is None and cli.service_is_ready():
                entry[1] = cli.call_async(GetState.Request())
            elif fut is not None and fut.done():
                res = fut.result()
                entry[1], entry[2] = None, (res.current_state.label if res is not None
                                            else 'unknown')
            states[name] = entry[2]
        return states

    def _check_ready(self):
        if self._started or not self._active:
            return
        now = time.monotonic()
        names, eps = self._graph()
        # A node is there once it subscribes /plant/state: the observer, the controller
        # and a recorder all do, and each creates its publishers before that. A managed
        # one must be active as well. Every subscriber the graph shows on one of our
        # topics must be matched with our writer.
        own = {p.topic_name: p.get_subscription_count()
               for p in (self._pub_state, self._pub_unc, self._pub_timing, self._pub_clock)
               if p is not None}
        ready, missing, unmatched = self._start_gate.evaluate(
            names, eps, own, now, self._lifecycle_states())
        self._graph_since = self._start_gate.since
        if ready:
            if self._recorder_ready(now):
                self._start()
                return
            missing = [f'{self.wait_recorder}: {self._recorder_msg}']
        if now - self._wait_began > self.wait_timeout:
            self.get_logger().error(
                f'graph not ready after {self.wait_timeout} s: missing {missing or "none"}, '
                f'subscribers not matched yet on {unmatched or "none"}')
            self._finish(node_support.EXIT_RUNTIME_ERROR)

    def _recorder_ready(self, now: float) -> bool:
        """Ask the recorder's ``~/is_ready`` whether it is DDS-matched with every publisher.

        The graph shows endpoints, not matches between two other nodes.

        A recorder without that service (``ros2 bag record``) is taken as ready once the
        graph is, after a warning.
        """
        if self._ready_cli is None:
            return True
        if not self._ready_cli.service_is_ready():
            if now - self._graph_since < self.settle + 3.0:
                self._recorder_msg = 'no ~/is_ready service yet'
                return False
            if not self._ready_warned:
                self._ready_warned = True
                self.get_logger().warning(
                    f'{self._ready_cli.srv_name} not available; starting on the graph alone')
            return True
        if self._ready_future is None:
            self._ready_future = self._ready_cli.call_async(Trigger.Request())
            self._recorder_msg = 'asked ~/is_ready'
            return False
        if not self._ready_future.done():
            return False
        res = self._ready_future.result()
        self._ready_future = None
        self._recorder_msg = res.message if res is not None else 'no answer'
        return bool(res is not None and res.success)

    def _start(self):
        self._started = True
        self._ready_timer.cancel()
        self.get_logger().info('graph ready, starting the run'
                               + (f' ({self.wait_recorder}: {self._recorder_msg})'
                                  if self._recorder_msg else ''))
        self._run_began = time.monotonic()
        self._resume()

    def _resume(self):
        """Step from where the run is (step 0 at the start): a timer, or lockstep."""
        self._last_command_wall = time.monotonic()
        if self.timing == 'lockstep':
            if self.k < 0:
                self._publish_step()
            self._step_timer = self._own('timer', self.create_timer(
                0.5, self._lockstep_watchdog, clock=self._wall))
            self._lockstep_advance()   # its command may have come while inactive
        else:
            self._step_timer = self._own('timer', self.create_timer(
                self.dt, self._tick, clock=self._wall))
            self._tick()

    # ---------------------------------------------------------------- stepping
    def _t(self, k: int) -> float:
        return k * self.dt

    def _publish_step(self):
        """Publish state k+1 (and its /clock and uncertainty)."""
        self.k += 1
        t = self._t(self.k)
        if self._pub_clock is not None:
            self._pub_clock.publish(ClockMsg(clock=Time(nanoseconds=round(t * 1e9)).to_msg()))
        state = messages.to_msg(topics.STATE, [t, self.x[0], self.x[1]])
        wall = node_support.wall_now()
        self._pub_state.publish(state)
        self._pub_wall[self.k] = wall
        self._rt.published(t)
        # The ground truth after the state: it is off the loop's critical path.
        g = self.model.uncertainty(t, self.x)
        self._pub_unc.publish(messages.to_msg(topics.UNCERTAINTY, [t, g[0], g[1]]))
        if self.timing == 'real_time':    # lockstep has no period to measure
            self.stats.tick(time.monotonic())

    def _publish_timing(self, k: int, arrival: float, stamp: float):
        self._pub_timing.publish(messages.to_msg(
            topics.PLANT_TIMING, [self._t(k), self._pub_wall.pop(k), arrival, stamp]))

    def _advance(self, v: float) -> bool:
        """Integrate from t_k to t_{k+1} with v held (the core's RK4).

        A non-finite state (the loop diverged) ends the run with exit status 1; nothing
        non-finite is published.
        """
        try:
            self.x = np.asarray(self.model.step(self._t(self.k), self.x, v, self.dt),
                                dtype=float)
        except ValueError as exc:   # NonFiniteError
            self.get_logger().error(f'the plant diverged, stopping the run: {exc}')
            self._finish(node_support.EXIT_RUNTIME_ERROR)
            return False
        return True

    def _last_step_done(self) -> bool:
        return self.n_steps is not None and self.k + 1 >= self.n_steps

    def _on_command(self, msg):
        data = self._gate.accept(msg)
        if data is None:
            return
        stamp, v = float(data[0]), float(data[1])
        arrival = node_support.wall_now()
        self._last_command_wall = time.monotonic()
        if self.finished.done():
            return
        if self.timing == 'lockstep':
            if not self._lockstep.command(stamp, v, arrival,
                                          self._t(self.k) if self._started else None):
                self._throttle.warn('unexpected', f'ignored a command stamped {stamp!r} '
                                    f'(waiting for t={self._t(self.k)!r})')
                return
            self._lockstep_advance()
            return
        # real time: keep the newest command stamped with a published state's stamp;
        # its arrival closes its step's timing.
        if not self._rt.command(stamp, v, arrival):
            if stamp not in (self._rt.held_stamp,):
                self._throttle.warn('unexpected', f'ignored a command stamped {stamp!r}: not '
                                    'the stamp of a recent state newer than the held one '
                                    f'({self._rt.held_stamp!r})')
            return
        if self._last_step_done() and self.k >= 0 and stamp == self._t(self.k):
            self._publish_timing(self.k, arrival, stamp)
            self._finish(0)

    def _on_sync(self, topic, msg):
        data = self._sync_gates[topic].accept(msg)
        if data is None:
            return
        self._lockstep.sync(topic, float(data[0]))
        self._last_command_wall = time.monotonic()
        self._lockstep_advance()

    def _lockstep_advance(self):
        """Advance step k once its command and every lockstep_sync topic are in."""
        if self.finished.done() or not self._active or not self._started:
            return
        ready = self._lockstep.ready(self._t(self.k))
        if ready is None:
            return
        stamp, v, arrival = ready
        k = self.k
        if self._last_step_done():
            self._publish_timing(k, arrival, stamp)
            self._finish(0)
            return
        if self._advance(v):
            self._publish_step()
        # Step k's bookkeeping after step k+1 is out: off the critical path.
        self._publish_timing(k, arrival, stamp)

    def _tick(self):
        """Real time: close step k with the held command, publish step k+1."""
        if self.finished.done() or not self._active:
            return
        began = time.monotonic()
        if self.k >= 0:
            t_prev = self._t(self.k)
            arrival = self._rt.take_arrival(t_prev)
            if arrival is None:
                self.deadline_misses += 1
                self._throttle.warn('miss', f'deadline miss: no command for t={t_prev:.2f} '
                                    f'by the next tick [{self.deadline_misses} so far]')
            held = self._rt.held_stamp   # NaN while no command is held: never published
            self._publish_timing(self.k, -1.0 if arrival is None else arrival,
                                 (held if held == held else -1.0) if arrival is None
                                 else t_prev)
            if self._last_step_done():
                self._finish(0)
                return
            v, stale = self._rt.for_step(t_prev)
            if stale:
                hold = self.stale_command == 'hold' and self._rt.held_v is not None
                self._throttle.warn('stale', f'stale command at t={t_prev:.2f} (held stamp '
                                    f'{self._rt.held_stamp:.2f}): '
                                    f'{"holding it" if hold else "applying v = 0"} '
                                    f'[{self._rt.stale_steps} stale steps]')
            if not self._advance(v):
                return
        self._publish_step()
        self.stats.busy(time.monotonic() - began)

    def _lockstep_watchdog(self):
        if self.finished.done() or not self._active:
            return
        idle = time.monotonic() - self._last_command_wall
        if idle > self.lockstep_timeout:
            self.get_logger().error(
                f'lockstep: no command for t={self._t(self.k)!r} after {idle:.1f} s; aborting')
            self._finish(node_support.EXIT_RUNTIME_ERROR)

    # ---------------------------------------------------------------- end
    def _finish(self, code: int):
        if self.finished.done():
            return
        self.exit_code = code
        if self._step_timer is not None:
            self._step_timer.cancel()
        if code == 0 and self.timing == 'lockstep':
            wall = time.monotonic() - self._run_began
            self.get_logger().info(
                f'run complete: {self.k + 1} steps in {wall:.2f} s wall '
                f'({(self.k + 1) * self.dt / wall:.2f} simulated s per wall s)')
        elif code == 0:
            self.get_logger().info(
                f'run complete: {self.k + 1} steps, {self.deadline_misses} deadline misses, '
                f'{self._rt.stale_steps} stale steps, {self.stats.overruns} overruns')
        self._publish_diagnostics()
        self.finished.set_result(code)

    def close(self):
        """Let reliable subscribers acknowledge the last messages before exiting."""
        from rclpy.duration import Duration
        if not self.context.ok():   # stopped by a signal: nothing left to flush
            return
        end = time.monotonic() + 2.0     # within run_node's exit grace
        for pub in (self._pub_state, self._pub_unc, self._pub_timing, self._pub_clock):
            left = end - time.monotonic()
            if pub is not None and left > 0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _publish_diagnostics(self):
        if self._diag is None:
            return
        if self._started and self._active and not self.finished.done():
            total = f'/{self.n_steps * self.dt:g}' if self.n_steps else ''
            self.get_logger().info(f'progress t={self._t(max(self.k, 0)):.2f}{total} s, '
                                   f'step {self.k + 1}')
            if self._status_file:
                runevents.write_status(self._status_file, self._t(max(self.k, 0)),
                                       self.n_steps * self.dt if self.n_steps else None,
                                       self.k + 1)
        s = self.stats.summary()
        self._pub_watch.poll()
        s.update(lifecycle=self.lifecycle_state, timing=self.timing,
                 deadline_misses=self.deadline_misses,
                 stale_command_steps=self._rt.stale_steps,
                 commands_dropped=self._gate.dropped,
                 commands_ignored=(self._lockstep.unexpected + self._rt.unexpected
                                   + self._rt.unknown_stamp),
                 command_unknown_stamp=self._rt.unknown_stamp, step=self.k)
        s.update({f'command_{r}': n for r, n in self._gate.counts.items()})
        s.update(self._pub_watch.counters())
        if not self._active and not self.finished.done():
            text = f'inactive (paused at step {self.k})' if self._started else 'inactive'
            level = node_support.OK
        elif not self._started:
            level, text = node_support.OK, 'waiting for the graph'
        elif self.timing == 'real_time' and (self.deadline_misses or self._rt.stale_steps
                                             or s.get('overruns')):
            level, text = node_support.WARN, 'deadline misses or overruns'
        elif self._gate.dropped:
            level, text = node_support.WARN, 'invalid commands dropped'
        else:
            level, text = node_support.OK, 'running' if not self.finished.done() else 'done'
        self._diag.publish(level, text, s)


def main(args=None):
    node_support.run_node(PlantSim, args)


PlantSim.node_name = NODE_NAME

if __name__ == '__main__':
    main()
