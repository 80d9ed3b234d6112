"""Bad input during a running real-time loop, on the real nodes over DDS (issue 10).

The decisions are tested directly in tests/test_core_inputs.py; these tests prove the
wiring on the running graph (scripts/run_loop.sh, real plant_sim / neural_observer /
controller processes, recorded into a bag that is read back here with rosbags):

- A second process (tests/bad_input_publisher.py, node ``bad_input``) publishes every
  bad-input class of the issue on /plant/state and /observer/estimate: empty, short, too
  long, wrong label, NaN, Inf, finite absurd ``[1.0, 1e300, -1e300]``, a stamp going
  backwards, a stamp of 1e12; it is a second publisher too. No node dies, every value
  the nodes publish is finite and within its limit, the drop counters on /diagnostics
  equal what was sent (per reason, per node) before the stall below, both nodes report
  the second publisher with both names.
- The same run then stops the observer (SIGSTOP) until the controller's watchdog has
  published the safe command on its own timer for SAFE_FOR_S, stamped with the newest
  states (at least MIN_SAFE of them). When the observer resumes, its estimates end the
  outage at once (not a state answered by the timer while its estimate came right after
  it, but for a few), nothing is re-synchronised, and the loop converges again (|y| as
  tests/test_graph_loop.py judges wall-clock runs, from 3 s after the stall). The run
  is open-ended (``--duration 0``) and ends with Ctrl-C 9 s after the stall, so that
  the judged window does not depend on how long the bad-input publisher took to start.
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
from ndsmc_core import inputs, params, topics

pytestmark = [pytest.mark.graph, pytest.mark.slow]

REPEAT = 3
LIMITS = {'controller': params.node_settings('controller'),
          'neural_observer': params.node_settings('neural_observer')}
#: The observer's stall: until the controller's log says the watchdog tripped, then this
#: long [s]. The trip comes input_timeout_s after the controller's last step, which can
#: come long after the stall began: a controller behind its input queue (a loaded
#: machine) works off the estimates that came before it. A stall of a fixed 1.2 s left
#: 0.7 s of safe commands on a quiet machine but 4 commands in a CI run (a publisher
#: blocked by the frozen observer, BLOCKED_S, gave the same 4 here).
SAFE_FOR_S = 0.6
#: The watchdog's safe commands that prove it ran on its own timer (100 Hz, SAFE_FOR_S
#: gives 60) while the observer was stopped.
MIN_SAFE = 30
#: A longer silence of the plant during the stall is a blocked publisher [s].
BLOCKED_S = 0.5
#: Drop reasons that lost messages give as well (after the stall, not before it).
STALL_REASONS = (inputs.OLD, inputs.JUMP)
#: A safe command and then the estimate of its stamp within one period at the recorder:
#: the observer was live, and the watchdog's timer answered the state first (an
#: observer still working off its queue after the stall comes periods late).
SAME_TIME_S = params.DT
#: States answered by the safe command although their live estimate came: the first
#: after the return, and one per hold (inputs.WATCHDOG_HOLD_PERIODS) that ran out
#: before the next estimate on a loaded machine.
MAX_ANSWERED_LIVE = 5
#: The run goes on this long (wall s) after the observer's stall, and its convergence is
#: judged from RECOVER_S after the stall on: the stall kicks |y| up to about 0.8, and the
#: loop is back within the bounds about 2 s later. The stall comes when the bad-input
#: publisher is done, which on a loaded machine was seen at t = 10 s of the plant: a run
#: of fixed length judged over its second half then judged the recovery itself.
AFTER_S = 9.0
RECOVER_S = 3.0


def _read_bag(bag):
    """topic -> list of (label or None, data list, receive time [s]); '/diagnostics' ->
    the DiagnosticStatus list, '/diagnostics@t' -> the receive time of each of them."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for con, ts, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)
            if con.topic == '/diagnostics':
                out.setdefault('/diagnostics', []).extend(msg.status)
                out.setdefault('/diagnostics@t', []).extend([ts * 1e-9] * len(msg.status))
            elif con.msgtype == 'std_msgs/msg/Float64MultiArray':
                label = msg.layout.dim[0].label if msg.layout.dim else None
                out.setdefault(con.topic, []).append((label, [float(v) for v in msg.data],
                                                      ts * 1e-9))
    return out


def _real(msgs, layout):
    """The messages a node published: labelled with the layout (the injected ones are
    unlabelled or wrongly labelled)."""
    rows = [d for label, d, _ts in msgs if label == layout.label]
    assert rows and all(len(d) == layout.size for d in rows)
    return np.array(rows)


def _received(msgs, layout):
    """stamp -> when the recorder received the (first) message of ``layout`` stamped so."""
    out = {}
    for label, d, ts in msgs:
        if label == layout.label:
            out.setdefault(d[0], ts)
    return out


def _diagnostics(statuses, node, times=None, before=None):
    """Each /diagnostics status of ``node`` as a dict, in recording order; with the
    receive ``times``, only those recorded before the system time ``before``."""
    times = times if times is not None else [None] * len(statuses)
    return [{kv.key: kv.value for kv in s.values} for s, ts in zip(statuses, times)
            if s.name == f'{node}: loop' and (before is None or ts < before)]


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


def _wait_for_line(path, text, timeout):
    """Wait until the log file ``path`` holds ``text``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text(errors='replace'):
            return
        time.sleep(0.02)
    raise AssertionError(f'{path.name} did not say {text!r} within {timeout} s')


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
        rows = np.array([d for _l, d, _ts in bag_msgs[topic]])
        assert np.all(np.isfinite(rows)), topic
    return state


@graph_util.real_time()
def test_every_bad_input_class_is_dropped_counted_and_the_loop_converges(tmp_path):
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--mode', 'dsmc', '--timing',
                    'real_time', '--duration', '0', '--domain-id', str(did),
                    '--bags-dir', str(tmp_path), '--bag', 'bad', *graph_util.NO_FIGURES]
        bad_cmd = ['python', str(graph_util.ROOT / 'tests' / 'bad_input_publisher.py'),
                   '--repeat', str(REPEAT), '--after', '1.0', '--hold', '1.0']
        logs = tmp_path / 'test_logs'
        with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
                graph_util.Spawned(bad_cmd, env, logs, 'bad_input') as bad:
            assert bad.wait(150) == 0, bad.stderr
            # The nodes report what they dropped before the stall, which loses messages.
            time.sleep(2 * LIMITS['controller'].diagnostics_period_s + 0.5)
            # Then the observer stalls: the controller's watchdog must answer.
            observer_proc = _node_process(loop.proc, 'neural_observer')
            stall_at = time.time()
            observer_proc.suspend()
            try:
                _wait_for_line(tmp_path / 'bad.logs' / 'controller.log',
                               'watchdog: no usable', timeout=30.0)
                time.sleep(SAFE_FOR_S)
            finally:
                observer_proc.resume()
                resume_at = time.time()
            time.sleep(AFTER_S)
            stop_at = time.time()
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

    # What was sent, per reason: the counters of each node must say exactly that, before
    # the stall. The stall loses messages (a queue of 1 s, a writer repairing on waking):
    # then a stamp may be dropped as old or as a jump, or lost ones skipped, no more.
    want = {}
    for _name, (reason, _b) in bip.CLASSES.items():
        want[reason] = want.get(reason, 0) + REPEAT
    diags = {n: _diagnostics(bag_msgs['/diagnostics'], n)
             for n in ('controller', 'neural_observer')}
    for node, prefixes in (('controller', ('state', 'estimate')),
                           ('neural_observer', ('state',))):
        before = _diagnostics(bag_msgs['/diagnostics'], node, bag_msgs['/diagnostics@t'],
                              stall_at)[-1]
        last = diags[node][-1]
        for prefix in prefixes:
            got = {r: int(before[f'{prefix}_{r}']) for r in want}
            assert got == want, (node, prefix, 'before the stall', got, want)
            got = {r: int(last[f'{prefix}_{r}']) for r in want}
            assert all(got[r] == want[r] if r not in STALL_REASONS else got[r] >= want[r]
                       for r in want), (node, prefix, 'at the end', got, want)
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
    # (the states recorded until 0.2 s before Ctrl-C: the nodes stop in any order then)
    state_at = _received(bag_msgs[topics.STATE.topic], topics.STATE)
    last_t = max(t for t, ts in state_at.items() if ts <= stop_at - 0.2)
    assert cmd[-1, 0] >= last_t, (cmd[-1, 0], last_t, state[-1, 0])
    # The observer stall: the watchdog tripped and published the safe command, stamped
    # with the states that kept coming; after it the loop converged again.
    ctrl = diags['controller'][-1]
    watchdog_log = [ln for ln in (tmp_path / 'bad.logs' / 'controller.log').read_text()
                    .splitlines() if 'watchdog' in ln]
    # A frozen subscriber can block the nodes that publish to it (docs/nodes.md, seen in
    # 2 of about 20 runs): then the plant published no state for a while, the controller
    # no safe command, and the run does not judge the watchdog; it is run again.
    during = sorted(ts for ts in state_at.values() if stall_at <= ts <= resume_at)
    silence = max(np.diff([stall_at] + during + [resume_at]))
    if silence > BLOCKED_S:
        raise graph_util.Overloaded(
            f'the plant published no state for {silence:.2f} s while the observer was '
            f'stopped (its publishing blocked by the frozen subscriber)')
    assert int(ctrl['watchdog_trips']) >= 1, (ctrl, watchdog_log)
    assert int(ctrl['safe_commands']) >= MIN_SAFE, (ctrl, watchdog_log)
    safe = cmd[cmd[:, 1] == LIMITS['controller'].safe_command]
    assert len(np.unique(safe[:, 0])) >= MIN_SAFE, (safe, watchdog_log)
    assert np.all(np.isin(safe[:, 0], state[:, 0]))
    # The observer's return ends the outage: a safe command is not answered to a state
    # whose estimate came right after it (SAME_TIME_S) but for the first few (the
    # watchdog's hold; without it seen answering every state for 2 s, phase-locked).
    est_at = _received(bag_msgs[topics.ESTIMATE.topic], topics.ESTIMATE)
    cmd_at = {}
    for label, d, ts in bag_msgs[topics.COMMAND.topic]:
        if label == topics.COMMAND.label and d[1] == LIMITS['controller'].safe_command:
            cmd_at.setdefault(d[0], ts)
    answered_live = sorted(t for t, ts in cmd_at.items()
                           if t in est_at and 0 <= est_at[t] - ts <= SAME_TIME_S)
    assert len(answered_live) <= MAX_ANSWERED_LIVE, (answered_live, ctrl, watchdog_log)
    after = state[state[:, 0] >= safe[:, 0].max() + RECOVER_S]
    with graph_util.judged_in_real_time(tmp_path / 'bad'):
        # (a plant that ran AFTER_S in real time leaves 6 s; less is a late plant)
        assert len(after) and after[-1, 0] - after[0, 0] >= 3.0, (safe[:, 0].max(),
                                                                 state[-1, 0])
        y = np.abs(after[:, 1])
        assert np.median(y) <= 0.01, float(np.median(y))
        assert y.max() <= 0.1, float(y.max())


@graph_util.real_time()
def test_driver_clock_restart_is_followed_by_one_resync_and_converges(tmp_path):
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', 'dsmc',
                    '--duration', '0', '--timing', 'real_time', '--domain-id', str(did),
                    '--bags-dir', str(tmp_path), '--bag', 'restart',
                    *graph_util.NO_FIGURES]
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
