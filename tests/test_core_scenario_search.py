"""Hypothesis searches the fault space for a scenario that breaks one of the loop's invariants.

docs/scenarios.md's recovery table draws each fault class's parameters uniformly by seed
(a distribution). This searches the same space (``scenario.fault_classes``), together with
the law, when the fault comes, the timing model and its seed, for a run of the nodes'
own runners on the simulated graph with a non-finite value in any message, |v| above
v_max, or a node that stopped answering, and prints such a run as a scenario file to
replay with ``ndsmc-sim --scenario``.

The suite tries ``EXAMPLES`` scenarios per fault class, the same ones every run
(derandomized), and reports a failing one as found. The search at the table's 1000 per
class also shrinks what it finds to a small scenario (minutes per failure: each example
is a 12 s run):
``NDSMC_SEARCH_EXAMPLES=1000 bash scripts/test.sh tests/test_core_scenario_search.py``.
The fourth invariant is re-convergence: a loop that had converged (|y| within
``simgraph.CONVERGED_Y``, 0.02, over the second before the fault) is back within it at
most ``RECOVERY_S`` after the fault ends, and stays there to the end. It is judged for
DSMC and DSMC-LTRO, where the run leaves at least ``RECOVERY_S`` + 1 s after the fault's
end, and held against the same scenario without the fault: a timing model under which
the loop does not stay converged without any fault is not the fault's doing, so such a
run makes no claim (the fault-free run is made only when the faulted one did not recover
in time). SMC is not judged: it loses the loop at a few milliseconds of latency without
the echo (docs/robustness.md), and where it barely holds, a fault's kick can leave it
chattering beyond 0.02 for longer than the run (seen: 8.8 s after a 0.8 s observer
stall at 8-9 ms).
"""

import os

from hypothesis import given, note, Phase, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from ndsmc_core import params, scenario, simgraph

SEARCH = os.environ.get('NDSMC_SEARCH_EXAMPLES')
EXAMPLES = int(SEARCH or 4)
PHASES = [Phase.explicit, Phase.generate] + ([Phase.shrink] if SEARCH else [])
DURATION = 12.0
#: Re-convergence after a fault's end at most this long [s] (docs/scenarios.md: the
#: recovery table's longest was 3.6 s; drawn at random from this search's space, the
#: 119 judged runs of 360 came back within 2.9 s).
RECOVERY_S = 5.0
#: The laws whose re-convergence is judged.
JUDGED_MODES = ('dsmc', 'dsmc_ltro')
CLASSES = sorted(scenario.fault_classes(0.0))


class _Draws:
    """random.Random's ``uniform``, ``choice`` and ``randint`` as hypothesis draws."""

    def __init__(self, data):
        self.data = data

    def uniform(self, lo, hi):
        return self.data.draw(st.floats(lo, hi))

    def choice(self, seq):
        return self.data.draw(st.sampled_from(list(seq)))

    def randint(self, lo, hi):
        return self.data.draw(st.integers(lo, hi))


@pytest.mark.parametrize('name', CLASSES)
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          phases=PHASES)
@given(mode=st.sampled_from(params.MODES),
       at=st.floats(0.5, 6.0), seed=st.integers(0, 2 ** 31 - 1),
       jitter=st.floats(0.0, 0.004), latency_lo=st.floats(0.0, 0.01),
       latency_width=st.floats(0.0, 0.01), late_p=st.floats(0.0, 0.1),
       echo=st.booleans(), data=st.data())
def test_no_scenario_breaks_the_invariants(name, mode, at, seed, jitter, latency_lo,
                                           latency_width, late_p, echo, data):
    raw = {'mode': mode, 'duration': DURATION, 'seed': seed,
           'timing': {'sample_jitter_s': jitter,
                      'command_latency_s': [latency_lo, latency_lo + latency_width],
                      'late': {'p': late_p, 'extra_s': [0.02, 0.06]}, 'echo': echo},
           'faults': [scenario.fault_classes(at)[name][1](_Draws(data))]}
    note('scenario (' + name + '):\n' + yaml.safe_dump(raw, sort_keys=False))
    sc = scenario.parse(raw)
    ctrl = params.ControllerParams(mode=mode)
    res = simgraph.run_scenario(sc, controller=ctrl)
    m = simgraph.summarise(res, sc, ctrl.v_max)
    assert m['finite'], 'a non-finite state or held command'
    for what in ('command', 'estimate'):
        assert np.all(np.isfinite(res[what])), f'a non-finite value in a published {what}'
    assert m['v_within_limit'], f'|v| = {m["v_max_abs"]} > v_max = {ctrl.v_max}'
    cmd = res['command']
    assert cmd.size and cmd[-1, 0] > DURATION - 0.2, 'commands stopped: a node is stuck'
    est = res['estimate']
    assert est.size and est[-1, 0] > DURATION - 0.2, 'estimates stopped: a node is stuck'
    _assert_reconverges(raw, res, m, ctrl)


def _assert_reconverges(raw, res, m, ctrl):
    """Assert re-convergence within RECOVERY_S of the fault's end where it is judged."""
    (row,) = m['faults']
    check_from = row['end'] + RECOVERY_S
    t, y = res['samples']['t'], np.abs(res['samples']['x1'])
    before = (t >= row['at'] - 1.0) & (t < row['at'])
    if (ctrl.mode not in JUDGED_MODES or check_from > DURATION - 1.0
            or not before.any() or y[before].max() > simgraph.CONVERGED_Y):
        return          # not judged: SMC, too little run left, or not converged before
    if row['recovery_s'] is not None and row['recovery_s'] <= RECOVERY_S:
        return
    clean = scenario.parse(dict(raw, faults=[]))
    s = simgraph.run_scenario(clean, controller=ctrl)['samples']
    late = s['t'] >= check_from
    if np.abs(s['x1'][late]).max() > simgraph.CONVERGED_Y:
        note(f'without the fault |y| exceeds {simgraph.CONVERGED_Y} after '
             f'{check_from:.2f} s too: this timing does not hold the loop; not judged')
        return
    raise AssertionError(
        f"no re-convergence within {RECOVERY_S} s of the fault's end at {row['end']:.2f} s "
        f"(recovery_s {row['recovery_s']}), while the same run without the fault stays "
        f'within {simgraph.CONVERGED_Y} from {check_from:.2f} s')
