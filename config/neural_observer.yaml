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
    # Chosen by measurement with start = measured (ndsmc-sweep over the 11 x 11
    # initial states x0 in [-2.5, 2.5]^2, both plant models, 10 s,
    # docs/robustness.md): eta = 15, rho = 10 converges from every x0 in smc and dsmc
    # with dsmc y_tail median 0.00054 / worst 0.00098, tighter than dsmc_ltro
    # (0.00124); eta = 10 converges but is looser (worst 0.0039), eta >= 25 diverges
    # from a few x0. The paper configuration (start = fixed, xhat(0) = 0) needs eta =
    # 2, rho = 3 (eta 1.5-2.5 with rho 2-5 meets the thresholds on the paper x0; eta
    # >= 5 diverges): config/variants/paper_observer.yaml.
    # rule: finite and > 0
    eta: 15.0
    # Leakage (e-modification) gain rho of the update law (Eq. 17; not given in the
    # paper).
    # Chosen with eta (see there): with start = measured rho = 5 or 20 lets a few x0
    # diverge at eta = 20, rho = 10 none; rho = 0 drifts.
    # rule: finite and >= 0
    rho: 10.0
    # Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq. 80); P enters the lyapunov law.
    # rule: two finite numbers > 0 (Q positive definite)
    Q: [20.0, 30.0]
    # Initial state estimate xhat(0) (W(0) = 0).
    # rule: two finite numbers
    xhat0: [0.0, 0.0]
    # Start-up of the estimate: 'fixed' xhat(0) = xhat0 (the paper) or 'measured'
    # xhat(0) = the first measured x, so the weight law starts without the initial
    # error x(0) - xhat0.
    # measured removes the start-up transient: with xhat(0) = 0 the error x(0) - xhat0
    # (up to 3.5 on the square) drives W far from any useful value in the first steps,
    # which is what makes the neural dsmc diverge from a third of the square
    # (docs/method.md).
    # rule: one of fixed, measured
    start: measured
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
