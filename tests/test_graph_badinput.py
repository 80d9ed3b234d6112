"""Bad input during a running real-time loop, on the real nodes over DDS (issue 10).

The decisions are tested directly in tests/test_core_inputs.py; these tests prove the
wiring on the running graph (scripts/run_loop.sh, real plant_sim / neural_observer /
controller processes, recorded into a bag that is read back here with rosbags):

- A second process (tests/bad_input_publisher.py, node ``bad_input``) publishes every
  bad-input class of the issue on /plant/state and /observer/estimate: empty, short, too
  long, wrong label, NaN, Inf, finite absurd ``[1.0, 1e300, -1e300]``, a stamp going
  backwards, a stamp of 1e12; it is a second publisher too. No node dies, every value
  the nodes publish is finite and within its limit, the drop counters on /diagnostics
  equal what was sent (per reason, per node), both nodes report the second publisher
  with both names.
- The same run then stops the observer (SIGSTOP) for 1.2 s: the controller's watchdog
  publishes the safe command on its own timer, stamped with the newest states, and when
  the observer resumes the loop converges again (|y| as tests/test_graph_loop.py judges
  wall-clock runs, from 3 s after the stall). The run is open-ended (``--duration 0``)
  and ends with Ctrl-C 9 s after the stall, so that the judged window does not depend
  on how long the bad-input publisher took to start.
- A driver restarting its clock (tests/hardware_standin.py --restart-clock-at): the
  observer and the controller each re-synchronise exactly once and the loop converges
  again on the new clock.

The bags are read with rosbags directly (not through ndsmc-analyze, whose analysis of
bags holding malformed messages is tested on its own). The first run's exit status is
asserted (0: every node stopped cleanly and its bag, bad messages and all, was analysed).
"""

import math
import re
import signal
import time

import numpy as np
import pytest

import bad_input_publisher as bip
import graph_util
import rosgraph
from ndsmc_core import params, topics

pytestmark = [pytest.mark.graph, pytest.mark.slow]

REPEAT = 3
STALL_S = 1.2
#: The run goes on this long (wall s) after the observer's stall, and its convergence is
#: judged from RECOVER_S after the stall on: the stall kicks |y| up to about 0.8, and the
#: loop is back within the bounds about 2 s later. The stall comes when the bad-input
#: publisher is done, which on a loaded machine was seen at t = 10 s of the plant: a run
#: of fixed length judged over its second half then judged the recovery itself.
AFTER_S = 9.0
RECOVER_S = 3.0
LIMITS = {'controller': params.node_settings('controller'),
          'neural_observer': params.node_settings('neural_observer')}


def _read_bag(bag):
    """topic -> list of (label or None, data list) / DiagnosticStatus lists."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for con, _ts, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)
            if con.topic == '/diagnostics':
                out.setdefault('/diagnostics', []).extend(msg.status)
            elif con.msgtype == 'std_msgs/msg/Float64MultiArray':
                label = msg.layout.dim[0].label if msg.layout.dim else None
                out.setdefault(con.topic, []).append((label, [float(v) for v in msg.data]))
    return out


def _real(msgs, layout):
    """The messages a node published: labelled with the layout (the injected ones are
    unlabelled or wrongly labelled)."""
    rows = [d for label, d in msgs if label == layout.label]
    assert rows and all(len(d) == layout.size for d in rows)
    return np.array(rows)


def _diagnostics(statuses, node):
    """Each /diagnostics status of ``node`` as a dict, in recording order."""
    return [{kv.key: kv.value for kv in s.values} for s in statuses
            if s.name == f'{node}: loop']


def _assert_tail_converged(t_x1, median_max=0.01, peak_max=0.1):
    """As graph_util.assert_converged: over the second half the median |y| and its peak."""
    y = np.abs(t_x1[len(t_x1) // 2:, 1])
    assert np.median(y) <= median_max, float(np.median(y))
    assert y.max() <= peak_max, float(y.max())


def _node_process(run_loop_proc, exe, timeout=10.0):
    """The psutil process of node ``exe`` started by run_loop.sh."""
    import psutil
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for p in psutil.Process(run_loop_proc.pid).children(recursive=True):
            try:
                if any(a.endswith(f'/{exe}') for a in p.cmdline()):
                    return p
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.1)
    raise AssertionError(f'no {exe} process under run_loop.sh')


def _assert_no_node_died(stderr):
    died = re.findall(r'run_loop: node \S+ (?:died|exited with status).*', stderr)
    assert not died, stderr[-4000:]


def _assert_published_values_bounded(bag_msgs):
    state = _real(bag_msgs[topics.STATE.topic], topics.STATE)
    est = _real(bag_msgs[topics.ESTIMATE.topic], topics.ESTIMATE)
    cmd = _real(bag_msgs[topics.COMMAND.topic], topics.COMMAND)
    for name, rows in (('state', state), ('estimate', est), ('command', cmd)):
        assert np.all(np.isfinite(rows)), name
    assert np.all(np.abs(state[:, 1:]) <= LIMITS['controller'].state_limit)
    assert np.all(np.abs(est[:, 1:]) <= LIMITS['controller'].estimate_limit)
    assert np.all(np.abs(cmd[:, 1]) <= params.ControllerParams().v_max)
    for topic in (topics.INTERNALS.topic, topics.WEIGHTS.topic):
        rows = np.array([d for _l, d in bag_msgs[topic]])
        assert np.all(np.isfinite(rows)), topic
    return state


@graph_util.real_time()
def test_every_bad_input_class_is_dropped_counted_and_the_loop_converges(tmp_path):
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--mode', 'dsmc', '--timing',
                    'real_time', '--duration', '0', '--domain-id', str(did),
                    '--bags-dir', str(tmp_path), '--bag', 'bad']
        bad_cmd = ['python', str(graph_util.ROOT / 'tests' / 'bad_input_publisher.py'),
                   '--repeat', str(REPEAT), '--after', '1.0', '--hold', '1.0']
        logs = tmp_path / 'test_logs'
        with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
                graph_util.Spawned(bad_cmd, env, logs, 'bad_input') as bad:
            assert bad.wait(150) == 0, bad.stderr
            # Then the observer stalls: the controller's watchdog must answer.
            observer_proc = _node_process(loop.proc, 'neural_observer')
            observer_proc.suspend()
            time.sleep(STALL_S)
            observer_proc.resume()
            time.sleep(AFTER_S)
            loop.proc.send_signal(signal.SIGINT)     # the open-ended run ends with Ctrl-C
            rc = loop.wait(200)
            loop_err = loop.stderr
            sent = bad.stdout
    for name in bip.CLASSES:
        for lay in bip.LAYOUTS:
            assert f'sent {name} {lay.topic} {REPEAT}' in sent, sent
    _assert_no_node_died(loop_err)
    assert rc == 0, loop_err[-4000:]                  # every node stopped cleanly

    bag_msgs = _read_bag(tmp_path / 'bad')
    state = _assert_published_values_bounded(bag_msgs)
    # the plant ran on, through the bad input and the observer's stall, to the end
    assert len(state) >= 0.9 * state[-1, 0] / params.DT, len(state)

    # What was sent, per reason: the counters of each node must say exactly that.
    want = {}
    for _name, (reason, _b) in bip.CLASSES.items():
        want[reason] = want.get(reason, 0) + REPEAT
    diags = {n: _diagnostics(bag_msgs['/diagnostics'], n)
             for n in ('controller', 'neural_observer')}
    for node, prefixes in (('controller', ('state', 'estimate')),
                           ('neural_observer', ('state',))):
        last = diags[node][-1]
        for prefix in prefixes:
            got = {r: int(last[f'{prefix}_{r}']) for r in want}
            assert got == want, (node, prefix, got, want)
        assert int(last['resyncs']) == 0, (node, last)
        assert int(last['step_errors']) == 0, (node, last)
        assert int(last['second_publisher_events']) >= 1, (node, last)
        seen = {d.get('publishers /plant/state') for d in diags[node]}
        assert 'bad_input, plant_sim' in seen, (node, seen)
    seen = {d.get('publishers /observer/estimate') for d in diags['controller']}
    assert 'bad_input, neural_observer' in seen, seen
    for node in ('controller', 'neural_observer'):
        log = (tmp_path / 'bad.logs' / f'{node}.log').read_text()
        assert '2 publishers on /plant/state: bad_input, plant_sim' in log, node
    # The injected far-future and backward stamps never became a reference: the
    # controller answered the real states after them, to the end.
    cmd = _real(bag_msgs[topics.COMMAND.topic], topics.COMMAND)
    assert cmd[-1, 0] >= state[-1, 0] - 0.05
    # The observer stall: the watchdog tripped and published the safe command, stamped
    # with the states that kept coming; after it the loop converged again.
    ctrl = diags['controller'][-1]
    assert int(ctrl['watchdog_trips']) >= 1 and int(ctrl['safe_commands']) >= 10, ctrl
    safe = cmd[cmd[:, 1] == LIMITS['controller'].safe_command]
    assert len(np.unique(safe[:, 0])) >= 10, safe
    assert np.all(np.isin(safe[:, 0], state[:, 0]))
    after = state[state[:, 0] >= safe[:, 0].max() + RECOVER_S]
    with graph_util.judged_in_real_time(tmp_path / 'bad'):
        # (a plant that ran AFTER_S in real time leaves 6 s; less is a late plant)
        assert len(after) and after[-1, 0] - after[0, 0] >= 3.0, (safe[:, 0].max(),
                                                                 state[-1, 0])
        y = np.abs(after[:, 1])
        assert np.median(y) <= 0.01, float(np.median(y))
        assert y.max() <= 0.1, float(y.max())


@pytest.mark.flaky(reruns=1)   # real time on shared cores (tests/test_graph_hardware.py)
@graph_util.real_time()
def test_driver_clock_restart_is_followed_by_one_resync_and_converges(tmp_path):
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', 'dsmc',
                    '--duration', '0', '--timing', 'real_time', '--domain-id', str(did),
                    '--bags-dir', str(tmp_path), '--bag', 'restart']
        standin_cmd = ['python', str(graph_util.ROOT / 'tests' / 'hardware_standin.py'),
                       '--duration', '14', '--jitter-ms', '3', '--subscribers', '3',
                       '--restart-clock-at', '5']
        logs = tmp_path / 'test_logs'
        with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
                graph_util.Spawned(standin_cmd, env, logs, 'standin') as standin:
            assert standin.wait(150) == 0, standin.stderr
            assert 'clock restarted at 0' in standin.stderr
            assert loop.proc.poll() is None, loop.stdout + loop.stderr
            loop.proc.send_signal(signal.SIGINT)
            loop.wait(120)
            loop_err = loop.stderr
    _assert_no_node_died(loop_err)
    bag_msgs = _read_bag(tmp_path / 'restart')
    state = _real(bag_msgs[topics.STATE.topic], topics.STATE)
    t = state[:, 0]
    back = np.flatnonzero(np.diff(t) < -1.0)
    assert len(back) == 1, 'the stand-in clock was expected to restart once'
    before = np.abs(state[back[0] - 100:back[0] + 1, 1])
    state = _assert_published_values_bounded(bag_msgs)
    after = state[back[0] + 1:]
    assert len(after) >= 800                           # 9 s on the new clock
    diags = {n: _diagnostics(bag_msgs['/diagnostics'], n)
             for n in ('controller', 'neural_observer')}
    for node, d in diags.items():
        assert int(d[-1]['resyncs']) == 1, (node, d[-1])
        log = (tmp_path / 'restart.logs' / f'{node}.log').read_text()
        assert log.count('re-synchronised to /plant/state') == 1, node
    # The controller answered the new clock: commands stamped on it, up to the end.
    cmd = _real(bag_msgs[topics.COMMAND.topic], topics.COMMAND)
    assert np.sum(np.isin(cmd[:, 0], after[:, 0])) >= len(after) - 100
    assert math.isclose(cmd[-1, 0], after[-1, 0], abs_tol=0.1)
    # Bounded follow: the first command on the new clock within resync_after_s plus a
    # few periods of the restart (in stamps of the new clock, which start near 0).
    first_new = cmd[np.isin(cmd[:, 0], after[:, 0]), 0].min()
    assert first_new - after[0, 0] <= LIMITS['controller'].resync_after_s + 0.1
    with graph_util.judged_in_real_time(tmp_path / 'restart'):
        # Precondition, not the behaviour under test: the jittered stand-in loop had
        # converged before its clock restarted (like tests/test_graph_hardware.py).
        assert np.median(before) <= 0.05, ('the stand-in loop had not converged before '
                                           'the clock restart', float(np.median(before)))
        _assert_tail_converged(after[:, :2])
