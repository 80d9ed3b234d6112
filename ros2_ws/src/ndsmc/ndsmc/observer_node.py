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

Every decision above is taken by ``ndsmc_core.runners.ObserverRunner`` (ROS-free, tested
directly and on the simulated graph, docs/scenarios.md); this node unpacks each
message, hands it to the runner with its receive time and carries out what it returns.
"""

from __future__ import annotations

from ndsmc import node_support, params_ros, runner_node
from ndsmc_core import params, runners, schedule, topics

NODE_NAME = 'neural_observer'


class ObserverNode(runner_node.RunnerNode):
    """The neural observer node, a managed (lifecycle) node (see the module docstring).

    After a deactivation the runner restarts cleanly at the first state.
    """

    node_name = NODE_NAME
    #: What autostart waits for a publisher of (node_support.autostart).
    input_topics = (topics.STATE.topic, topics.COMMAND.topic)
    diagnostics_skip = ('overruns',)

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
        self.schedule = params_ros.build(
            lambda v, s: schedule.Schedule(self.common.schedule, s, self.common,
                                           self.observer_params, None), values, src)
        self._exec = node_support.PeriodStats(float(self.common.dt))
        r = self.runner = runners.ObserverRunner(self.observer_params, self.common, st,
                                                 self.sync, self.schedule,
                                                 on_busy=self._exec.busy)
        self.observer = r.observer
        self._wire(self.observer, st, (topics.ESTIMATE, topics.WEIGHTS),
                   ((topics.STATE, r.on_state), (topics.COMMAND, r.on_command),
                    (topics.PLANT_TIMING, r.on_timing)))
        self.get_logger().info(f'{self.observer_params.law} law, eta={self.observer_params.eta}, '
                               f'rho={self.observer_params.rho}, sync {self.sync}')


def main(args=None):
    node_support.run_node(ObserverNode, args)


if __name__ == '__main__':
    main()
