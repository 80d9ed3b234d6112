# ndsmc parameters (ROS 2 --params-file layout). Values are the paper defaults of
# ndsmc_core.params (the single source of truth); units and equations in the
# comments. Regenerate with `python -m ndsmc_core.configgen config`.
# neural_observer: the neural observer (Eq. 8-17).
neural_observer:
  ros__parameters:
    # Weight update law: 'lyapunov' W' = eta P xtil sigma^T - rho |xtil| W, or 'paper'
    # W' = -eta A^-T xtil sigma^T - rho |xtil| W (Eq. 17, sign resolved).
    # rule: one of lyapunov, paper
    law: lyapunov
    # Learning rate eta of the update law (Eq. 17; not given in the paper).
    # Chosen by measurement (ndsmc-sim, paper settings otherwise, 10 s, lyapunov law;
    # y = y_tail_max, thresholds 0.01): eta 1.5-2.5 with rho 2-5 meets every threshold
    # in smc and dsmc (y 0.0031-0.0063); eta = 3 fails dsmc for rho 2 (y 0.030) and 4
    # (y 0.011); eta >= 5 diverges for small rho (the 100 Hz adaptation loop). eta =
    # 2, rho = 3 is the middle of the safe region: smc y 0.0050, dsmc y 0.0060, peak
    # |v| 126 / 97. With start = measured eta = 15, rho = 10 converge from every x0 of
    # [-2.5, 2.5]^2 (config/variants/measured_start_observer.yaml, docs/method.md).
    # rule: finite and > 0
    eta: 2.0
    # Leakage (e-modification) gain rho of the update law (Eq. 17; not given in the
    # paper).
    # Chosen with eta (see there): rho = 0 drifts (dsmc fails for eta >= 2), rho >= 1
    # bounds W; 3 sits in the middle of the region where both loops pass.
    # rule: finite and >= 0
    rho: 3.0
    # Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq. 80); P enters the lyapunov law.
    # rule: two finite numbers > 0 (Q positive definite)
    Q: [20.0, 30.0]
    # Initial state estimate xhat(0) (W(0) = 0).
    # rule: two finite numbers
    xhat0: [0.0, 0.0]
    # Start-up of the estimate: 'fixed' xhat(0) = xhat0 (the paper) or 'measured'
    # xhat(0) = the first measured x, so the weight law starts without the initial
    # error x(0) - xhat0.
    # measured removes the start-up transient x(0) - xhat0 that makes the neural dsmc
    # diverge from a third of the initial states of [-2.5, 2.5]^2
    # (config/variants/measured_start_observer.yaml, docs/method.md,
    # docs/robustness.md). Not the default: with eta = 15 the real-time graph with the
    # jittered hardware stand-in (tests/test_graph_hardware.py) diverged in 3 of 4
    # runs under machine load, against 1 of 3 with the paper configuration.
    # rule: one of fixed, measured
    start: fixed
    # Output injection l of xhat' = A xhat + B u + W sigma + l (x - xhat); 0 = off
    # (the paper). With it the lyapunov law uses P of A - l I.
    # rule: finite and >= 0
    injection: 0.0
    # Projection of W onto the ball ||W||_F <= w_max after each update; 0 = off (the
    # paper).
    # rule: finite and >= 0
    w_max: 0.0
    # Bound |ghat_i'| <= ghat_dot_max on the derivatives given to the controller; 0 =
    # off (the paper).
    # rule: finite and >= 0
    ghat_dot_max: 0.0
    # Bound |ghat_i''| <= ghat_ddot_max (DSMC divides it by k3, Eq. 49); 0 = off (the
    # paper).
    # rule: finite and >= 0
    ghat_ddot_max: 0.0
