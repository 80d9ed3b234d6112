"""The test tiers of tests/conftest.py: one tier per test by rule, no node process outside
the graph tiers, and the real-time stage's count of judged tests, which fails a run in
which real-time tests ran and none was judged; the stages of make test: the tests that
share a module fixture on one worker, and those of a real-time run serially.

The summary is checked on an inner pytest session (a subprocess with this suite's
conftest as its plugin) over real-time tests made up here, whose bags say whether the
machine kept up.
"""

import os
import subprocess
import sys
import textwrap

import pytest

import conftest
import rosgraph

INNER = '''
import json
import graph_util


def _bag(path, misses):
    path.mkdir(parents=True, exist_ok=True)
    (path / 'metrics.json').write_text(json.dumps(dict(deadline_misses=misses,
                                                       samples=1000)))
    return path

{tests}
'''
OVERLOADED = '''
@graph_util.real_time(attempts=2)
def test_{name}(tmp_path):
    with graph_util.judged_in_real_time(_bag(tmp_path / 'bag', 900)):
        assert False, 'missed in an overloaded run'
'''
JUDGED = '''
@graph_util.real_time(attempts=2)
def test_{name}(tmp_path):
    with graph_util.judged_in_real_time(_bag(tmp_path / 'bag', 10)):
        pass
'''


def _tests(*tests):
    body = '\n'.join(t.format(name=n) for n, t in tests)
    return textwrap.dedent(INNER.replace('{tests}', body))


def _inner(tmp_path, src):
    """An inner pytest session over ``src``: its exit code and output."""
    (tmp_path / 'test_inner.py').write_text(src)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(conftest.TESTS), os.environ.get('PYTHONPATH', '')]))
    res = subprocess.run([sys.executable, '-m', 'pytest', '-p', 'conftest', '-q',
                          '-p', 'no:cacheprovider', '--rootdir', str(tmp_path),
                          str(tmp_path / 'test_inner.py')],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    return res.returncode, res.stdout + res.stderr


def test_every_test_has_exactly_one_tier(request):
    tiers = [m.name for m in request.node.iter_markers() if m.name in conftest.TIERS]
    assert tiers == ['core']
    assert request.node.ndsmc_tier == 'core'


def test_a_node_process_outside_the_graph_tiers_fails_naming_the_rule(request):
    with pytest.raises(RuntimeError) as err:
        rosgraph.ros_env(1)
    assert request.node.nodeid in str(err.value)
    assert 'pytestmark = pytest.mark.graph' in str(err.value)


def test_real_time_stage_counts_judged_and_unjudged_tests(tmp_path):
    rc, out = _inner(tmp_path, _tests(('kept_up', JUDGED), ('overloaded', OVERLOADED)))
    assert rc == 0, out
    assert '1 judged, 1 not judged (every run overloaded)' in out
    assert 'not judged: test_inner.py::test_overloaded' in out


def test_a_run_whose_real_time_tests_were_none_judged_fails(tmp_path):
    rc, out = _inner(tmp_path, _tests(('overloaded', OVERLOADED),
                                      ('also_overloaded', OVERLOADED)))
    assert rc == 1, out
    assert '0 judged, 2 not judged' in out
    assert 'no real-time test was judged' in out
    assert '2 skipped' in out                 # each reported as skipped, not as passed


def test_a_run_without_real_time_tests_says_nothing_of_them(tmp_path):
    rc, out = _inner(tmp_path, 'def test_plain():\n    pass\n')
    assert rc == 0, out
    assert 'real-time tests' not in out


STAGES = '''
import pytest

pytestmark = pytest.mark.graph


@pytest.fixture(scope='module')
def real_time_run():
    return 'made once'


@pytest.fixture(scope='module')
def lockstep_run():
    return 'made once'


@pytest.fixture
def per_test():
    return 'made for each test'


def _marks(request):
    return {m.name: m.args for m in request.node.iter_markers()}


@graph_util.real_time(attempts=1)
def test_real_time(real_time_run, request, tmp_path):
    with graph_util.judged_in_real_time(_bag(tmp_path / 'bag', 10)):
        assert 'serial' in _marks(request)


def test_sharing_the_real_time_run(real_time_run, request):
    m = _marks(request)
    assert 'serial' in m and m['xdist_group'] == ('test_inner::real_time_run',)


def test_sharing_a_lockstep_run(lockstep_run, per_test, request):
    m = _marks(request)
    assert 'serial' not in m and m['xdist_group'] == ('test_inner::lockstep_run',)


def test_on_its_own(per_test, request):
    m = _marks(request)
    assert 'serial' not in m and 'xdist_group' not in m
'''


def test_stages_group_shared_fixtures_and_run_real_time_runs_serially(tmp_path):
    rc, out = _inner(tmp_path, _tests() + STAGES)
    assert rc == 0, out
    assert '4 passed' in out
