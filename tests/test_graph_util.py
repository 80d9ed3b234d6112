"""The real-time verdict of the graph tests (graph_util.real_time): ROS-free.

A miss in a run that was real time fails; only a miss in an overloaded run (more than
half of its periods late, from the run's metrics.json) is answered with another run, and
a test whose every run was overloaded is reported as skipped, never as passed.
"""

import json

import pytest

import graph_util


def _bag(path, misses, samples=1000):
    path.mkdir(parents=True, exist_ok=True)
    (path / 'metrics.json').write_text(json.dumps({'deadline_misses': misses,
                                                   'samples': samples}))
    return path


@pytest.mark.parametrize('misses, overloaded', [(0, False), (100, False), (500, False),
                                                (501, True), (870, True)])
def test_overloaded_is_more_than_half_of_the_periods_late(tmp_path, misses, overloaded):
    why = graph_util.overloaded(_bag(tmp_path, misses))
    assert (why is not None) == overloaded
    if overloaded:
        assert f'{misses} of 1000 periods' in why


def test_a_miss_in_a_real_time_run_stays_a_failure(tmp_path):
    bag = _bag(tmp_path, 40)
    with pytest.raises(AssertionError, match='median'):
        with graph_util.judged_in_real_time(bag):
            assert False, 'median 0.02'


def test_a_miss_in_an_overloaded_run_is_raised_as_overloaded(tmp_path):
    bag = _bag(tmp_path, 900)
    with pytest.raises(graph_util.Overloaded, match='900 of 1000 periods.*median 0.02'):
        with graph_util.judged_in_real_time(bag):
            assert False, 'median 0.02'
    with graph_util.judged_in_real_time(bag):      # converged although overloaded: passes
        pass


def test_real_time_runs_again_after_an_overloaded_run_and_judges_the_next(tmp_path):
    runs = []

    @graph_util.real_time(attempts=2)
    def scenario(tmp_path):
        runs.append(tmp_path)
        bag = _bag(tmp_path / 'bag', 900 if len(runs) == 1 else 10)
        with graph_util.judged_in_real_time(bag):
            assert len(runs) == 2, 'first run missed'
        return 'judged'

    assert scenario(tmp_path=tmp_path) == 'judged'
    assert runs == [tmp_path, tmp_path / 'rerun1']


def test_real_time_fails_on_a_miss_in_a_real_time_run_after_an_overloaded_one(tmp_path):
    runs = []

    @graph_util.real_time(attempts=3)
    def scenario(tmp_path):
        runs.append(tmp_path)
        bag = _bag(tmp_path / 'bag', 900 if len(runs) == 1 else 10)
        with graph_util.judged_in_real_time(bag):
            assert False, 'missed'

    with pytest.raises(AssertionError, match='missed'):
        scenario(tmp_path=tmp_path)
    assert len(runs) == 2            # the third attempt is not made after a real miss


def test_real_time_reports_every_run_overloaded_as_skipped_with_the_figures(tmp_path):
    calls = []

    @graph_util.real_time(attempts=2)
    def scenario(tmp_path):
        calls.append(tmp_path)
        with graph_util.judged_in_real_time(_bag(tmp_path / 'bag', 800 + len(calls))):
            assert False, 'missed'

    with pytest.raises(pytest.skip.Exception) as skipped:
        scenario(tmp_path=tmp_path)
    assert len(calls) == 2
    assert '801 of 1000' in str(skipped.value) and '802 of 1000' in str(skipped.value)


def test_wiring_failures_are_never_excused(tmp_path):
    @graph_util.real_time(attempts=2)
    def scenario(tmp_path):
        _bag(tmp_path / 'bag', 999)
        assert False, 'the watchdog did not trip'      # outside judged_in_real_time

    with pytest.raises(AssertionError, match='watchdog'):
        scenario(tmp_path=tmp_path)
