# The paper's exact configuration, as an overlay on config/*.yaml: the values where
# the project's defaults differ from the paper's (docs/method.md, 'The default
# observer'). The paper's figures, thresholds and the reference bags come from
#   ndsmc-sim --params config/*.yaml config/variants/paper.yaml ...
#   scripts/run_loop.sh --params config/variants/paper.yaml ...
# Generated from ndsmc_core.params (`python -m ndsmc_core.configgen config`).
neural_observer:
  ros__parameters:
    eta: 2.0  # default 10.0
    rho: 3.0  # default 10.0
    start: fixed  # default measured
    no_echo_latency_s: 0.0  # default 0.02
