"""The committed reference bags (bags/reference/<mode>/) still match what the current
code records.

The committed bags are complete recorded runs. :func:`assert_records_the_reference_bag`
compares one with a fresh 10 s lockstep run of the real graph (scripts/run_loop.sh with
the paper's exact configuration, config/variants/paper.yaml; real nodes over DDS, the
project's recorder): tests/test_graph_loop.py makes those runs once per mode, checks
them against the paper's thresholds and ``ndsmc-sim``, and calls it. Both bags are read
back through the analysis package's reader: the same topics with the same types and
layouts, the same message counts, and every recorded value equal to 1e-9 (lockstep is
deterministic). Wall-clock fields of /plant/timing are not compared; their stamps are.
When this fails after an intended change, regenerate the bags with
scripts/make_reference_bags.sh and commit them with that change.
"""

import pathlib

import numpy as np
import pytest
from ndsmc_analysis.signals import read_run
from ndsmc_core import topics
from ndsmc_core.params import MODES

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = pathlib.Path(__file__).resolve().parents[1]
REFERENCE = ROOT / 'bags' / 'reference'
# Columns of /plant/timing that are wall-clock readings, different in every run.
WALL_CLOCK = {'state_pub_wall', 'command_arrival_wall'}


@pytest.mark.parametrize('mode', MODES)
def test_reference_bag_is_a_complete_recorded_run(mode):
    ref = read_run(REFERENCE / mode)
    assert ref.mode == mode
    assert ref.custom_data.get('timing') == 'lockstep'
    assert ref.steps == 1000
    for lay in (topics.STATE, topics.UNCERTAINTY, topics.ESTIMATE, topics.WEIGHTS,
                topics.COMMAND, topics.PLANT_TIMING):
        assert ref.topics[lay.topic].count == 1000, lay.topic
        assert ref.topics[lay.topic].layout == lay
    assert ref.topics[topics.INTERNALS.topic].layout == topics.internals_layout(mode)
    assert not ref.warnings, ref.warnings


def assert_records_the_reference_bag(bag: pathlib.Path, mode: str) -> None:
    """Assert that the lockstep run ``bag`` holds what the committed bag of ``mode`` holds."""
    new = read_run(bag)
    ref = read_run(REFERENCE / mode)

    ndsmc_topics = {t for t in ref.topics}
    assert {t for t in new.topics} == ndsmc_topics
    assert {t: ty for t, (ty, _) in new.other_topics.items() if t == '/clock'} == \
        {t: ty for t, (ty, _) in ref.other_topics.items() if t == '/clock'}
    for name in sorted(ndsmc_topics):
        r, n = ref.topics[name], new.topics[name]
        assert n.layout == r.layout, name
        assert n.msgtype == r.msgtype, name
        assert n.count == r.count, (name, n.count, r.count)
        keep = [i for i, f in enumerate(r.layout.fields) if f not in WALL_CLOCK]
        np.testing.assert_allclose(n.rows[:, keep], r.rows[:, keep], rtol=0, atol=1e-9,
                                   err_msg=name)
