# ndsmc parameters (ROS 2 --params-file layout). Values are the paper defaults of
# ndsmc_core.params (the single source of truth); units and equations in the
# comments. Regenerate with `python -m ndsmc_core.configgen config`.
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
    # Saturation of the plant input |v| <= v_max; 0 switches it off (the paper).
    # rule: finite and >= 0
    v_max: 0.0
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
