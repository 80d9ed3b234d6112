# ndsmc parameters (ROS 2 --params-file layout). Values are the defaults of
# ndsmc_core.params (the single source of truth): the paper's, except the
# observer design that config/variants/paper.yaml sets back; units and
# equations in the comments. Regenerate with
# `python -m ndsmc_core.configgen config`.
# plant_sim: Duffing-Holmes plant (Eq. 78/79), its start gate, schedulers and command
# gates (docs/nodes.md). QoS options (qos_depth, ...) are documented in docs/nodes.md.
plant_sim:
  ros__parameters:
    # Plant (docs/plants.md): 'improved' Duffing-Holmes with mismatched g1 = x1 sin x2
    # (Eq. 79), 'original' (Eq. 78, read as Eq. 79 without g1), 'pendulum',
    # 'van_der_pol', a name registered under the entry-point group ndsmc.plants, or
    # 'package.module:ClassName' of a plant on the Python path.
    # rule: a built-in plant (improved, original, pendulum, van_der_pol), a registered
    # name or package.module:ClassName of an ndsmc_core.plants.Plant whose g gives two
    # finite numbers
    model: improved
    # Initial state [x1, x2] (Section 7).
    # rule: two finite numbers
    x0: [-1.0, 3.0]
    # Include the plant's mismatched uncertainty g1 (Eq. 79: x1 sin x2).
    # rule: true or false
    mismatched: true
    # Include the plant's matched uncertainty g2 (Eq. 79: x1 - x1^3 - 0.5 x2 + 1.3 cos
    # t).
    # rule: true or false
    matched: true
    # Amplitude of the mismatched uncertainty, g1 -> a g1 (Eq. 79: 1; for robustness
    # studies).
    # rule: finite and >= 0
    mismatched_scale: 1.0
    # Amplitude of the matched uncertainty, g2 -> a g2 (Eq. 79: 1; for robustness
    # studies).
    # rule: finite and >= 0
    matched_scale: 1.0
    # Run length T [s] (Section 7: 10 s). 0 on the graph: plant_sim runs until stopped
    # (Ctrl-C, SIGTERM).
    # rule: finite and > 0, or 0 on the graph
    duration: 10.0
    # Graph stepping of plant_sim: 'real_time' (wall-clock timer at 1/dt) or
    # 'lockstep' (next step once the command of this one is in).
    # rule: one of real_time, lockstep
    timing: real_time
    # Nodes that must subscribe /plant/state before step 0 (each creates its
    # publishers first). An entry "" is ignored: [""] waits for nobody.
    # rule: a list of node names
    wait_for: [neural_observer, controller]
    # Name of a record-everything node (e.g. recorder): before step 0 it must
    # subscribe every topic that has a publisher. Empty: no recorder.
    # rule: a node name or empty
    wait_for_recorder: ''
    # Give up (exit 1) if the graph is not ready after this long [s].
    # rule: finite and >= 0
    wait_timeout_s: 60.0
    # The graph must stay unchanged this long before step 0 [s].
    # rule: finite and >= 0
    settle_s: 1.5
    # Real time: a held command older than this is stale [s] (default 5 periods of
    # dt).
    # rule: finite and > 0
    # command_timeout_s: 0.05  # unset: 5 periods of dt
    # Real time, stale command: hold the last one or apply zero.
    # rule: one of hold, zero
    stale_command: hold
    # Lockstep: topics whose message stamped t_k must have arrived before step k+1
    # (the command always; add /observer/estimate in dsmc_ltro mode, where the
    # controller does not wait for the observer, so that it keeps pace).
    # rule: ndsmc topics
    lockstep_sync: ['/controller/command']
    # Lockstep: abort (exit 1) when a command has not come for this long [s].
    # rule: finite and > 0
    lockstep_timeout_s: 10.0
    # Magnitude gate of /controller/command: a command with |v| beyond it is dropped
    # (paper runs: |v| <= 126; the controller saturates at v_max).
    # rule: finite and > 0
    command_limit: 10000.0
    # Period of /diagnostics [s].
    # rule: finite and > 0
    diagnostics_period_s: 1.0
    # History depth (keep last N) of the data topic subscriptions (1 s at 100 Hz: a
    # node descheduled for 0.1-0.3 s on a loaded machine works off the backlog instead
    # of losing the oldest states).
    # rule: an integer > 0
    qos_depth: 100
    # History depth (keep last N) of the data topic publishers: how many
    # unacknowledged messages a reliable writer keeps for a slow reader.
    # rule: an integer > 0
    qos_publisher_depth: 1000
    # Reliability of the data topics (best_effort for a driver that offers only that).
    # rule: one of reliable, best_effort
    qos_reliability: reliable
    # Managed node: configure and activate at start (true), or stay unconfigured for
    # an operator or a lifecycle manager (false; run_loop.sh --manual-lifecycle).
    # rule: true or false
    autostart: true
