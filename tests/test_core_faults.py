"""The recovery rules of the nodes, offline (ndsmc_core.faults): a driver stall and a
respawned observer. Each case is shown to lose the loop without the rule, so the test
can fail."""

import math

import pytest
from ndsmc_core import faults, inputs, params

DSMC = params.controller_params({'mode': 'dsmc'})


def _tail(duration, tail, **kw):
    return faults.tail_max(faults.run(duration, controller=DSMC, **kw), duration - tail,
                           duration)


def test_no_fault_is_the_closed_loop():
    """Without faults the emulation is ClosedLoop step for step (same y to 1e-12)."""
    from ndsmc_core import loop
    import numpy as np
    ref = loop.build(controller=DSMC).run(5.0)
    got = faults.run(5.0, controller=DSMC)
    np.testing.assert_allclose(got['x1'], ref['x1'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got['v'], ref['v'], rtol=0, atol=1e-12)


@pytest.mark.parametrize('t_stall', [0.3, 0.6, 1.0])
def test_a_driver_stall_is_a_restart_and_the_loop_converges(t_stall):
    """A 0.3 s stall in the transient: one Euler step over it loses the loop (seen at
    these three times), the max_interval_s restart keeps it (|y| < 0.01 at the end)."""
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.3)], recover=False) == math.inf
    assert _tail(12.0, 3.0, stalls=[(t_stall, 0.3)]) < 0.01


def test_a_respawned_observer_starts_at_the_measurement():
    """Controller dead from t = 4 s for 2 s, then the observer from t = 9 s for 2 s (the
    controller's watchdog holds v = 0): back from xhat0 it loses the loop (one of the 4
    such cases of 60 in scripts/recovery_study.py), from the measured state it
    converges."""
    outage = [('controller', 4.0, 2.0), ('neural_observer', 9.0, 2.0)]
    assert _tail(30.0, 4.0, outages=outage, recover=False) == math.inf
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
