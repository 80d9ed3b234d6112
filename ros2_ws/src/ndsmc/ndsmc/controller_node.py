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

Every decision above is taken by ``ndsmc_core.runners.ControllerRunner`` (ROS-free, tested
directly and on the simulated graph, docs/scenarios.md); this node unpacks each
message, hands it to the runner with its receive time and carries out what it returns.
"""

from __future__ import annotations

import time

from ndsmc import node_support, params_ros, runner_node
from ndsmc_core import params, runners, schedule, topics
from rclpy.clock import Clock, ClockType

NODE_NAME = 'controller'


class ControllerNode(runner_node.RunnerNode):
    """The controller node, a managed (lifecycle) node (see the module docstring).

    Deactivation publishes the safe command once (stamped with the newest state); after
    it the law restarts bumplessly from the last command.
    """

    node_name = NODE_NAME
    #: What autostart waits for a publisher of (node_support.autostart).
    input_topics = (topics.STATE.topic, topics.ESTIMATE.topic)

    def _configure(self):
        values, src = self._values, self._src
        self.common = params_ros.build(params.common_params, values, src)
        self.controller_params = params_ros.build(params.controller_params, values, src)
        st = self.settings = params_ros.build(
            lambda v, s: params.node_settings(NODE_NAME, v, s), values, src)
        self.schedule = params_ros.build(
            lambda v, s: schedule.Schedule(self.common.schedule, s, self.common, None,
                                           self.controller_params), values, src)
        sim = bool(self.get_parameter('use_sim_time').value)
        self._exec = node_support.PeriodStats(float(self.common.dt))
        # Lockstep (sim time) waits by design; the plant's lockstep timeout guards it.
        r = self.runner = runners.ControllerRunner(
            self.controller_params, self.common, st, self.schedule, watchdog=not sim,
            on_busy=self._exec.busy)
        self.controller = r.controller
        # The neural observer runs in every mode, so that a switch finds it ready.
        self._wire(self.controller, st, (topics.COMMAND, topics.INTERNALS),
                   ((topics.STATE, r.on_state), (topics.ESTIMATE, r.on_estimate)))
        if r.watchdog.timeout > 0:
            self._own('timer', self.create_timer(float(self.common.dt), self._on_watchdog,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME)))
        self.get_logger().info(
            f'mode {self.mode}'
            + ('' if r.uses_observer else ' (LTRO, no neural observer)')
            + (f', schedule {schedule.describe(self.schedule.for_node(NODE_NAME))}'
               if self.schedule.for_node(NODE_NAME) else '')
            + f', v_max {self.controller_params.v_max}, watchdog '
            + (f'{r.watchdog.timeout} s -> v = {st.safe_command}'
               if r.watchdog.timeout > 0 else 'off (sim time)' if sim else 'off'))

    @property
    def mode(self) -> str:
        """Return the law in force."""
        return self.controller.mode

    def _on_watchdog(self):
        """Steady timer: the runner publishes the safe command while the inputs are stale."""
        self._io.carry_out(self.runner.on_tick(time.monotonic()))


def main(args=None):
    node_support.run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
