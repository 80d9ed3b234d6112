"""Graph-level settings of the loop nodes, as specs like the math parameters.

What a node needs beyond the math: the input gates of ndsmc_core.inputs, the controller
watchdog, the plant's start gate and schedulers, QoS, diagnostics. Declared by the nodes
from ``SPECS`` like the rest, validated by the same ParamSpec rules (so a pre-flight
check of a node's values covers them) and returned by ``node_settings()`` as a
``NodeSettings`` (no dataclass). Defaults: the limits are far above what any paper run
reaches (ndsmc-sim, the three modes, both models, 10 s: |x1| <= 1.13, |x2| <= 7.7,
|xhat| <= 6.8, |ghat| <= 4.9, |ghat'| <= 140, |ghat''| <= 14,500, |v| <= 126).
"""

from __future__ import annotations

from typing import Dict, Tuple

from .engine import ParamSpec
from .. import topics as _topics

_LIMIT_RULE = '{n} finite numbers > 0 (|field| above its limit drops the message)'
_WHY_GRAPH = ('a graph-level setting of the node (input gates, watchdog, start-up, '
              'diagnostics): fixed when the node is configured; reconfigure the node '
              '(deactivate, cleanup, configure) to change it')
_GATE_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('max_stamp_gap', 'float', 0.05,
              'Stamp gate: a stamp may advance by at most this plus the steady time elapsed '
              'since the last accepted message [s] (default 5 periods of dt); a bigger '
              'forward jump (e.g. a stamp of 1e12) is dropped and never becomes the '
              'reference.',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH, periods=5),
    ParamSpec('max_stamp_skip', 'float', 1.0,
              'Lost messages look like a forward jump: a jump of at most this [s] is taken '
              'once 3 consistent messages continue it and nothing else was accepted '
              'meanwhile (the 2 dropped before count as skip, not jump). A stray stream '
              'beside a live one never qualifies. 0: never.',
              'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('resync_after_s', 'float', 0.5,
              'Re-synchronisation: when nothing was accepted for this long and the rejected '
              'stamps form one consistent stream (a driver restarted its clock, a bag '
              'loops), take it as the new reference and reset the integrators [s]; a '
              'persistent change is followed within this plus one period. 0: never.',
              'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('max_interval_s', 'float', 0.05,
              'Never integrate over an interval longer than this [s] (default 5 periods of '
              'dt): a longer '
              'gap between two steps (a stalled driver, states lost) restarts the '
              'integrators cleanly at the measurement, keeping the learnt W, instead of '
              'one long Euler step (scripts/recovery_study.py, stalls in the first 2 s of '
              'a paper dsmc run: one step over 0.5 s lost the loop in 6 of 17 runs, the '
              "restart in none; without the ghat'' bound one over 0.2 s lost it in 8). The "
              "observer's first state counts from t = 0: a first stamp later than this "
              'joins a running loop (a respawn, a driver started earlier), and the '
              'estimate starts at the measured state, not at xhat0.',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH, periods=5),
    ParamSpec('state_limit', 'float_array', [1000.0, 1000.0],
              'Magnitude gate of /plant/state [x1, x2]: a state beyond it is dropped '
              '(paper runs: |x1| <= 1.13, |x2| <= 7.7).',
              _LIMIT_RULE.format(n='two'), length=2, positive=True,
              read_only=True, reason=_WHY_GRAPH),
)
_DIAG_SPEC = ParamSpec('diagnostics_period_s', 'float', 1.0,
                       'Period of /diagnostics [s].', 'finite and > 0', positive=True,
                       read_only=True, reason=_WHY_GRAPH)
_COMMAND_LIMIT = ParamSpec(
    'command_limit', 'float', 10000.0,
    'Magnitude gate of /controller/command: a command with |v| beyond it is dropped '
    '(paper runs: |v| <= 126; the controller saturates at v_max).',
    'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH)

_ESTIMATE_LIMIT = ParamSpec(
    'estimate_limit', 'float_array', [1000.0, 1000.0, 1e4, 1e4, 1e8, 1e8, 1e12, 1e12],
    'Magnitude limit of /observer/estimate [x1hat, x2hat, g1hat, g2hat, g1hat_dot, '
    'g2hat_dot, g1hat_ddot, g2hat_ddot] (paper runs: 6.8, 6.8, 4.9, 4.9, 140, 140, '
    "14,500, 14,500; a jittered driver's short intervals make the derivatives, one-step "
    'differences, reach 1e7 in a normal run). controller: an estimate beyond it is '
    'dropped; neural_observer: an own estimate beyond it is not published and the '
    'observer restarts (diverged).',
    _LIMIT_RULE.format(n='eight'), length=8, positive=True, read_only=True, reason=_WHY_GRAPH)

_QOS_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('qos_depth', 'int', 100,
              'History depth (keep last N) of the data topic subscriptions (1 s at 100 Hz: '
              'a node descheduled for 0.1-0.3 s on a loaded machine works off the backlog '
              'instead of losing the oldest states).',
              'an integer > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('qos_publisher_depth', 'int', 1000,
              'History depth (keep last N) of the data topic publishers: how many '
              'unacknowledged messages a reliable writer keeps for a slow reader.',
              'an integer > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('qos_reliability', 'str', 'reliable',
              'Reliability of the data topics (best_effort for a driver that offers only '
              'that).', 'one of reliable, best_effort', choices=('reliable', 'best_effort'),
              read_only=True, reason=_WHY_GRAPH),
)

_OWN: Dict[str, Tuple[ParamSpec, ...]] = {
    'plant_sim': (
        ParamSpec('wait_for', 'str_array', ['neural_observer', 'controller'],
                  'Nodes that must subscribe /plant/state before step 0 (each creates its '
                  'publishers first). An entry "" is ignored: [""] waits for nobody.',
                  'a list of node names', read_only=True, reason=_WHY_GRAPH),
        ParamSpec('wait_for_recorder', 'str', '',
                  'Name of a record-everything node (e.g. recorder): before step 0 it must '
                  'subscribe every topic that has a publisher. Empty: no recorder.',
                  'a node name or empty', read_only=True, reason=_WHY_GRAPH),
        ParamSpec('wait_timeout_s', 'float', 60.0,
                  'Give up (exit 1) if the graph is not ready after this long [s].',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('settle_s', 'float', 1.5,
                  'The graph must stay unchanged this long before step 0 [s].',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('command_timeout_s', 'float', 0.05,
                  'Real time: a held command older than this is stale [s] (default 5 '
                  'periods of dt).',
                  'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH,
                  periods=5),
        ParamSpec('stale_command', 'str', 'hold',
                  'Real time, stale command: hold the last one or apply zero.',
                  'one of hold, zero', choices=('hold', 'zero'),
                  read_only=True, reason=_WHY_GRAPH),
        ParamSpec('lockstep_sync', 'str_array', [_topics.COMMAND.topic],
                  'Lockstep: topics whose message stamped t_k must have arrived before step '
                  'k+1 (the command always; add /observer/estimate in dsmc_ltro mode, where '
                  'the controller does not wait for the observer, so that it keeps pace).',
                  'ndsmc topics', choices=tuple(sorted(_topics.LAYOUTS)),
                  read_only=True, reason=_WHY_GRAPH),
        ParamSpec('lockstep_timeout_s', 'float', 10.0,
                  'Lockstep: abort (exit 1) when a command has not come for this long [s].',
                  'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
        _COMMAND_LIMIT,
        _DIAG_SPEC,
    ) + _QOS_SPECS,
    'neural_observer': (
        ParamSpec('sync', 'str', 'auto',
                  "lockstep: always wait for the previous step's command; real_time: or "
                  'step with the latest command when the next state arrives first; auto: '
                  'lockstep when use_sim_time is true (the lockstep plant is the sim-time '
                  'source).', 'one of auto, real_time, lockstep',
                  choices=('auto', 'real_time', 'lockstep'), read_only=True, reason=_WHY_GRAPH),
        ParamSpec('no_echo_latency_s', 'float', 0.02,
                  'Real time, a driver that does not echo what it applied on /plant/timing: '
                  'the observer takes each command to hold from this long after the stamp '
                  'of the state it answers, and integrates each interval with that '
                  'piecewise input [s] (default 2 periods of dt; docs/method.md, "Without '
                  'the echo"). 0: the command from its stamp on, as in the discrete '
                  'model of the paper. Unused while the plant echoes (plant_sim always '
                  'does; one echo used in the last second) and in lockstep.',
                  'finite, >= 0 and < 1 s', nonnegative=True, maximum=0.999,
                  read_only=True, reason=_WHY_GRAPH, periods=2, paper=0.0),
    ) + _GATE_SPECS + (_ESTIMATE_LIMIT, _COMMAND_LIMIT, _DIAG_SPEC) + _QOS_SPECS,
    'controller': _GATE_SPECS + (
        _ESTIMATE_LIMIT,
        ParamSpec('input_timeout_s', 'float', 0.5,
                  'Watchdog (real time only): when no state/estimate pair was usable for '
                  'this long, publish safe_command on a steady timer and freeze the '
                  'controller states; on return re-initialise bumplessly [s] (0.5 s like '
                  "ros2_controllers' cmd_vel_timeout; a loaded machine stalls a process for "
                  '0.1-0.3 s now and then). 0: off.',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('safe_command', 'float', 0.0,
                  'The command v the watchdog publishes while inputs are stale.',
                  'a finite number', read_only=True, reason=_WHY_GRAPH),
        _DIAG_SPEC,
    ) + _QOS_SPECS,
}
#: Managed-node setting of the loop nodes (lifecycle nodes; docs/nodes.md "Lifecycle").
AUTOSTART = ParamSpec(
    'autostart', 'bool', True,
    'Managed node: configure and activate at start (true), or stay unconfigured for an '
    'operator or a lifecycle manager (false; run_loop.sh --manual-lifecycle).',
    'true or false', read_only=True, reason='it acts at start-up')
#: Graph-level specs per loop node, autostart last.
LOOP_GRAPH_SPECS: Dict[str, Tuple[ParamSpec, ...]] = {
    node: specs + (AUTOSTART,) for node, specs in _OWN.items()}
