# ndsmc parameters (ROS 2 --params-file layout). Values are the paper defaults of
# ndsmc_core.params (the single source of truth); units and equations in the
# comments. Regenerate with `python -m ndsmc_core.configgen config`.
# plant_sim: Duffing-Holmes plant (Eq. 78/79). Node-level options (wait_for,
# command_timeout_s, stale_command, qos_depth, ...) are documented in
# plant_sim_node.py.
plant_sim:
  ros__parameters:
    # Plant: 'improved' Duffing-Holmes with mismatched g1 = x1 sin x2 (Eq. 79) or
    # 'original' (Eq. 78, read as Eq. 79 without g1).
    # rule: one of improved, original
    model: improved
    # Initial state [x1, x2] (Section 7).
    # rule: two finite numbers
    x0: [-1.0, 3.0]
    # Include the mismatched uncertainty g1 = x1 sin x2 (Eq. 79).
    # rule: true or false
    mismatched: true
    # Include the matched uncertainty g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos t (Eq. 79).
    # rule: true or false
    matched: true
    # Amplitude a1 of the mismatched uncertainty g1 = a1 x1 sin x2 (Eq. 79: 1; for
    # robustness studies).
    # rule: finite and >= 0
    mismatched_scale: 1.0
    # Amplitude a2 of the matched uncertainty g2 = a2 (x1 - x1^3 - 0.5 x2 + 1.3 cos t)
    # (Eq. 79: 1; for robustness studies).
    # rule: finite and >= 0
    matched_scale: 1.0
    # Run length T [s] (Section 7: 10 s).
    # rule: finite and > 0
    duration: 10.0
    # Graph stepping of plant_sim: 'real_time' (wall-clock timer at 1/dt) or
    # 'lockstep' (next step once the command of this one is in).
    # rule: one of real_time, lockstep
    timing: real_time
