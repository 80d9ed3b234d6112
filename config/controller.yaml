# ndsmc parameters (ROS 2 --params-file layout). Values are the defaults of
# ndsmc_core.params (the single source of truth): the paper's, except the
# observer design that config/variants/paper.yaml sets back; units and
# equations in the comments. Regenerate with
# `python -m ndsmc_core.configgen config`.
# controller: SMC (Eq. 31-39), DSMC (Eq. 45-55), DSMC with LTRO (Eq. 61-77).
controller:
  ros__parameters:
    # Control law: 'smc' (Eq. 31-39), 'dsmc' (Eq. 45-55) or 'dsmc_ltro' (Eq. 61-77,
    # the controller's own LTR observer).
    # rule: one of smc, dsmc, dsmc_ltro
    mode: dsmc
    # Reaching law gain h1 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).
    # rule: finite and > 0
    h1: 2.0
    # Reaching law gain h2 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).
    # rule: finite and > 0
    h2: 0.5
    # Discontinuity in the reaching laws: 'sign' (the paper), 'sat' = sat(s /
    # boundary_layer) or 'tanh' = tanh(s / boundary_layer).
    # rule: one of sign, sat, tanh
    switching: sign
    # Boundary layer width of sat and tanh switching [unit of s]; unused by sign.
    # rule: finite and > 0
    boundary_layer: 0.05
    # Saturation of the plant input |v| <= v_max, with anti-windup of the integrated u
    # of dsmc and dsmc_ltro; 0 switches it off. The default is far above every paper
    # run (peak |v| 126 smc, 97 dsmc, 37 dsmc_ltro), so the paper's results are
    # unchanged bit for bit.
    # rule: finite and >= 0
    v_max: 1000.0
    # Stamp gate: a stamp may advance by at most this plus the steady time elapsed
    # since the last accepted message [s] (default 5 periods of dt); a bigger forward
    # jump (e.g. a stamp of 1e12) is dropped and never becomes the reference.
    # rule: finite and > 0
    # max_stamp_gap: 0.05  # unset: 5 periods of dt
    # Lost messages look like a forward jump: a jump of at most this [s] is taken once
    # 3 consistent messages continue it and nothing else was accepted meanwhile (the 2
    # dropped before count as skip, not jump). A stray stream beside a live one never
    # qualifies. 0: never.
    # rule: finite and >= 0
    max_stamp_skip: 1.0
    # Re-synchronisation: when nothing was accepted for this long and the rejected
    # stamps form one consistent stream (a driver restarted its clock, a bag loops),
    # take it as the new reference and reset the integrators [s]; a persistent change
    # is followed within this plus one period. 0: never.
    # rule: finite and >= 0
    resync_after_s: 0.5
    # Never integrate over an interval longer than this [s] (default 5 periods of dt):
    # a longer gap between two steps (a stalled driver, states lost) restarts the
    # integrators cleanly at the measurement, keeping the learnt W, instead of one
    # long Euler step (scripts/recovery_study.py, stalls in the first 2 s of a paper
    # dsmc run: one step over 0.5 s lost the loop in 6 of 17 runs, the restart in
    # none; without the ghat'' bound one over 0.2 s lost it in 8). The observer's
    # first state counts from t = 0: a first stamp later than this joins a running
    # loop (a respawn, a driver started earlier), and the estimate starts at the
    # measured state, not at xhat0.
    # rule: finite and > 0
    # max_interval_s: 0.05  # unset: 5 periods of dt
    # Magnitude gate of /plant/state [x1, x2]: a state beyond it is dropped (paper
    # runs: |x1| <= 1.13, |x2| <= 7.7).
    # rule: two finite numbers > 0 (|field| above its limit drops the message)
    state_limit: [1000.0, 1000.0]
    # Magnitude limit of /observer/estimate [x1hat, x2hat, g1hat, g2hat, g1hat_dot,
    # g2hat_dot, g1hat_ddot, g2hat_ddot] (paper runs: 6.8, 6.8, 4.9, 4.9, 140, 140,
    # 14,500, 14,500; a jittered driver's short intervals make the derivatives, one-
    # step differences, reach 1e7 in a normal run). controller: an estimate beyond it
    # is dropped; neural_observer: an own estimate beyond it is not published and the
    # observer restarts (diverged).
    # rule: eight finite numbers > 0 (|field| above its limit drops the message)
    estimate_limit: [1000.0, 1000.0, 10000.0, 10000.0, 100000000.0, 100000000.0, 1000000000000.0, 1000000000000.0]
    # Watchdog (real time only): when no state/estimate pair was usable for this long,
    # publish safe_command on a steady timer and freeze the controller states; on
    # return re-initialise bumplessly [s] (0.5 s like ros2_controllers'
    # cmd_vel_timeout; a loaded machine stalls a process for 0.1-0.3 s now and then).
    # 0: off.
    # rule: finite and >= 0
    input_timeout_s: 0.5
    # The command v the watchdog publishes while inputs are stale.
    # rule: a finite number
    safe_command: 0.0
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
    smc:
      # SMC surface s1 = k1 xhat1 + k2 (x_d2 + ghat1): [k1, k2] (Eq. 31).
      # rule: two finite numbers > 0 (k2 s + k1 is Hurwitz)
      k: [1.0, 0.1]
      # SMC surface s2 = lam1 (xhat2 - x_d2): [lam1] (Eq. 35).
      # rule: one finite number > 0
      lam: [1.0]
    dsmc:
      # DSMC surface s1 = k1 xhat1 + k2 xhat1' + k3 xhat1'': [k1, k2, k3] (Eq. 45;
      # also used by dsmc_ltro, Eq. 70).
      # rule: three finite numbers > 0 (k3 s^2 + k2 s + k1 is Hurwitz)
      k: [10.0, 1.0, 0.1]
      # DSMC surface s2 = lam1 e + lam2 e', e = xhat2 - x_d2: [lam1, lam2] (Eq. 51;
      # also used by dsmc_ltro, Eq. 73).
      # rule: two finite numbers > 0 (lam2 s + lam1 is Hurwitz)
      lam: [10.0, 1.0]
    ltro:
      # LTRO Riccati weight phi (Eq. 66, Section 7).
      # rule: finite and > 0; with mu and dt: the LTRO error dynamics E - L G stepped
      # by forward Euler at dt must be stable (spectral radius of I + dt (E - L G) <
      # 1, Eq. 63-67)
      phi: 10000.0
      # LTRO Riccati weight mu; L = P G^T / mu (Eq. 66-67, Section 7).
      # rule: finite and > 0; with phi and dt: the LTRO error dynamics E - L G stepped
      # by forward Euler at dt must be stable (spectral radius of I + dt (E - L G) <
      # 1, Eq. 63-67)
      mu: 1.0
    predict:
      # Latency predictor: 'none' (the paper) or 'observer', the law evaluated at the
      # state predicted predict.latency_s ahead by the observer's model with the
      # command in force (smc, dsmc; not dsmc_ltro).
      # rule: one of none, observer; observer not with mode dsmc_ltro
      model: none
      # Expected command latency tau [s] the predictor looks ahead (from a sample to
      # the arrival of its command at the plant); 0 = no prediction. Unused by
      # predict.model none.
      # rule: finite and >= 0
      latency_s: 0.0
