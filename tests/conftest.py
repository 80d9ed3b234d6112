import pathlib
import signal
import sys

import pytest

TESTS = pathlib.Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# The graph tests end open-ended runs with SIGINT, as Ctrl-C does. A suite started as a
# background job of a non-interactive shell (`make test &`) inherits SIGINT ignored, the
# nodes and run_loop.sh would inherit that too, and bash cannot trap a signal ignored on
# entry: every such run would hang until its timeout. A handler here (reset to the
# default at exec) gives the children the disposition they have under a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def ros_domain():
    """A ROS domain id of this test's own (see rosgraph.domain_id)."""
    import rosgraph
    with rosgraph.domain_id() as did:
        yield did


# ---------------------------------------------------------------------------------------
# Tiers, assigned by rule (README "Tests"). Each test gets exactly one tier marker:
#   realtime  a wall-clock run of the node graph, judged by graph_util.real_time
#             (marked `graph` too)
#   graph     real nodes in separate processes over DDS (the module is marked `graph`)
#   tools     the repository's own checks (lint, packaging)
#   ros       rclpy in the test's own process (it asks for the `ros_domain` fixture)
#   core      everything else: the library, the CLIs without ROS, synthetic bags
# `make test-fast` runs core and ros; `make test` runs every tier.
TIERS = ('core', 'ros', 'graph', 'realtime', 'tools')
TOOLS_MODULES = {'test_lint', 'test_packaging'}
PROCESS_TIERS = {'graph', 'realtime'}


def tier_of(item) -> str:
    if getattr(getattr(item, 'function', None), 'ndsmc_real_time', False):
        return 'realtime'
    if item.get_closest_marker('graph'):
        return 'graph'
    if item.module.__name__ in TOOLS_MODULES:
        return 'tools'
    if 'ros_domain' in item.fixturenames:
        return 'ros'
    return 'core'


def pytest_configure(config):
    for name in TIERS[:2] + TIERS[3:]:     # `graph` is registered in pytest.ini
        config.addinivalue_line('markers', f'{name}: a test of the {name} tier (conftest.py)')
    config.addinivalue_line('markers', 'serial: run one at a time, with nothing beside it '
                            'but idle-priority work (conftest.py, stages)')


# ---------------------------------------------------------------------------------------
# Stages (scripts/test_stages.sh, what `make test` runs): the `serial` tests one at a
# time, and beside them the core and tools tiers on one worker per core at idle priority
# (they take only the CPU the real-time runs leave); then the ros and graph tiers on two
# workers per core, since a graph test mostly waits on its node processes and on DDS.
#   shared    the tests that take a module-scoped fixture of their module share one
#             worker (xdist_group: the fixture's runs are made once, not once per worker)
#   serial    a real-time test, and every test that shares a fixture with one (its runs
#             are real-time runs): they need the CPU when they ask for it
def shared_fixture(item):
    """``module::fixture`` for the module-scoped fixture of its own module that the test
    takes, or None."""
    for name in item.fixturenames:
        defs = item._fixtureinfo.name2fixturedefs.get(name, ())
        if defs and defs[-1].scope == 'module' and \
                getattr(defs[-1].func, '__module__', None) == item.module.__name__:
            return f'{item.module.__name__}::{name}'
    return None


def pytest_collection_modifyitems(config, items):
    groups = {}
    for item in items:
        item.ndsmc_tier = tier_of(item)
        item.add_marker(item.ndsmc_tier)
        if item.ndsmc_tier == 'realtime':       # a real-time test is a graph test too
            item.add_marker('graph')
        group = shared_fixture(item)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))
            groups.setdefault(group, []).append(item)
    real_time_groups = {g for g, its in groups.items()
                        if any(i.ndsmc_tier == 'realtime' for i in its)}
    for item in items:
        if item.ndsmc_tier == 'realtime' or shared_fixture(item) in real_time_groups:
            item.add_marker('serial')


@pytest.fixture(autouse=True)
def _processes_only_in_the_process_tiers(request):
    """A test outside the graph and realtime tiers that starts a node process (asks
    rosgraph.ros_env for its environment) fails, naming the rule: its module must be
    marked `graph`, so that `make test-fast` never starts the node graph."""
    import rosgraph
    rosgraph.PROCESSES_FOR = (None if getattr(request.node, 'ndsmc_tier', 'graph')
                              in PROCESS_TIERS else request.node.nodeid)
    yield
    rosgraph.PROCESSES_FOR = None


_REAL_TIME = {'judged': [], 'not judged': []}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if getattr(item, 'ndsmc_tier', None) != 'realtime' or rep.when != 'call':
        return
    import graph_util
    skipped_unjudged = rep.skipped and graph_util.NOT_JUDGED in str(rep.longrepr)
    _REAL_TIME['not judged' if skipped_unjudged else 'judged'].append(item.nodeid)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    judged, unjudged = _REAL_TIME['judged'], _REAL_TIME['not judged']
    if not judged and not unjudged:
        return
    tr = terminalreporter
    tr.section('real-time tests')
    tr.write_line(f'{len(judged)} judged, {len(unjudged)} not judged (every run overloaded)')
    for nodeid in unjudged:
        tr.write_line(f'  not judged: {nodeid}')
    if not judged:
        tr.write_line('FAILED: no real-time test was judged: this run says nothing about '
                      'convergence in real time', red=True)


def pytest_sessionfinish(session, exitstatus):
    if _REAL_TIME['not judged'] and not _REAL_TIME['judged']:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
