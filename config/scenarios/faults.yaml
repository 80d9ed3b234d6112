# Every fault class of the simulated graph in one real-time run (docs/scenarios.md):
#   ndsmc-sim --scenario config/scenarios/faults.yaml --out out/scenario
mode: dsmc
duration: 25.0
seed: 1
timing:
  sample_jitter_s: 0.003              # sample k at k*dt + U(-j, j)
  command_latency_s: [0.002, 0.008]   # uniform band, state stamp -> command applied
  late: {p: 0.05, extra_s: [0.02, 0.06]}   # a share of commands later still, in order
faults:
  - {at: 3.0, junk: /plant/state, kind: stamp_far_future}
  - {at: 5.0, stall: neural_observer, for_s: 1.2}
  - {at: 9.0, kill: controller, restart_after_s: 1.0, startup_s: 1.5}
  - {at: 16.0, clock_restart: plant}
