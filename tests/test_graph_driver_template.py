"""examples/hardware_driver.py: its gate and watchdog, and the real loop closed through it.

The decisions (which command may reach the actuator, when to fall back to the safe
output) are tested directly; the graph test runs the template as its own process with
a simulated rig behind its device interface (tests/rig_device.py: wall-clock physics
of its own, not plant_sim) against ``run_loop.sh --no-sim``, and the loop converges.
"""

import importlib.util
import os
import signal
import subprocess
import sys

import pytest

import graph_util
import rosgraph

DRIVER = graph_util.ROOT / 'examples' / 'hardware_driver.py'


def _template():
    spec = importlib.util.spec_from_file_location('hardware_driver', DRIVER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize('data,why', [
    ([0.0], '2 values'),
    ([0.0, 1.0, 2.0], '2 values'),
    ([0.0, float('nan')], 'non-finite'),
    ([float('inf'), 1.0], 'non-finite'),
    ([1e12, 1.0], 'later than the newest sample'),
    ([0.5, 1e300], 'exceeds v_limit'),
])
def test_gate_refuses_bad_commands_and_keeps_the_good_one(data, why):
    hd = _template()
    gate = hd.CommandGate(v_limit=100.0, max_age_s=0.05)
    gate.sampled(0.49)
    assert gate.check([0.49, 3.0]) == (3.0, '')
    gate.sampled(0.5)
    v, reason = gate.check(data)
    assert v is None and why in reason, reason
    # the bad one changed nothing: the next good command passes
    assert gate.check([0.5, 4.0]) == (4.0, '')


def test_gate_refuses_repeated_or_older_stamps_and_commands_before_any_state():
    hd = _template()
    gate = hd.CommandGate(v_limit=0.0, max_age_s=1.0)
    assert gate.check([0.0, 1.0])[1] == 'no state published yet'
    gate.sampled(0.02)
    assert gate.check([0.02, 1e6]) == (1e6, '')       # v_limit 0: any finite v
    assert 'not newer' in gate.check([0.02, 1.0])[1]
    assert 'not newer' in gate.check([0.01, 1.0])[1]
    fresh = hd.CommandGate(v_limit=0.0, max_age_s=0.05)
    fresh.sampled(0.5)
    assert 'older than 0.05 s' in fresh.check([0.2, 1.0])[1]


def test_watchdog_expires_without_commands_and_after_the_timeout():
    hd = _template()
    wd = hd.Watchdog(0.05)
    assert wd.expired(10.0)                  # no command yet: safe output
    wd.fed(10.0)
    assert not wd.expired(10.04)
    assert wd.expired(10.06)


def _first_sample(rule, timeline, period=0.01, end=20.0):
    """Step the rule at the driver's tick over ``timeline(now) -> (count, states)``."""
    for k in range(int(end / period)):
        now = k * period
        if rule.ready(now, *timeline(now)):
            return now
    return None


def test_start_waits_for_the_nodes_to_be_active_not_only_subscribed():
    # The trace of a failed closed-loop run: the three subscriptions of /plant/state
    # were there at 0.3 s (the nodes subscribe when they configure), the observer and
    # the controller activated at 3.0 / 3.05 s once each had discovered the other;
    # on the count alone the driver began at 1.3 s and the plant ran unforced until
    # the observer joined at t = 1.1 s of the run.
    hd = _template()

    def timeline(now):
        states = {'neural_observer': 'inactive' if now < 3.0 else 'active',
                  'controller': 'inactive' if now < 3.05 else 'active'}
        return (3 if now >= 0.3 else 0), (states if now >= 0.3 else {})

    count_only = hd.StartRule(3, [], settle_s=1.0)
    assert 1.3 <= _first_sample(count_only, timeline) <= 1.31 + 1e-9     # within a tick
    rule = hd.StartRule(3, ['neural_observer', 'controller'], settle_s=1.0)
    assert 4.05 <= _first_sample(rule, timeline) <= 4.06 + 1e-9
    assert rule.missing(3, {'neural_observer': 'active'}) == ['controller (no answer yet)']
    assert rule.missing(1, {'neural_observer': 'active', 'controller': 'active'}) == [
        '3 subscribers on /plant/state (have 1)']


def test_start_waits_for_the_recorder_to_match_every_publisher():
    # The trace of another failed run (s from the driver's first log line): the nodes
    # active at 3.3 s, the driver began on them at 4.3 s, the recorder matched their
    # publishers at 5.5 s: the first 104 estimates and commands were not recorded.
    hd = _template()

    def timeline(now):
        states = {n: 'active' if now >= 3.3 else 'inactive'
                  for n in ('neural_observer', 'controller')}
        return 3, states, (now >= 5.5, 'every publisher matched' if now >= 5.5 else
                           'not matched yet: /controller/command')

    nodes_only = hd.StartRule(3, ['neural_observer', 'controller'], settle_s=1.0)
    assert 4.3 <= _first_sample(nodes_only, timeline) <= 4.31 + 1e-9
    rule = hd.StartRule(3, ['neural_observer', 'controller'], 1.0, recorder='recorder')
    assert 6.5 <= _first_sample(rule, timeline) <= 6.51 + 1e-9
    active = timeline(4.0)[1]
    assert rule.missing(3, active, None) == ['recorder (no answer yet)']
    assert rule.missing(3, active, (False, 'not matched yet: /x')) == [
        'recorder (not matched yet: /x)']
    assert rule.missing(3, active, (True, 'every publisher matched')) == []


def test_start_waits_for_the_recorder_to_subscribe_what_is_published():
    # A third trace (a CI rehearsal): the recorder answered ~/is_ready with success
    # before it had discovered the controller's topics (it speaks of what it knows), and
    # subscribed /controller/command 1.2 s after the driver began: 122 steps unrecorded.
    hd = _template()
    active = {'neural_observer': 'active', 'controller': 'active'}
    rule = hd.StartRule(3, list(active), 1.0, recorder='recorder')

    def timeline(now):
        late = [] if now >= 2.2 else ['/controller/command', '/controller/internals']
        return 3, active, (True, 'every publisher matched'), late

    assert 3.2 <= _first_sample(rule, timeline) <= 3.21 + 1e-9
    assert rule.missing(*timeline(0.0)) == [
        'recorder on /controller/command, /controller/internals']
    assert hd.StartRule(3, [], 1.0).missing(3, {}, None, ['/x']) == []   # no recorder


def test_start_rule_over_seeded_discovery_delays():
    # Random discovery, activation and recorder-match times, and a node that drops
    # back to inactive once before settling (an operator's deactivate): the first
    # sample is never before every condition has held for settle_s, nor a tick later.
    import random
    hd = _template()
    for seed in range(200):
        rnd = random.Random(seed)
        subs = rnd.uniform(0.0, 3.0)
        act = {n: subs + rnd.uniform(0.0, 4.0) for n in ('neural_observer', 'controller')}
        dip = (act['controller'] + rnd.uniform(0.0, 0.8), rnd.uniform(0.01, 0.5))

        rec = subs + rnd.uniform(0.0, 5.0)        # the recorder matched everything

        def timeline(now, subs=subs, act=act, dip=dip, rec=rec):
            states = {n: 'active' if now >= t else 'inactive' for n, t in act.items()}
            if dip[0] <= now < dip[0] + dip[1]:
                states['controller'] = 'inactive'
            return (3 if now >= subs else 2), states, (now >= rec, '')

        settle = 1.0
        start = _first_sample(hd.StartRule(3, list(act), settle, 'recorder'), timeline)
        # the conditions hold continuously from `held` on
        held = max(max(act.values()), subs, rec)
        if dip[0] < held + settle:
            held = max(held, dip[0] + dip[1])
        assert start is not None, seed
        assert held + settle - 1e-9 <= start <= held + settle + 0.02, (seed, start, held)


def test_node_list_parameter():
    hd = _template()
    assert hd.parse_node_list('neural_observer, controller') == ['neural_observer',
                                                                 'controller']
    assert hd.parse_node_list('none') == [] and hd.parse_node_list('') == []


def test_the_labels_are_the_topic_contracts():
    from ndsmc_core import topics
    d = _template()
    assert d.STATE_LABEL == ','.join(topics.STATE.fields)
    assert d.COMMAND_LABEL == ','.join(topics.COMMAND.fields)
    assert d.TIMING_LABEL == ','.join(topics.PLANT_TIMING_ONSET.fields)


def test_the_echo_names_what_the_actuator_held_over_each_interval():
    echo = _template().AppliedEcho(safe_output=0.0)
    assert echo.sampled(0.0, 100.0) is None              # no interval closed yet
    # [0, 0.01]: no command yet, the safe output 0 -> "none held, v = 0"
    assert echo.sampled(0.01, 100.01) == [0.0, 100.0, -1.0, -1.0, 0.0]
    echo.command(0.01, 100.013)                           # its own command, 3 ms in
    got = echo.sampled(0.02, 100.02)
    assert got[:4] == [0.01, 100.01, 100.013, 0.01] and got[4] == pytest.approx(0.003)
    # the command for 0.02 comes after the next sample: the one of 0.01 held throughout
    assert echo.sampled(0.03, 100.03) == [0.02, 100.02, -1.0, 0.01, 0.0]
    echo.command(0.02, 100.031)                 # late: 0.01's until 1 ms in, then 0.02's
    got = echo.sampled(0.04, 100.04)
    assert got[:4] == [0.03, 100.03, -1.0, 0.02] and got[4] == pytest.approx(0.001)
    echo.safe()                                           # the watchdog: the safe output
    assert echo.sampled(0.05, 100.05) == [0.04, 100.04, -1.0, -1.0, 0.0]
    other = _template().AppliedEcho(safe_output=0.5)      # a safe output that is no command
    other.sampled(0.0, 1.0)
    assert other.sampled(0.01, 1.01) is None
    other.command(0.01, 1.012)
    got = other.sampled(0.02, 1.02)
    assert got[:4] == [0.01, 1.01, 1.012, 0.01] and got[4] == pytest.approx(0.002)
    other.safe()
    assert other.sampled(0.03, 1.03) is None


@pytest.mark.graph          # a node process, if one that exits at once
def test_driver_without_a_device_exits_2_naming_the_parameter():
    res = subprocess.run([sys.executable, str(DRIVER)], capture_output=True, text=True,
                         timeout=60, env=rosgraph.ros_env(0))
    assert res.returncode == 2, res.stderr
    assert 'parameter device is empty' in res.stderr


@pytest.mark.graph
@pytest.mark.slow
def _closed_loop_run(run_dir, env, ros_domain):
    """One 10 s run of the template against the graph; returns the driver's stats."""
    loop_cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', 'dsmc',
                '--duration', '0', '--timing', 'real_time', '--domain-id', str(ros_domain),
                '--bags-dir', str(run_dir), '--bag', 'driver', *graph_util.NO_FIGURES]
    # command_timeout_s 0.3: the safe output (v = 0) is no safe state of this chaotic
    # plant, and on a loaded 2-core CI machine single commands arrive up to ~100 ms late
    # (measured in the image: latency p99 80 ms); the watchdog itself is tested above
    driver_cmd = [sys.executable, str(DRIVER), '--ros-args', '-p', 'device:=rig_device:RigDevice',
                  '-p', 'duration_s:=10.0', '-p', 'wait_for_subscribers:=3',
                  '-p', 'command_timeout_s:=0.3']
    logs = run_dir / 'test_logs'
    with graph_util.Spawned(loop_cmd, env, logs, 'run_loop') as loop, \
            graph_util.Spawned(driver_cmd, env, logs, 'driver') as driver:
        assert driver.wait(120) == 0, driver.stderr
        assert loop.proc.poll() is None, loop.stdout + loop.stderr
        loop.proc.send_signal(signal.SIGINT)
        rc = loop.wait(120)
        out, err = loop.stdout, loop.stderr
        derr = driver.stderr
    assert rc == 0, out[-4000:] + err[-4000:]
    assert 'hardware_driver: {' in derr, derr
    return eval(derr.split('hardware_driver: ', 1)[1].splitlines()[0], {})  # noqa: S307


# Real time on shared cores, as the hardware stand-in's (tests/test_graph_hardware.py):
# an overloaded run is not counted (graph_util.real_time), a miss in a real-time run fails.
@graph_util.real_time()
def test_driver_template_closes_the_loop_with_the_graph(tmp_path, ros_domain):
    env = rosgraph.ros_env(ros_domain)
    env['PYTHONPATH'] = os.pathsep.join([str(graph_util.ROOT / 'tests'),
                                         env.get('PYTHONPATH', '')])
    # A stall of the driver's process of ~0.2 s on a shared machine (seen at t = 1 s)
    # once made the loop diverge; the max_interval_s restart covers it now
    # (tests/test_core_faults.py shows the stall case with and without the rule).
    run_dir = tmp_path / 'run'
    stats = _closed_loop_run(run_dir, env, ros_domain)
    # 10 s at 100 Hz: 1000 ticks; a timer on a loaded 2-core machine loses some
    # (late ticks are skipped rather than bunched), and each sample must get its
    # command
    assert stats['samples'] >= 800 and stats['commands'] >= 0.9 * stats['samples'], stats
    m = graph_util.metrics(run_dir / 'driver')
    assert m['samples'] >= 0.9 * stats['samples'], (m, stats)
    # the driver's first sample waited for the active graph: step 0 is a closed-loop
    # step (state, estimate and command), not one the plant ran unforced
    import numpy as np
    csv = np.genfromtxt(run_dir / 'driver' / 'signals.csv', delimiter=',', names=True,
                        max_rows=1)
    assert float(csv['t']) == 0.0 and float(csv['complete']) == 1.0, csv
    assert m['ghat_err_tail_rms'] is None            # hardware: no ground truth
    # The driver's echo: one /plant/timing message per closed interval, before its next
    # state, so the loop latency is the driver's own (state published -> command in).
    from bag_helpers import rosbags_stamps
    timing = rosbags_stamps(run_dir / 'driver', '/plant/timing')
    assert len(timing) >= stats['samples'] - 2, (len(timing), stats)
    assert m['loop_latency_ms_p99'] is not None, m
    # ... with its onsets, which the analysis reads and the observer takes (drops none)
    from ndsmc_analysis.signals import read_run
    run = read_run(run_dir / 'driver')
    assert run.timing_source == '/plant/timing' and 'applied_from' in run.timing, run.warnings
    assert (run.timing['applied_from'] >= 0).all() and (run.timing['applied_from'] > 0).any()
    observer_log = (run_dir / 'driver.logs' / 'neural_observer.log').read_text()
    assert 'dropped a message on /plant/timing' not in observer_log, observer_log[-2000:]
    graph_util.assert_converged(run_dir / 'driver')
