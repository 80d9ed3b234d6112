"""A hardware stand-in closes the loop instead of plant_sim (run_loop.sh --no-sim).

tests/hardware_standin.py is its own process with its own physics (wall-clock RK4 in
1 ms sub-steps, the input held from each command's arrival) and publishes /plant/state
stamped with its own sampling times, jittered by +-3 ms. The observer and controller
integrate over the actual intervals between stamps, so the output still converges.
"""

import signal

import numpy as np
import pytest

import graph_util
import rosgraph

pytestmark = [pytest.mark.graph, pytest.mark.slow]


# The DSMC transient (t = 0.3-0.8 s) used to be lost in about 1 run in 5 to 10 here:
# jitter made spikes of ghat'' (the difference quotient W''), now bounded by the
# observer's ghat_ddot_max (offline: tests/test_core_faults.py). What remains is the
# machine: on these shared cores a run with most periods late (deadline misses > 50 %,
# loop latency p99 > 50 ms, seen at 50 % CPU steal) regulates no better than the offline
# loop with that much delay (docs/method.md). Such a run is not counted
# (graph_util.real_time: another run; every run overloaded is reported as skipped, with
# its figures). A miss in a run that was real time fails: graph_util.real_time is the
# one retry, and only for a run the machine did not run in real time.
@pytest.mark.parametrize('mode', ['dsmc'])
@graph_util.real_time()
def test_jittered_hardware_standin_converges(tmp_path, ros_domain, mode):
    env = rosgraph.ros_env(ros_domain)
    bag = tmp_path / 'hw'
    loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', mode,
                '--duration', '0', '--timing', 'real_time', '--domain-id', str(ros_domain),
                '--bags-dir', str(tmp_path), '--bag', 'hw', *graph_util.NO_FIGURES]
    standin_cmd = ['python', str(graph_util.ROOT / 'tests' / 'hardware_standin.py'),
                   '--duration', '10', '--jitter-ms', '3', '--subscribers', '3']
    logs = tmp_path / 'test_logs'
    with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
            graph_util.Spawned(standin_cmd, env, logs, 'standin') as standin:
        assert standin.wait(120) == 0, standin.stderr
        assert loop.proc.poll() is None, loop.stdout + loop.stderr
        loop.proc.send_signal(signal.SIGINT)      # an open-ended run ends with Ctrl-C
        rc = loop.wait(120)
        out, err = loop.stdout, loop.stderr
    assert rc == 0, out[-4000:] + err[-4000:]
    m = graph_util.metrics(bag)
    assert m['samples'] >= 900
    assert m['ghat_err_tail_rms'] is None            # hardware: no ground truth
    graph_util.assert_converged(bag)
    sig = graph_util.read_signals(bag)
    h = np.diff(sig['t'])
    assert h.std() > 5e-4, 'the stand-in stamps were expected to jitter'


@graph_util.real_time()
def test_a_driver_stall_restarts_the_integrators_and_the_loop_converges(tmp_path, ros_domain):
    """The stand-in publishes nothing for 0.3 s at t = 2.5 s, the physics going on under
    the held command: the observer and the controller each restart at the gap
    (max_interval_s) instead of one long Euler step, and the loop converges again.

    The run lasts 12 s, so its tail (t >= 6 s) begins 3.2 s after the stall: the loop
    takes up to 2.6 s to be back below 0.1 for good (with the stall at 3 s of 10 s the
    tail began inside that recovery; tests/test_core_scenarios.py replays it by seed).

    This proves the wiring; that the restart is what keeps the loop is shown offline in
    tests/test_core_faults.py (a stall in the transient, with and without the rule).
    """
    env = rosgraph.ros_env(ros_domain)
    bag = tmp_path / 'stall'
    loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', 'dsmc',
                '--duration', '0', '--timing', 'real_time', '--domain-id', str(ros_domain),
                '--bags-dir', str(tmp_path), '--bag', 'stall', *graph_util.NO_FIGURES]
    standin_cmd = ['python', str(graph_util.ROOT / 'tests' / 'hardware_standin.py'),
                   '--duration', '12', '--jitter-ms', '3', '--subscribers', '3',
                   '--stall-at', '2.5', '--stall-for', '0.3']
    logs = tmp_path / 'test_logs'
    with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
            graph_util.Spawned(standin_cmd, env, logs, 'standin') as standin:
        assert standin.wait(120) == 0, standin.stderr
        assert 'stalled at t=' in standin.stderr, standin.stderr
        assert loop.proc.poll() is None, loop.stdout + loop.stderr
        loop.proc.send_signal(signal.SIGINT)
        rc = loop.wait(120)
        out, err = loop.stdout, loop.stderr
    assert rc == 0, out[-4000:] + err[-4000:]
    sig = graph_util.read_signals(bag)
    t = np.asarray(sig['t'])
    gaps = t[:-1][np.diff(t) > 0.25]
    assert gaps.size == 1 and 2.4 <= gaps[0] <= 2.6, gaps     # the stall, in the bag
    obs_log = (tmp_path / 'stall.logs' / 'neural_observer.log').read_text()
    ctrl_log = (tmp_path / 'stall.logs' / 'controller.log').read_text()
    assert 'observer restarted at t=' in obs_log, obs_log[-3000:]
    assert 'after a gap' in ctrl_log, ctrl_log[-3000:]
    graph_util.assert_converged(bag)
