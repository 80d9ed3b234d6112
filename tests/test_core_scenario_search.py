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
Re-convergence is not searched as an invariant: the table shows the classes where a
share of runs does not re-converge within the run.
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
