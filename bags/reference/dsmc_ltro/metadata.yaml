rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 9990000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 8074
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
      name: /controller/events
      type: std_msgs/msg/String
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
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
    message_count: 2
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
      name: /controller/transition_event
      type: lifecycle_msgs/msg/TransitionEvent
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
      type_description_hash: RIHS01_d5f8873a2f0146498f812d7885c7327ce27e463d36811d8792f35ee38c0d6c38
    message_count: 0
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
    message_count: 16
  - topic_metadata:
      name: /neural_observer/events
      type: std_msgs/msg/String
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
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
    message_count: 2
  - topic_metadata:
      name: /neural_observer/transition_event
      type: lifecycle_msgs/msg/TransitionEvent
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
      type_description_hash: RIHS01_d5f8873a2f0146498f812d7885c7327ce27e463d36811d8792f35ee38c0d6c38
    message_count: 0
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
      name: /plant_sim/events
      type: std_msgs/msg/String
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
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
    message_count: 2
  - topic_metadata:
      name: /plant_sim/transition_event
      type: lifecycle_msgs/msg/TransitionEvent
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
      type_description_hash: RIHS01_d5f8873a2f0146498f812d7885c7327ce27e463d36811d8792f35ee38c0d6c38
    message_count: 0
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
    message_count: 52
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - dsmc_ltro_0.mcap
  - dsmc_ltro_1.mcap
  files:
  - path: dsmc_ltro_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 9990000000
    message_count: 8052
  - path: dsmc_ltro_1.mcap
    starting_time:
      nanoseconds_since_epoch: 9990000000
    duration:
      nanoseconds: 0
    message_count: 22
  custom_data:
    mode: dsmc_ltro
    timing: lockstep
    duration: '10.000000'
    sim: 'true'
    domain_id: '77'
    dt: '0.01'
    params:config/common.yaml: "# ndsmc parameters (ROS 2 --params-file layout). Values\
      \ are the defaults of\n# ndsmc_core.params (the single source of truth): the\
      \ paper's, except the\n# observer design that config/variants/paper.yaml sets\
      \ back; units and\n# equations in the comments. Regenerate with\n# `python -m\
      \ ndsmc_core.configgen config`.\n# Shared by every node (dt, state feedback\
      \ v = -a1 x1 - a2 x2 + u).\n/**:\n  ros__parameters:\n    # Sampling and integration\
      \ step [s]; the paper runs at 100 Hz (Section 7).\n    # rule: finite and >\
      \ 0\n    dt: 0.01\n    # State feedback gain a1 of v = -a1 x1 - a2 x2 + u [1/s^2]\
      \ (Eq. 4, Section 7).\n    # rule: finite and > 0 (A = [[0, 1], [-a1, -a2]]\
      \ is Hurwitz iff a1 > 0 and a2 > 0;\n    # Eq. 4)\n    a1: 5.0\n    # State\
      \ feedback gain a2 of v = -a1 x1 - a2 x2 + u [1/s] (Eq. 4, Section 7).\n   \
      \ # rule: finite and > 0 (A = [[0, 1], [-a1, -a2]] is Hurwitz iff a1 > 0 and\
      \ a2 > 0;\n    # Eq. 4)\n    a2: 2.0\n    # Timed live changes of the run, each\
      \ 'T: name=value[, name=value ...]', e.g.\n    # '5.0: mode=dsmc_ltro' or '12.0:\
      \ h1=3.0, dsmc.k=[10.0, 2.0, 0.1]'; applied at the\n    # first step whose stamp\
      \ reaches T (ndsmc_core.schedule).\n    # rule: entries in non-decreasing T\
      \ >= 0, each naming live parameters of the\n    # controller or the neural observer\
      \ with values valid at that point of the run\n    # schedule: ['5.0: mode=dsmc_ltro',\
      \ '10.0: mode=smc', '12.0: h1=3.0']\n"
    params:config/plant_sim.yaml: "# ndsmc parameters (ROS 2 --params-file layout).\
      \ Values are the defaults of\n# ndsmc_core.params (the single source of truth):\
      \ the paper's, except the\n# observer design that config/variants/paper.yaml\
      \ sets back; units and\n# equations in the comments. Regenerate with\n# `python\
      \ -m ndsmc_core.configgen config`.\n# plant_sim: Duffing-Holmes plant (Eq. 78/79),\
      \ its start gate, schedulers and command\n# gates (docs/nodes.md). QoS options\
      \ (qos_depth, ...) are documented in docs/nodes.md.\nplant_sim:\n  ros__parameters:\n\
      \    # Plant (docs/plants.md): 'improved' Duffing-Holmes with mismatched g1\
      \ = x1 sin x2\n    # (Eq. 79), 'original' (Eq. 78, read as Eq. 79 without g1),\
      \ 'pendulum',\n    # 'van_der_pol', a name registered under the entry-point\
      \ group ndsmc.plants, or\n    # 'package.module:ClassName' of a plant on the\
      \ Python path.\n    # rule: a built-in plant (improved, original, pendulum,\
      \ van_der_pol), a registered\n    # name or package.module:ClassName of an ndsmc_core.plants.Plant\
      \ whose g gives two\n    # finite numbers\n    model: improved\n    # Initial\
      \ state [x1, x2] (Section 7).\n    # rule: two finite numbers\n    x0: [-1.0,\
      \ 3.0]\n    # Include the plant's mismatched uncertainty g1 (Eq. 79: x1 sin\
      \ x2).\n    # rule: true or false\n    mismatched: true\n    # Include the plant's\
      \ matched uncertainty g2 (Eq. 79: x1 - x1^3 - 0.5 x2 + 1.3 cos\n    # t).\n\
      \    # rule: true or false\n    matched: true\n    # Amplitude of the mismatched\
      \ uncertainty, g1 -> a g1 (Eq. 79: 1; for robustness\n    # studies).\n    #\
      \ rule: finite and >= 0\n    mismatched_scale: 1.0\n    # Amplitude of the matched\
      \ uncertainty, g2 -> a g2 (Eq. 79: 1; for robustness\n    # studies).\n    #\
      \ rule: finite and >= 0\n    matched_scale: 1.0\n    # Run length T [s] (Section\
      \ 7: 10 s). 0 on the graph: plant_sim runs until stopped\n    # (Ctrl-C, SIGTERM).\n\
      \    # rule: finite and > 0, or 0 on the graph\n    duration: 10.0\n    # Graph\
      \ stepping of plant_sim: 'real_time' (wall-clock timer at 1/dt) or\n    # 'lockstep'\
      \ (next step once the command of this one is in).\n    # rule: one of real_time,\
      \ lockstep\n    timing: real_time\n    # Nodes that must subscribe /plant/state\
      \ before step 0 (each creates its\n    # publishers first). An entry \"\" is\
      \ ignored: [\"\"] waits for nobody.\n    # rule: a list of node names\n    wait_for:\
      \ [neural_observer, controller]\n    # Name of a record-everything node (e.g.\
      \ recorder): before step 0 it must\n    # subscribe every topic that has a publisher.\
      \ Empty: no recorder.\n    # rule: a node name or empty\n    wait_for_recorder:\
      \ ''\n    # Give up (exit 1) if the graph is not ready after this long [s].\n\
      \    # rule: finite and >= 0\n    wait_timeout_s: 60.0\n    # The graph must\
      \ stay unchanged this long before step 0 [s].\n    # rule: finite and >= 0\n\
      \    settle_s: 1.5\n    # Real time: a held command older than this is stale\
      \ [s] (default 5 periods of\n    # dt).\n    # rule: finite and > 0\n    # command_timeout_s:\
      \ 0.05  # unset: 5 periods of dt\n    # Real time, stale command: hold the last\
      \ one or apply zero.\n    # rule: one of hold, zero\n    stale_command: hold\n\
      \    # Lockstep: topics whose message stamped t_k must have arrived before step\
      \ k+1\n    # (the command always; add /observer/estimate in dsmc_ltro mode,\
      \ where the\n    # controller does not wait for the observer, so that it keeps\
      \ pace).\n    # rule: ndsmc topics\n    lockstep_sync: ['/controller/command']\n\
      \    # Lockstep: abort (exit 1) when a command has not come for this long [s].\n\
      \    # rule: finite and > 0\n    lockstep_timeout_s: 10.0\n    # Magnitude gate\
      \ of /controller/command: a command with |v| beyond it is dropped\n    # (paper\
      \ runs: |v| <= 126; the controller saturates at v_max).\n    # rule: finite\
      \ and > 0\n    command_limit: 10000.0\n    # Period of /diagnostics [s].\n \
      \   # rule: finite and > 0\n    diagnostics_period_s: 1.0\n    # History depth\
      \ (keep last N) of the data topic subscriptions (1 s at 100 Hz: a\n    # node\
      \ descheduled for 0.1-0.3 s on a loaded machine works off the backlog instead\n\
      \    # of losing the oldest states).\n    # rule: an integer > 0\n    qos_depth:\
      \ 100\n    # History depth (keep last N) of the data topic publishers: how many\n\
      \    # unacknowledged messages a reliable writer keeps for a slow reader.\n\
      \    # rule: an integer > 0\n    qos_publisher_depth: 1000\n    # Reliability\
      \ of the data topics (best_effort for a driver that offers only that).\n   \
      \ # rule: one of reliable, best_effort\n    qos_reliability: reliable\n    #\
      \ Managed node: configure and activate at start (true), or stay unconfigured\
      \ for\n    # an operator or a lifecycle manager (false; run_loop.sh --manual-lifecycle).\n\
      \    # rule: true or false\n    autostart: true\n"
    params:config/neural_observer.yaml: "# ndsmc parameters (ROS 2 --params-file layout).\
      \ Values are the defaults of\n# ndsmc_core.params (the single source of truth):\
      \ the paper's, except the\n# observer design that config/variants/paper.yaml\
      \ sets back; units and\n# equations in the comments. Regenerate with\n# `python\
      \ -m ndsmc_core.configgen config`.\n# neural_observer: the neural observer (Eq.\
      \ 8-17).\nneural_observer:\n  ros__parameters:\n    # Weight update law: 'lyapunov'\
      \ W' = eta P xtil sigma^T - rho |xtil| W, or 'paper'\n    # W' = -eta A^-T xtil\
      \ sigma^T - rho |xtil| W (Eq. 17, sign resolved).\n    # rule: one of lyapunov,\
      \ paper\n    law: lyapunov\n    # Learning rate eta of the update law (Eq. 17;\
      \ not given in the paper).\n    # The default design (docs/method.md, \"The\
      \ default observer\"): start = measured,\n    # eta = 10, rho = 10 converges\
      \ from every x0 of [-2.5, 2.5]^2 on both plant models\n    # tighter than DSMC-LTRO\
      \ and, with no_echo_latency_s, under every command latency\n    # band of docs/latency.md\
      \ with and without the echo. The paper's configuration\n    # (config/variants/paper.yaml)\
      \ is eta = 2, rho = 3, start = fixed, chosen by\n    # measurement: eta 1.5-2.5\
      \ with rho 2-5 meets every paper threshold from the\n    # paper's x0; eta >=\
      \ 5 diverges for small rho with start = fixed.\n    # rule: finite and > 0\n\
      \    eta: 10.0\n    # Leakage (e-modification) gain rho of the update law (Eq.\
      \ 17; not given in the\n    # paper).\n    # Chosen with eta (see there): rho\
      \ = 0 drifts, rho >= 1 bounds W.\n    # rule: finite and >= 0\n    rho: 10.0\n\
      \    # Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq. 80); P enters the lyapunov\
      \ law.\n    # rule: two finite numbers > 0 (Q positive definite)\n    Q: [20.0,\
      \ 30.0]\n    # Initial state estimate xhat(0) (W(0) = 0).\n    # rule: two finite\
      \ numbers\n    xhat0: [0.0, 0.0]\n    # Start-up of the estimate: 'fixed' xhat(0)\
      \ = xhat0 (the paper) or 'measured'\n    # xhat(0) = the first measured x, so\
      \ the weight law starts without the initial\n    # error x(0) - xhat0.\n   \
      \ # measured removes the start-up transient x(0) - xhat0 that makes the neural\
      \ dsmc\n    # of the paper's configuration diverge from a sixth of the initial\
      \ states of\n    # [-2.5, 2.5]^2 (docs/robustness.md), and admits the higher\
      \ eta and rho.\n    # rule: one of fixed, measured\n    start: measured\n  \
      \  # Output injection l of xhat' = A xhat + B u + W sigma + l (x - xhat); 0\
      \ = off\n    # (the paper). With it the lyapunov law uses P of A - l I.\n  \
      \  # rule: finite and >= 0\n    injection: 0.0\n    # Projection of W onto the\
      \ ball ||W||_F <= w_max after each update; 0 = off (the\n    # paper).\n   \
      \ # rule: finite and >= 0\n    w_max: 0.0\n    # Bound |ghat_i'| <= ghat_dot_max\
      \ on the derivatives given to the controller; 0 =\n    # off (the paper).\n\
      \    # rule: finite and >= 0\n    ghat_dot_max: 0.0\n    # Bound |ghat_i''|\
      \ <= ghat_ddot_max (DSMC divides it by k3, Eq. 49); 0 = off. The\n    # default\
      \ is above every paper run (peak 14472, dsmc), so their results are\n    # unchanged\
      \ bit for bit; it cuts the spikes that sample-time jitter makes of the\n   \
      \ # one-step difference W'' (offline, +-3 ms jitter, 2-8 ms command latency:\
      \ dsmc\n    # lost in 65 of 300 runs without it, none with it; docs/method.md).\n\
      \    # rule: finite and >= 0\n    ghat_ddot_max: 15000.0\n    # How W'' (in\
      \ ghat'') is obtained from W': 'difference', the one-step difference\n    #\
      \ quotient (W'_k - W'_{k-1}) / h, or 'levant', Levant's robust exact\n    #\
      \ differentiator of W' with the measured step, implicit Euler (gain levant.L);\n\
      \    # ghat' is the same with both.\n    # rule: one of difference, levant\n\
      \    derivative: difference\n    # lockstep: always wait for the previous step's\
      \ command; real_time: or step with\n    # the latest command when the next state\
      \ arrives first; auto: lockstep when\n    # use_sim_time is true (the lockstep\
      \ plant is the sim-time source).\n    # rule: one of auto, real_time, lockstep\n\
      \    sync: auto\n    # Real time, a driver that does not echo what it applied\
      \ on /plant/timing: the\n    # observer takes each command to hold from this\
      \ long after the stamp of the state\n    # it answers, and integrates each interval\
      \ with that piecewise input [s] (default\n    # 2 periods of dt; docs/method.md,\
      \ \"Without the echo\"). 0: the command from its\n    # stamp on, as in the\
      \ discrete model of the paper. Unused once the plant has\n    # echoed (plant_sim\
      \ always does) and in lockstep.\n    # rule: finite, >= 0 and < 1 s\n    # no_echo_latency_s:\
      \ 0.02  # unset: 2 periods of dt\n    # Stamp gate: a stamp may advance by at\
      \ most this plus the steady time elapsed\n    # since the last accepted message\
      \ [s] (default 5 periods of dt); a bigger forward\n    # jump (e.g. a stamp\
      \ of 1e12) is dropped and never becomes the reference.\n    # rule: finite and\
      \ > 0\n    # max_stamp_gap: 0.05  # unset: 5 periods of dt\n    # Lost messages\
      \ look like a forward jump: a jump of at most this [s] is taken once\n    #\
      \ 3 consistent messages continue it and nothing else was accepted meanwhile\
      \ (the 2\n    # dropped before count as skip, not jump). A stray stream beside\
      \ a live one never\n    # qualifies. 0: never.\n    # rule: finite and >= 0\n\
      \    max_stamp_skip: 1.0\n    # Re-synchronisation: when nothing was accepted\
      \ for this long and the rejected\n    # stamps form one consistent stream (a\
      \ driver restarted its clock, a bag loops),\n    # take it as the new reference\
      \ and reset the integrators [s]; a persistent change\n    # is followed within\
      \ this plus one period. 0: never.\n    # rule: finite and >= 0\n    resync_after_s:\
      \ 0.5\n    # Never integrate over an interval longer than this [s] (default\
      \ 5 periods of dt):\n    # a longer gap between two steps (a stalled driver,\
      \ states lost) restarts the\n    # integrators cleanly at the measurement, keeping\
      \ the learnt W, instead of one\n    # long Euler step (scripts/recovery_study.py,\
      \ stalls in the first 2 s of a paper\n    # dsmc run: one step over 0.5 s lost\
      \ the loop in 6 of 17 runs, the restart in\n    # none; without the ghat'' bound\
      \ one over 0.2 s lost it in 8). The observer's\n    # first state counts from\
      \ t = 0: a first stamp later than this joins a running\n    # loop (a respawn,\
      \ a driver started earlier), and the estimate starts at the\n    # measured\
      \ state, not at xhat0.\n    # rule: finite and > 0\n    # max_interval_s: 0.05\
      \  # unset: 5 periods of dt\n    # Magnitude gate of /plant/state [x1, x2]:\
      \ a state beyond it is dropped (paper\n    # runs: |x1| <= 1.13, |x2| <= 7.7).\n\
      \    # rule: two finite numbers > 0 (|field| above its limit drops the message)\n\
      \    state_limit: [1000.0, 1000.0]\n    # Magnitude limit of /observer/estimate\
      \ [x1hat, x2hat, g1hat, g2hat, g1hat_dot,\n    # g2hat_dot, g1hat_ddot, g2hat_ddot]\
      \ (paper runs: 6.8, 6.8, 4.9, 4.9, 140, 140,\n    # 14,500, 14,500; a jittered\
      \ driver's short intervals make the derivatives, one-\n    # step differences,\
      \ reach 1e7 in a normal run). controller: an estimate beyond it\n    # is dropped;\
      \ neural_observer: an own estimate beyond it is not published and the\n    #\
      \ observer restarts (diverged).\n    # rule: eight finite numbers > 0 (|field|\
      \ above its limit drops the message)\n    estimate_limit: [1000.0, 1000.0, 10000.0,\
      \ 10000.0, 100000000.0, 100000000.0, 1000000000000.0, 1000000000000.0]\n   \
      \ # Magnitude gate of /controller/command: a command with |v| beyond it is dropped\n\
      \    # (paper runs: |v| <= 126; the controller saturates at v_max).\n    # rule:\
      \ finite and > 0\n    command_limit: 10000.0\n    # Period of /diagnostics [s].\n\
      \    # rule: finite and > 0\n    diagnostics_period_s: 1.0\n    # History depth\
      \ (keep last N) of the data topic subscriptions (1 s at 100 Hz: a\n    # node\
      \ descheduled for 0.1-0.3 s on a loaded machine works off the backlog instead\n\
      \    # of losing the oldest states).\n    # rule: an integer > 0\n    qos_depth:\
      \ 100\n    # History depth (keep last N) of the data topic publishers: how many\n\
      \    # unacknowledged messages a reliable writer keeps for a slow reader.\n\
      \    # rule: an integer > 0\n    qos_publisher_depth: 1000\n    # Reliability\
      \ of the data topics (best_effort for a driver that offers only that).\n   \
      \ # rule: one of reliable, best_effort\n    qos_reliability: reliable\n    #\
      \ Managed node: configure and activate at start (true), or stay unconfigured\
      \ for\n    # an operator or a lifecycle manager (false; run_loop.sh --manual-lifecycle).\n\
      \    # rule: true or false\n    autostart: true\n    levant:\n      # Gain L\
      \ of the levant derivative: the bound on |W'''| it assumes (per weight);\n \
      \     # it also bounds how fast its W'' can change (1.1 L). Unused by difference.\n\
      \      # rule: finite and > 0\n      L: 100.0\n"
    params:config/controller.yaml: "# ndsmc parameters (ROS 2 --params-file layout).\
      \ Values are the defaults of\n# ndsmc_core.params (the single source of truth):\
      \ the paper's, except the\n# observer design that config/variants/paper.yaml\
      \ sets back; units and\n# equations in the comments. Regenerate with\n# `python\
      \ -m ndsmc_core.configgen config`.\n# controller: SMC (Eq. 31-39), DSMC (Eq.\
      \ 45-55), DSMC with LTRO (Eq. 61-77).\ncontroller:\n  ros__parameters:\n   \
      \ # Control law: 'smc' (Eq. 31-39), 'dsmc' (Eq. 45-55) or 'dsmc_ltro' (Eq. 61-77,\n\
      \    # the controller's own LTR observer).\n    # rule: one of smc, dsmc, dsmc_ltro\n\
      \    mode: dsmc\n    # Reaching law gain h1 of s' = -h1 s - h2 sign(s) (Eq.\
      \ 33, 39, 49, 55).\n    # rule: finite and > 0\n    h1: 2.0\n    # Reaching\
      \ law gain h2 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).\n    # rule:\
      \ finite and > 0\n    h2: 0.5\n    # Discontinuity in the reaching laws: 'sign'\
      \ (the paper), 'sat' = sat(s /\n    # boundary_layer) or 'tanh' = tanh(s / boundary_layer).\n\
      \    # rule: one of sign, sat, tanh\n    switching: sign\n    # Boundary layer\
      \ width of sat and tanh switching [unit of s]; unused by sign.\n    # rule:\
      \ finite and > 0\n    boundary_layer: 0.05\n    # Saturation of the plant input\
      \ |v| <= v_max, with anti-windup of the integrated u\n    # of dsmc and dsmc_ltro;\
      \ 0 switches it off. The default is far above every paper\n    # run (peak |v|\
      \ 126 smc, 97 dsmc, 37 dsmc_ltro), so the paper's results are\n    # unchanged\
      \ bit for bit.\n    # rule: finite and >= 0\n    v_max: 1000.0\n    # Stamp\
      \ gate: a stamp may advance by at most this plus the steady time elapsed\n \
      \   # since the last accepted message [s] (default 5 periods of dt); a bigger\
      \ forward\n    # jump (e.g. a stamp of 1e12) is dropped and never becomes the\
      \ reference.\n    # rule: finite and > 0\n    # max_stamp_gap: 0.05  # unset:\
      \ 5 periods of dt\n    # Lost messages look like a forward jump: a jump of at\
      \ most this [s] is taken once\n    # 3 consistent messages continue it and nothing\
      \ else was accepted meanwhile (the 2\n    # dropped before count as skip, not\
      \ jump). A stray stream beside a live one never\n    # qualifies. 0: never.\n\
      \    # rule: finite and >= 0\n    max_stamp_skip: 1.0\n    # Re-synchronisation:\
      \ when nothing was accepted for this long and the rejected\n    # stamps form\
      \ one consistent stream (a driver restarted its clock, a bag loops),\n    #\
      \ take it as the new reference and reset the integrators [s]; a persistent change\n\
      \    # is followed within this plus one period. 0: never.\n    # rule: finite\
      \ and >= 0\n    resync_after_s: 0.5\n    # Never integrate over an interval\
      \ longer than this [s] (default 5 periods of dt):\n    # a longer gap between\
      \ two steps (a stalled driver, states lost) restarts the\n    # integrators\
      \ cleanly at the measurement, keeping the learnt W, instead of one\n    # long\
      \ Euler step (scripts/recovery_study.py, stalls in the first 2 s of a paper\n\
      \    # dsmc run: one step over 0.5 s lost the loop in 6 of 17 runs, the restart\
      \ in\n    # none; without the ghat'' bound one over 0.2 s lost it in 8). The\
      \ observer's\n    # first state counts from t = 0: a first stamp later than\
      \ this joins a running\n    # loop (a respawn, a driver started earlier), and\
      \ the estimate starts at the\n    # measured state, not at xhat0.\n    # rule:\
      \ finite and > 0\n    # max_interval_s: 0.05  # unset: 5 periods of dt\n   \
      \ # Magnitude gate of /plant/state [x1, x2]: a state beyond it is dropped (paper\n\
      \    # runs: |x1| <= 1.13, |x2| <= 7.7).\n    # rule: two finite numbers > 0\
      \ (|field| above its limit drops the message)\n    state_limit: [1000.0, 1000.0]\n\
      \    # Magnitude limit of /observer/estimate [x1hat, x2hat, g1hat, g2hat, g1hat_dot,\n\
      \    # g2hat_dot, g1hat_ddot, g2hat_ddot] (paper runs: 6.8, 6.8, 4.9, 4.9, 140,\
      \ 140,\n    # 14,500, 14,500; a jittered driver's short intervals make the derivatives,\
      \ one-\n    # step differences, reach 1e7 in a normal run). controller: an estimate\
      \ beyond it\n    # is dropped; neural_observer: an own estimate beyond it is\
      \ not published and the\n    # observer restarts (diverged).\n    # rule: eight\
      \ finite numbers > 0 (|field| above its limit drops the message)\n    estimate_limit:\
      \ [1000.0, 1000.0, 10000.0, 10000.0, 100000000.0, 100000000.0, 1000000000000.0,\
      \ 1000000000000.0]\n    # Watchdog (real time only): when no state/estimate\
      \ pair was usable for this long,\n    # publish safe_command on a steady timer\
      \ and freeze the controller states; on\n    # return re-initialise bumplessly\
      \ [s] (0.5 s like ros2_controllers'\n    # cmd_vel_timeout; a loaded machine\
      \ stalls a process for 0.1-0.3 s now and then).\n    # 0: off.\n    # rule:\
      \ finite and >= 0\n    input_timeout_s: 0.5\n    # The command v the watchdog\
      \ publishes while inputs are stale.\n    # rule: a finite number\n    safe_command:\
      \ 0.0\n    # Period of /diagnostics [s].\n    # rule: finite and > 0\n    diagnostics_period_s:\
      \ 1.0\n    # History depth (keep last N) of the data topic subscriptions (1\
      \ s at 100 Hz: a\n    # node descheduled for 0.1-0.3 s on a loaded machine works\
      \ off the backlog instead\n    # of losing the oldest states).\n    # rule:\
      \ an integer > 0\n    qos_depth: 100\n    # History depth (keep last N) of the\
      \ data topic publishers: how many\n    # unacknowledged messages a reliable\
      \ writer keeps for a slow reader.\n    # rule: an integer > 0\n    qos_publisher_depth:\
      \ 1000\n    # Reliability of the data topics (best_effort for a driver that\
      \ offers only that).\n    # rule: one of reliable, best_effort\n    qos_reliability:\
      \ reliable\n    # Managed node: configure and activate at start (true), or stay\
      \ unconfigured for\n    # an operator or a lifecycle manager (false; run_loop.sh\
      \ --manual-lifecycle).\n    # rule: true or false\n    autostart: true\n   \
      \ smc:\n      # SMC surface s1 = k1 xhat1 + k2 (x_d2 + ghat1): [k1, k2] (Eq.\
      \ 31).\n      # rule: two finite numbers > 0 (k2 s + k1 is Hurwitz)\n      k:\
      \ [1.0, 0.1]\n      # SMC surface s2 = lam1 (xhat2 - x_d2): [lam1] (Eq. 35).\n\
      \      # rule: one finite number > 0\n      lam: [1.0]\n    dsmc:\n      # DSMC\
      \ surface s1 = k1 xhat1 + k2 xhat1' + k3 xhat1'': [k1, k2, k3] (Eq. 45;\n  \
      \    # also used by dsmc_ltro, Eq. 70).\n      # rule: three finite numbers\
      \ > 0 (k3 s^2 + k2 s + k1 is Hurwitz)\n      k: [10.0, 1.0, 0.1]\n      # DSMC\
      \ surface s2 = lam1 e + lam2 e', e = xhat2 - x_d2: [lam1, lam2] (Eq. 51;\n \
      \     # also used by dsmc_ltro, Eq. 73).\n      # rule: two finite numbers >\
      \ 0 (lam2 s + lam1 is Hurwitz)\n      lam: [10.0, 1.0]\n    ltro:\n      # LTRO\
      \ Riccati weight phi (Eq. 66, Section 7).\n      # rule: finite and > 0; with\
      \ mu and dt: the LTRO error dynamics E - L G stepped\n      # by forward Euler\
      \ at dt must be stable (spectral radius of I + dt (E - L G) <\n      # 1, Eq.\
      \ 63-67)\n      phi: 10000.0\n      # LTRO Riccati weight mu; L = P G^T / mu\
      \ (Eq. 66-67, Section 7).\n      # rule: finite and > 0; with phi and dt: the\
      \ LTRO error dynamics E - L G stepped\n      # by forward Euler at dt must be\
      \ stable (spectral radius of I + dt (E - L G) <\n      # 1, Eq. 63-67)\n   \
      \   mu: 1.0\n    predict:\n      # Latency predictor: 'none' (the paper) or\
      \ 'observer', the law evaluated at the\n      # state predicted predict.latency_s\
      \ ahead by the observer's model with the\n      # command in force (smc, dsmc;\
      \ not dsmc_ltro).\n      # rule: one of none, observer; observer not with mode\
      \ dsmc_ltro\n      model: none\n      # Expected command latency tau [s] the\
      \ predictor looks ahead (from a sample to\n      # the arrival of its command\
      \ at the plant); 0 = no prediction. Unused by\n      # predict.model none.\n\
      \      # rule: finite and >= 0\n      latency_s: 0.0\n"
    params:config/variants/paper.yaml: "# The paper's exact configuration, as an overlay\
      \ on config/*.yaml: the values where\n# the project's defaults differ from the\
      \ paper's (docs/method.md, 'The default\n# observer'). The paper's figures,\
      \ thresholds and the reference bags come from\n#   ndsmc-sim --params config/*.yaml\
      \ config/variants/paper.yaml ...\n#   scripts/run_loop.sh --params config/variants/paper.yaml\
      \ ...\n# Generated from ndsmc_core.params (`python -m ndsmc_core.configgen config`).\n\
      neural_observer:\n  ros__parameters:\n    eta: 2.0  # default 10.0\n    rho:\
      \ 3.0  # default 10.0\n    start: fixed  # default measured\n    no_echo_latency_s:\
      \ 0.0  # default 0.02\n"
    params_files: '["config/common.yaml", "config/plant_sim.yaml", "config/neural_observer.yaml",
      "config/controller.yaml", "config/variants/paper.yaml"]'
    ndsmc_version: 0.1.0
    git_sha: 231dd81ec50dbb6aa43d6ff61ce2f8399cbf8248+dirty
    recorder.start_utc: '2026-12-24T06:28:38.291045+00:00'
    recorder.host: vm
    recorder.ros_domain_id: '77'
    recorder.use_sim_time: 'True'
    recorder.rotate_s: '5.0'
    recorder.log_time: node clock at receipt (sim time from /clock)
    ndsmc.recording_report: '{"/clock": {"count": 1000, "first": 0.0, "gap_list":
      [], "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/controller/command": {"count": 1000, "first": 0.0, "gap_list": [],
      "gaps": 0, "last": 9.99, "late": 0, "max_interval_s": 0.010000000000001563,
      "missing": 0, "non_increasing": 0, "periodic": true, "rate_hz": 100.0, "time_source":
      "stamp"}, "/controller/events": {"count": 2, "first": 0.0, "gap_list": [], "gaps":
      null, "last": 0.0, "late": 0, "max_interval_s": 0.0, "missing": null, "non_increasing":
      1, "periodic": false, "rate_hz": null, "time_source": "receive"}, "/controller/internals":
      {"count": 1000, "first": 0.0, "gap_list": [], "gaps": 0, "last": 9.99, "late":
      0, "max_interval_s": 0.010000000000001563, "missing": 0, "non_increasing": 0,
      "periodic": true, "rate_hz": 100.0, "time_source": "stamp"}, "/controller/transition_event":
      {"count": 0, "first": null, "gap_list": [], "gaps": null, "last": null, "late":
      0, "max_interval_s": 0.0, "missing": null, "non_increasing": 0, "periodic":
      false, "rate_hz": null, "time_source": "receive"}, "/diagnostics": {"count":
      16, "first": 0.0, "gap_list": [], "gaps": null, "last": 9.99, "late": 0, "max_interval_s":
      4.39, "missing": null, "non_increasing": 6, "periodic": false, "rate_hz": 1.5015015015015014,
      "time_source": "receive"}, "/neural_observer/events": {"count": 2, "first":
      0.0, "gap_list": [], "gaps": null, "last": 0.0, "late": 0, "max_interval_s":
      0.0, "missing": null, "non_increasing": 1, "periodic": false, "rate_hz": null,
      "time_source": "receive"}, "/neural_observer/transition_event": {"count": 0,
      "first": null, "gap_list": [], "gaps": null, "last": null, "late": 0, "max_interval_s":
      0.0, "missing": null, "non_increasing": 0, "periodic": false, "rate_hz": null,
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
      "periodic": true, "rate_hz": 100.0, "time_source": "stamp"}, "/plant_sim/events":
      {"count": 2, "first": 0.0, "gap_list": [], "gaps": null, "last": 0.0, "late":
      0, "max_interval_s": 0.0, "missing": null, "non_increasing": 1, "periodic":
      false, "rate_hz": null, "time_source": "receive"}, "/plant_sim/transition_event":
      {"count": 0, "first": null, "gap_list": [], "gaps": null, "last": null, "late":
      0, "max_interval_s": 0.0, "missing": null, "non_increasing": 0, "periodic":
      false, "rate_hz": null, "time_source": "receive"}, "/rosout": {"count": 52,
      "first": 0.0, "gap_list": [], "gaps": null, "last": 9.99, "late": 0, "max_interval_s":
      4.55, "missing": null, "non_increasing": 48, "periodic": false, "rate_hz": 5.105105105105105,
      "time_source": "receive"}}'
  ros_distro: jazzy
