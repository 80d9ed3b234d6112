"""The recovery rules of the nodes, offline (ndsmc_core.faults): a driver stall, a
respawned observer, and jittered samples with late commands. Each case is shown to lose
the loop without the rule (or the bound), so the test can fail. Measured on the paper's
observer configuration (config/variants/paper.yaml), which these rules were built for;
the default observer survives most of these cases even without them.

``faults.run`` is the nodes' own runners on the simulated graph (ndsmc_core.simgraph).
A lost loop stays bounded there (the observer's ``estimate_limit`` restart), far off:
LOST is a tail max |y| a hundred times the bound of a converged run.
"""

import dataclasses
import math

import pytest
from ndsmc_core import faults, inputs, params

DSMC = params.controller_params({'mode': 'dsmc'})
LOST = 1.0
PAPER = params.paper_params('neural_observer', params.ObserverParams())


def _tail(duration, tail, observer=PAPER, **kw):
    return faults.tail_max(faults.run(duration, controller=DSMC, observer=observer, **kw),
                           duration - tail, duration)


def test_no_fault_is_the_closed_loop():
    """Without faults the emulation is ClosedLoop step for step, to 1e-9.

    The emulation is the nodes' runners on the simulated graph, whose plant integrates
    each measured interval t_k - t_{k-1} (one RK4 step), which differs from ClosedLoop's
    dt in the last bit; the chaotic plant takes that to 1e-11 in 5 s. (The lockstep
    simulated graph, whose plant steps by dt, is bit-identical: test_core_runners.)
    """
    from ndsmc_core import loop
    import numpy as np
    ref = loop.build(controller=DSMC).run(5.0)
    got = faults.run(5.0, controller=DSMC)
    np.testing.assert_allclose(got['x1'], ref['x1'], rtol=0, atol=1e-9)
    ref = loop.build(observer=PAPER, controller=DSMC).run(5.0)
    got = faults.run(5.0, observer=PAPER, controller=DSMC)
    np.testing.assert_allclose(got['x1'], ref['x1'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got['v'], ref['v'], rtol=0, atol=1e-9)


NO_BOUND = dataclasses.replace(PAPER, ghat_ddot_max=0.0)


@pytest.mark.parametrize('t_stall', [0.3, 0.6, 1.0])
def test_a_driver_stall_is_a_restart_and_the_loop_converges(t_stall):
    """A 0.3 s stall in the transient without the ghat'' bound: one Euler step over it
    loses the loop (seen at these three times), the max_interval_s restart keeps it
    (|y| < 0.01 at the end)."""
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.3)], recover=False,
                 observer=NO_BOUND) > LOST
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.3)], observer=NO_BOUND) < 0.01


@pytest.mark.parametrize('t_stall', [0.3, 0.9, 1.3])
def test_a_long_stall_needs_the_restart_with_the_default_bound(t_stall):
    """With the default bound on ghat'' a 0.3 s stall is survived even without the
    restart, a 0.5 s one is not (seen at these three times): the restart keeps it."""
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.5)], recover=False) > LOST
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.5)]) < 0.01


def test_a_respawned_observer_starts_at_the_measurement():
    """Controller dead from t = 4 s for 2 s, then the observer from t = 9 s for 2 s (the
    controller's watchdog holds v = 0), without the ghat'' bound: back from xhat0 it
    loses the loop (one of the 4 such cases of 60 in scripts/recovery_study.py), from
    the measured state it converges; so it does with the defaults."""
    outage = [('controller', 4.0, 2.0), ('neural_observer', 9.0, 2.0)]
    assert _tail(30.0, 4.0, outages=outage, recover=False, observer=NO_BOUND) > LOST
    assert _tail(30.0, 4.0, outages=outage, observer=NO_BOUND) < 0.01
    assert _tail(30.0, 4.0, outages=outage) < 0.01


def test_joins_late_counts_from_t0():
    rule = inputs.IntervalRule(0.05)
    assert not rule.joins_late(0.0) and not rule.joins_late(0.05)
    assert rule.joins_late(0.06) and rule.joins_late(-1.0) and rule.joins_late(1e9)
    assert rule.joins == 3 and rule.resets == 0


def test_bad_fault_specs_are_refused_by_name():
    with pytest.raises(ValueError, match="outage of 'plant'"):
        faults.run(1.0, outages=[('plant', 0.5, 0.1)])
    with pytest.raises(ValueError, match='stall of -1'):
        faults.run(1.0, stalls=[(0.5, -1)])


def test_no_jitter_no_latency_is_the_closed_loop():
    """Samples on the grid and commands applied at once: ClosedLoop again, up to the
    plant's sub-steps (1 ms RK4 against one 10 ms RK4 step per period)."""
    from ndsmc_core import loop
    import numpy as np
    ref = loop.build(controller=DSMC).run(10.0)
    got = faults.jittered(10.0, 0, jitter_s=0.0, latency_s=(0.0, 0.0), late_p=0.0,
                          controller=DSMC)
    np.testing.assert_allclose(got['t'], ref['t'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got['x1'], ref['x1'], rtol=0, atol=1e-4)
    assert faults.tail_max(got, 5.0, 10.0) < 0.01


def _jittered_lost(observer, seeds):
    return [s for s in seeds
            if not faults.tail_max(faults.jittered(10.0, s, latency_s=(0.002, 0.008),
                                                   observer=observer, controller=DSMC),
                                   5.0, 10.0) < 0.05]


def test_jittered_samples_keep_dsmc_with_the_default_ghat_ddot_bound():
    """+-3 ms sampling jitter and 2-8 ms command latency (2 % of commands 5-25 ms later):
    the one-step difference W'' turns the jitter into spikes of ghat'' that DSMC divides
    by k3; without the bound the loop is lost in about one run of five (seen: 10 of the
    first 30 seeds), with the default bound in none of 100."""
    default = PAPER
    assert default.ghat_ddot_max == params.ObserverParams().ghat_ddot_max > 0
    off = _jittered_lost(NO_BOUND, range(30))
    assert len(off) >= 5, off
    assert _jittered_lost(default, range(100)) == []


def test_bad_jitter_specs_are_refused_by_name():
    with pytest.raises(ValueError, match='latency_s'):
        faults.jittered(1.0, 0, latency_s=(0.005, 0.001))
    with pytest.raises(ValueError, match='jitter_s'):
        faults.jittered(1.0, 0, jitter_s=-0.001)
    with pytest.raises(ValueError, match='dt / 2'):
        faults.jittered(1.0, 0, jitter_s=0.005)
    with pytest.raises(ValueError, match='late_p'):
        faults.jittered(1.0, 0, late_p=1.5)


def test_the_mean_input_enters_the_prediction_only():
    """``v_mean`` replaces v in the Euler prediction; x' and v' keep ``v_prev``."""
    from ndsmc_core.observer import NeuralObserver

    def two_steps(v_prev, v_mean):
        obs = NeuralObserver(params.ObserverParams(), params.CommonParams())
        obs.step(0.0, (-1.0, 3.0), None)
        obs.step(0.01, (-0.97, 2.99), 4.0)
        return obs.step(0.02, (-0.94, 2.97), v_prev, v_mean)

    plain = two_steps(5.0, None)
    same = two_steps(5.0, 5.0)                              # the mean of a held input
    for a, b in zip(same.to_message(0.02), plain.to_message(0.02)):
        assert a == b
    mixed, other = two_steps(5.0, 2.0), two_steps(2.0, None)
    assert list(mixed.xhat) == list(other.xhat)
    assert list(mixed.ghat_ddot) != list(other.ghat_ddot)  # v' from v_prev = 5, not 2
    with pytest.raises(faults.NonFiniteError, match='v_mean'):
        two_steps(5.0, float('nan'))


def test_without_latency_every_echo_is_the_plain_loop():
    """Commands applied at their own sample: the plant held each one over a whole
    interval, so what the echo says is the command computed at the previous sample."""
    import numpy as np
    runs = [faults.jittered(3.0, 0, jitter_s=0.002, latency_s=(0.0, 0.0), late_p=0.0,
                            echo=echo, controller=DSMC) for echo in ('off', 'held', 'piecewise')]
    for other in runs[1:]:
        np.testing.assert_allclose(other['x1'], runs[0]['x1'], rtol=0, atol=1e-9)


def _converged(echo, seeds, observer):
    return sum(faults.tail_max(faults.jittered(15.0, s, latency_s=(0.005, 0.020),
                                               late_p=0.0, echo=echo, observer=observer,
                                               controller=DSMC), 10.0, 15.0) <= 0.02
               for s in seeds)


def test_the_piecewise_echo_keeps_the_tight_observer_at_5_to_20_ms():
    """The measured-start design (eta 15, rho 10) with commands 5-20 ms late: lost when
    it integrates the previous command (0 of 10 seeds converged here), held by the
    mean of what the plant held over each interval (docs/latency.md: 100 seeds)."""
    design = params.ObserverParams(start='measured', eta=15.0, rho=10.0)
    assert _converged('off', range(10), design) <= 2
    assert _converged('piecewise', range(10), design) == 10


def test_a_bad_echo_is_refused_by_name():
    with pytest.raises(ValueError, match="echo = 'yes'"):
        faults.jittered(1.0, 0, echo='yes')


@pytest.mark.parametrize('tau', [0.006, 0.013])
def test_the_assumed_echo_at_the_true_pure_delay_is_the_piecewise_echo(tau):
    """Every command arriving exactly tau after its sample: assuming that latency gives
    the observer the input the piecewise echo reports (tau > dt: two commands in flight)."""
    import numpy as np
    runs = [faults.jittered(3.0, 0, jitter_s=0.0, latency_s=(tau, tau), late_p=0.0,
                            echo=echo, assumed_latency_s=tau, controller=DSMC)
            for echo in ('piecewise', 'assumed')]
    np.testing.assert_allclose(runs[1]['x1'], runs[0]['x1'], rtol=0, atol=1e-9)
    off = faults.jittered(3.0, 0, jitter_s=0.0, latency_s=(tau, tau), late_p=0.0,
                          controller=DSMC)
    assert np.abs(off['x1'] - runs[0]['x1']).max() > 1e-6     # and that is not 'off'


def test_the_assumed_echo_at_the_mid_latency_keeps_the_tight_observer_at_5_to_20_ms():
    """Without an echo, the design lost at 5-20 ms (see above) converges when the observer
    assumes each command arrives 12.5 ms (the band's mid) after its sample."""
    design = params.ObserverParams(start='measured', eta=15.0, rho=10.0)
    assert sum(faults.tail_max(faults.jittered(
        15.0, s, latency_s=(0.005, 0.020), late_p=0.0, echo='assumed',
        assumed_latency_s=0.0125, observer=design, controller=DSMC), 10.0, 15.0) <= 0.02
        for s in range(10)) == 10


def test_a_bad_assumed_latency_is_refused_by_name():
    for bad in (-0.001, float('inf'), float('nan')):
        with pytest.raises(ValueError, match='assumed_latency_s = .*finite latency >= 0'):
            faults.jittered(1.0, 0, echo='assumed', assumed_latency_s=bad)
