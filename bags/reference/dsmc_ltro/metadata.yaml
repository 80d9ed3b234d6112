rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 9990000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 8062
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 1000
  - topic_metadata:
      name: /controller/command
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /controller/internals
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 25
  - topic_metadata:
      name: /observer/estimate
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /observer/weights
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /parameter_events
      type: rcl_interfaces/msg/ParameterEvent
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204
    message_count: 0
  - topic_metadata:
      name: /plant/state
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /plant/timing
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /plant/uncertainty
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 1000
  - topic_metadata:
      name: /rosout
      type: rcl_interfaces/msg/Log
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 10
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 10
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 10
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 10
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_e28ce254ca8abc06abf92773b74602cdbf116ed34fbaf294fb9f81da9f318eac
    message_count: 37
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - dsmc_ltro_0.mcap
  - dsmc_ltro_1.mcap
  - dsmc_ltro_2.mcap
  files:
  - path: dsmc_ltro_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 1600000000
    message_count: 1313
  - path: dsmc_ltro_1.mcap
    starting_time:
      nanoseconds_since_epoch: 1600000000
    duration:
      nanoseconds: 8390000000
    message_count: 6733
  - path: dsmc_ltro_2.mcap
    starting_time:
      nanoseconds_since_epoch: 9990000000
    duration:
      nanoseconds: 0
    message_count: 16
  custom_data:
    mode: dsmc_ltro
    timing: lockstep
    duration: '10.000000'
    sim: 'true'
    domain_id: '4'
    params:/work/wt/sweep/config/common.yaml: "# ndsmc parameters (ROS 2 --params-file\
      \ layout). Values are the paper defaults of\n# ndsmc_core.params (the single\
      \ source of truth); units and equations in the\n# comments. Regenerate with\
      \ `python -m ndsmc_core.configgen config`.\n# Shared by every node (dt, state\
      \ feedback v = -a1 x1 - a2 x2 + u).\n/**:\n  ros__parameters:\n    # Sampling\
      \ and integration step [s]; the paper runs at 100 Hz (Section 7).\n    # rule:\
      \ finite and > 0\n    dt: 0.01\n    # State feedback gain a1 of v = -a1 x1 -\
      \ a2 x2 + u [1/s^2] (Eq. 4, Section 7).\n    # rule: finite and > 0 (A = [[0,\
      \ 1], [-a1, -a2]] is Hurwitz iff a1 > 0 and a2 > 0;\n    # Eq. 4)\n    a1: 5.0\n\
      \    # State feedback gain a2 of v = -a1 x1 - a2 x2 + u [1/s] (Eq. 4, Section\
      \ 7).\n    # rule: finite and > 0 (A = [[0, 1], [-a1, -a2]] is Hurwitz iff a1\
      \ > 0 and a2 > 0;\n    # Eq. 4)\n    a2: 2.0\n"
    params:/work/wt/sweep/config/plant_sim.yaml: "# ndsmc parameters (ROS 2 --params-file\
      \ layout). Values are the paper defaults of\n# ndsmc_core.params (the single\
      \ source of truth); units and equations in the\n# comments. Regenerate with\
      \ `python -m ndsmc_core.configgen config`.\n# plant_sim: Duffing-Holmes plant\
      \ (Eq. 78/79). Node-level options (wait_for,\n# command_timeout_s, stale_command,\
      \ qos_depth, ...) are documented in\n# plant_sim_node.py.\nplant_sim:\n  ros__parameters:\n\
      \    # Plant: 'improved' Duffing-Holmes with mismatched g1 = x1 sin x2 (Eq.\
      \ 79) or\n    # 'original' (Eq. 78, read as Eq. 79 without g1).\n    # rule:\
      \ one of improved, original\n    model: improved\n    # Initial state [x1, x2]\
      \ (Section 7).\n    # rule: two finite numbers\n    x0: [-1.0, 3.0]\n    # Include\
      \ the mismatched uncertainty g1 = x1 sin x2 (Eq. 79).\n    # rule: true or false\n\
      \    mismatched: true\n    # Include the matched uncertainty g2 = x1 - x1^3\
      \ - 0.5 x2 + 1.3 cos t (Eq. 79).\n    # rule: true or false\n    matched: true\n\
      \    # Run length T [s] (Section 7: 10 s).\n    # rule: finite and > 0\n   \
      \ duration: 10.0\n    # Graph stepping of plant_sim: 'real_time' (wall-clock\
      \ timer at 1/dt) or\n    # 'lockstep' (next step once the command of this one\
      \ is in).\n    # rule: one of real_time, lockstep\n    timing: real_time\n"
    params:/work/wt/sweep/config/neural_observer.yaml: "# ndsmc parameters (ROS 2\
      \ --params-file layout). Values are the paper defaults of\n# ndsmc_core.params\
      \ (the single source of truth); units and equations in the\n# comments. Regenerate\
      \ with `python -m ndsmc_core.configgen config`.\n# neural_observer: the neural\
      \ observer (Eq. 8-17).\nneural_observer:\n  ros__parameters:\n    # Weight update\
      \ law: 'lyapunov' W' = eta P xtil sigma^T - rho |xtil| W, or 'paper'\n    #\
      \ W' = -eta A^-T xtil sigma^T - rho |xtil| W (Eq. 17, sign resolved).\n    #\
      \ rule: one of lyapunov, paper\n    law: lyapunov\n    # Learning rate eta of\
      \ the update law (Eq. 17; not given in the paper).\n    # Chosen by measurement\
      \ with start = measured (ndsmc-sweep over the 11 x 11\n    # initial states\
      \ x0 in [-2.5, 2.5]^2, both plant models, 10 s,\n    # docs/robustness.md):\
      \ eta = 15, rho = 10 converges from every x0 in smc and dsmc\n    # with dsmc\
      \ y_tail median 0.00054 / worst 0.00098, tighter than dsmc_ltro\n    # (0.00124);\
      \ eta = 10 converges but is looser (worst 0.0039), eta >= 25 diverges\n    #\
      \ from a few x0. The paper configuration (start = fixed, xhat(0) = 0) needs\
      \ eta =\n    # 2, rho = 3 (eta 1.5-2.5 with rho 2-5 meets the thresholds on\
      \ the paper x0; eta\n    # >= 5 diverges): config/variants/paper_observer.yaml.\n\
      \    # rule: finite and > 0\n    eta: 15.0\n    # Leakage (e-modification) gain\
      \ rho of the update law (Eq. 17; not given in the\n    # paper).\n    # Chosen\
      \ with eta (see there): with start = measured rho = 5 or 20 lets a few x0\n\
      \    # diverge at eta = 20, rho = 10 none; rho = 0 drifts.\n    # rule: finite\
      \ and >= 0\n    rho: 10.0\n    # Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq.\
      \ 80); P enters the lyapunov law.\n    # rule: two finite numbers > 0 (Q positive\
      \ definite)\n    Q: [20.0, 30.0]\n    # Initial state estimate xhat(0) (W(0)\
      \ = 0).\n    # rule: two finite numbers\n    xhat0: [0.0, 0.0]\n    # Start-up\
      \ of the estimate: 'fixed' xhat(0) = xhat0 (the paper) or 'measured'\n    #\
      \ xhat(0) = the first measured x, so the weight law starts without the initial\n\
      \    # error x(0) - xhat0.\n    # measured removes the start-up transient: with\
      \ xhat(0) = 0 the error x(0) - xhat0\n    # (up to 3.5 on the square) drives\
      \ W far from any useful value in the first steps,\n    # which is what makes\
      \ the neural dsmc diverge from a third of the square\n    # (docs/method.md).\n\
      \    # rule: one of fixed, measured\n    start: measured\n    # Output injection\
      \ l of xhat' = A xhat + B u + W sigma + l (x - xhat); 0 = off\n    # (the paper).\
      \ With it the lyapunov law uses P of A - l I.\n    # rule: finite and >= 0\n\
      \    injection: 0.0\n    # Projection of W onto the ball ||W||_F <= w_max after\
      \ each update; 0 = off (the\n    # paper).\n    # rule: finite and >= 0\n  \
      \  w_max: 0.0\n    # Bound |ghat_i'| <= ghat_dot_max on the derivatives given\
      \ to the controller; 0 =\n    # off (the paper).\n    # rule: finite and >=\
      \ 0\n    ghat_dot_max: 0.0\n    # Bound |ghat_i''| <= ghat_ddot_max (DSMC divides\
      \ it by k3, Eq. 49); 0 = off (the\n    # paper).\n    # rule: finite and >=\
      \ 0\n    ghat_ddot_max: 0.0\n"
    params:/work/wt/sweep/config/controller.yaml: "# ndsmc parameters (ROS 2 --params-file\
      \ layout). Values are the paper defaults of\n# ndsmc_core.params (the single\
      \ source of truth); units and equations in the\n# comments. Regenerate with\
      \ `python -m ndsmc_core.configgen config`.\n# controller: SMC (Eq. 31-39), DSMC\
      \ (Eq. 45-55), DSMC with LTRO (Eq. 61-77).\ncontroller:\n  ros__parameters:\n\
      \    # Control law: 'smc' (Eq. 31-39), 'dsmc' (Eq. 45-55) or 'dsmc_ltro' (Eq.\
      \ 61-77,\n    # the controller's own LTR observer).\n    # rule: one of smc,\
      \ dsmc, dsmc_ltro\n    mode: dsmc\n    # Reaching law gain h1 of s' = -h1 s\
      \ - h2 sign(s) (Eq. 33, 39, 49, 55).\n    # rule: finite and > 0\n    h1: 2.0\n\
      \    # Reaching law gain h2 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).\n\
      \    # rule: finite and > 0\n    h2: 0.5\n    # Discontinuity in the reaching\
      \ laws: 'sign' (the paper), 'sat' = sat(s /\n    # boundary_layer) or 'tanh'\
      \ = tanh(s / boundary_layer).\n    # rule: one of sign, sat, tanh\n    switching:\
      \ sign\n    # Boundary layer width of sat and tanh switching [unit of s]; unused\
      \ by sign.\n    # rule: finite and > 0\n    boundary_layer: 0.05\n    # Saturation\
      \ of the plant input |v| <= v_max; 0 switches it off (the paper).\n    # rule:\
      \ finite and >= 0\n    v_max: 0.0\n    smc:\n      # SMC surface s1 = k1 xhat1\
      \ + k2 (x_d2 + ghat1): [k1, k2] (Eq. 31).\n      # rule: two finite numbers\
      \ > 0 (k2 s + k1 is Hurwitz)\n      k: [1.0, 0.1]\n      # SMC surface s2 =\
      \ lam1 (xhat2 - x_d2): [lam1] (Eq. 35).\n      # rule: one finite number > 0\n\
      \      lam: [1.0]\n    dsmc:\n      # DSMC surface s1 = k1 xhat1 + k2 xhat1'\
      \ + k3 xhat1'': [k1, k2, k3] (Eq. 45;\n      # also used by dsmc_ltro, Eq. 70).\n\
      \      # rule: three finite numbers > 0 (k3 s^2 + k2 s + k1 is Hurwitz)\n  \
      \    k: [10.0, 1.0, 0.1]\n      # DSMC surface s2 = lam1 e + lam2 e', e = xhat2\
      \ - x_d2: [lam1, lam2] (Eq. 51;\n      # also used by dsmc_ltro, Eq. 73).\n\
      \      # rule: two finite numbers > 0 (lam2 s + lam1 is Hurwitz)\n      lam:\
      \ [10.0, 1.0]\n    ltro:\n      # LTRO Riccati weight phi (Eq. 66, Section 7).\n\
      \      # rule: finite and > 0\n      phi: 10000.0\n      # LTRO Riccati weight\
      \ mu; L = P G^T / mu (Eq. 66-67, Section 7).\n      # rule: finite and > 0\n\
      \      mu: 1.0\n"
    params_files: '["/work/wt/sweep/config/common.yaml", "/work/wt/sweep/config/plant_sim.yaml",
      "/work/wt/sweep/config/neural_observer.yaml", "/work/wt/sweep/config/controller.yaml"]'
    ndsmc_version: 0.1.0
    git_sha: 41e657a948d61574bd13885c9ff98c5af13824ff+dirty
    recorder.start_utc: '2026-12-14T04:34:19.356082+00:00'
    recorder.host: vm
    recorder.ros_domain_id: '4'
    recorder.use_sim_time: 'True'
    recorder.rotate_s: '5.0'
    recorder.log_time: node clock at receipt (sim time from /clock)
    ndsmc.recording_report: '{"/clock": {"count": 1000, "first": 0.0, "gap_list":
      [], "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/controller/command": {"count": 1000, "first": 0.0, "gap_list": [],
      "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/controller/internals": {"count": 1000, "first": 0.0, "gap_list":
      [], "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/diagnostics": {"count": 25, "first": 0.0, "gap_list": [], "gaps":
      null, "last": 9.99, "late": 0, "max_interval_s": 1.5099999999999998, "missing":
      null, "non_increasing": 10, "periodic": false, "rate_hz": 2.4024024024024024,
      "time_source": "receive"}, "/observer/estimate": {"count": 1000, "first": 0.0,
      "gap_list": [], "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/observer/weights": {"count": 1000, "first": 0.0, "gap_list": [],
      "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/parameter_events": {"count": 0, "first": null, "gap_list": [], "gaps":
      null, "last": null, "late": 0, "max_interval_s": 0.0, "missing": null, "non_increasing":
      0, "periodic": false, "rate_hz": null, "time_source": "receive"}, "/plant/state":
      {"count": 1000, "first": 0.0, "gap_list": [], "gaps": 0, "last": 9.99, "late":
      0, "max_interval_s": 0.010000000000001563, "missing": 0, "non_increasing": 0,
      "periodic": true, "rate_hz": 100.0, "time_source": "stamp"}, "/plant/timing":
      {"count": 1000, "first": 0.0, "gap_list": [], "gaps": 0, "last": 9.99, "late":
      0, "max_interval_s": 0.010000000000001563, "missing": 0, "non_increasing": 0,
      "periodic": true, "rate_hz": 100.0, "time_source": "stamp"}, "/plant/uncertainty":
      {"count": 1000, "first": 0.0, "gap_list": [], "gaps": 0, "last": 9.99, "late":
      0, "max_interval_s": 0.010000000000001563, "missing": 0, "non_increasing": 0,
      "periodic": true, "rate_hz": 100.0, "time_source": "stamp"}, "/rosout": {"count":
      37, "first": 0.0, "gap_list": [], "gaps": null, "last": 9.99, "late": 0, "max_interval_s":
      2.46, "missing": null, "non_increasing": 31, "periodic": false, "rate_hz": 3.6036036036036037,
      "time_source": "receive"}}'
  ros_distro: jazzy
