# ndsmc parameters (ROS 2 --params-file layout). Values are the defaults of
# ndsmc_core.params (the single source of truth): the paper's, except the
# observer design that config/variants/paper.yaml sets back; units and
# equations in the comments. Regenerate with
# `python -m ndsmc_core.configgen config`.
# Shared by every node (dt, state feedback v = -a1 x1 - a2 x2 + u).
/**:
  ros__parameters:
    # Sampling and integration step [s]; the paper runs at 100 Hz (Section 7).
    # rule: finite and > 0
    dt: 0.01
    # State feedback gain a1 of v = -a1 x1 - a2 x2 + u [1/s^2] (Eq. 4, Section 7).
    # rule: finite and > 0 (A = [[0, 1], [-a1, -a2]] is Hurwitz iff a1 > 0 and a2 > 0;
    # Eq. 4)
    a1: 5.0
    # State feedback gain a2 of v = -a1 x1 - a2 x2 + u [1/s] (Eq. 4, Section 7).
    # rule: finite and > 0 (A = [[0, 1], [-a1, -a2]] is Hurwitz iff a1 > 0 and a2 > 0;
    # Eq. 4)
    a2: 2.0
    # Timed live changes of the run, each 'T: name=value[, name=value ...]', e.g.
    # '5.0: mode=dsmc_ltro' or '12.0: h1=3.0, dsmc.k=[10.0, 2.0, 0.1]'; applied at the
    # first step whose stamp reaches T (ndsmc_core.schedule).
    # rule: entries in non-decreasing T >= 0, each naming live parameters of the
    # controller or the neural observer with values valid at that point of the run
    # schedule: ['5.0: mode=dsmc_ltro', '10.0: mode=smc', '12.0: h1=3.0']
