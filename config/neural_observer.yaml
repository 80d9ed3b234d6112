# ndsmc parameters (ROS 2 --params-file layout). Values are the defaults of
# ndsmc_core.params (the single source of truth): the paper's, except the
# observer design that config/variants/paper.yaml sets back; units and
# equations in the comments. Regenerate with
# `python -m ndsmc_core.configgen config`.
# neural_observer: the neural observer (Eq. 8-17).
neural_observer:
  ros__parameters:
    # Weight update law: 'lyapunov' W' = eta P xtil sigma^T - rho |xtil| W, or 'paper'
    # W' = -eta A^-T xtil sigma^T - rho |xtil| W (Eq. 17, sign resolved).
    # rule: one of lyapunov, paper
    law: lyapunov
    # Learning rate eta of the update law (Eq. 17; not given in the paper).
    # The default design (docs/method.md, "The default observer"): start = measured,
    # eta = 10, rho = 10 converges from every x0 of [-2.5, 2.5]^2 on both plant models
    # tighter than DSMC-LTRO and, with no_echo_latency_s, under every command latency
    # band of docs/robustness.md (section 6) with and without the echo. The paper's
    # configuration (config/variants/paper.yaml) is eta = 2, rho = 3, start = fixed,
    # chosen by measurement: eta 1.5-2.5 with rho 2-5 meets every paper threshold from
    # the paper's x0; eta >= 5 diverges for small rho with start = fixed.
    # rule: finite and > 0
    eta: 10.0
    # Leakage (e-modification) gain rho of the update law (Eq. 17; not given in the
    # paper).
    # Chosen with eta (see there): rho = 0 drifts, rho >= 1 bounds W.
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
    # measured removes the start-up transient x(0) - xhat0 that makes the neural dsmc
    # of the paper's configuration diverge from a sixth of the initial states of
    # [-2.5, 2.5]^2 (docs/robustness.md), and admits the higher eta and rho.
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
    # Bound |ghat_i''| <= ghat_ddot_max (DSMC divides it by k3, Eq. 49); 0 = off. The
    # default is above every paper run (peak 14472, dsmc), so their results are
    # unchanged bit for bit; it cuts the spikes that sample-time jitter makes of the
    # one-step difference W'' (offline, +-3 ms jitter, 2-8 ms command latency: dsmc
    # lost in 65 of 300 runs without it, none with it; docs/method.md).
    # rule: finite and >= 0
    ghat_ddot_max: 15000.0
    # How W'' (in ghat'') is obtained from W': 'difference', the one-step difference
    # quotient (W'_k - W'_{k-1}) / h, or 'levant', Levant's robust exact
    # differentiator of W' with the measured step, implicit Euler (gain levant.L);
    # ghat' is the same with both.
    # rule: one of difference, levant
    derivative: difference
    # lockstep: always wait for the previous step's command; real_time: or step with
    # the latest command when the next state arrives first; auto: lockstep when
    # use_sim_time is true (the lockstep plant is the sim-time source).
    # rule: one of auto, real_time, lockstep
    sync: auto
    # Real time, a driver that does not echo what it applied on /plant/timing: the
    # observer takes each command to hold from this long after the stamp of the state
    # it answers, and integrates each interval with that piecewise input [s] (default
    # 2 periods of dt; docs/method.md, "Without the echo"). 0: the command from its
    # stamp on, as in the discrete model of the paper. Unused while the plant echoes
    # (plant_sim always does; one echo used in the last second) and in lockstep.
    # rule: finite, >= 0 and < 1 s
    # no_echo_latency_s: 0.02  # unset: 2 periods of dt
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
    levant:
      # Gain L of the levant derivative: the bound on |W'''| it assumes (per weight);
      # it also bounds how fast its W'' can change (1.1 L). Unused by difference.
      # rule: finite and > 0
      L: 100.0
