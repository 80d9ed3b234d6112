"""scripts/run_loop.sh as a user meets it: bad arguments, a node dying mid-run."""

import os
import re
import subprocess
import time

import psutil
import pytest

import graph_util
import rosgraph

pytestmark = [pytest.mark.graph]


@pytest.mark.parametrize('args,says', [
    (['--mode', 'pid'], '--mode'),
    (['--timing', 'fast'], '--timing'),
    (['--duration', 'ten'], '--duration'),
    (['--domain-id', '500'], '--domain-id'),
    (['--no-sim', '--timing', 'lockstep'], '--no-sim'),
    (['--params-dir', '/nonexistent'], 'missing parameter file'),
    (['--frobnicate'], 'unknown argument'),
    (['--dt', '0'], '--dt'),
    (['--dt', 'fast'], '--dt'),
])
def test_bad_arguments_exit_2_and_start_nothing(tmp_path, args, says):
    res = subprocess.run(['bash', str(graph_util.RUN_LOOP), '--bags-dir', str(tmp_path),
                          *args], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert says in res.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_a_node_that_dies_is_reported_and_fails_the_run(tmp_path, ros_domain):
    env = rosgraph.ros_env(ros_domain)
    cmd = ['bash', str(graph_util.RUN_LOOP), '--mode', 'dsmc', '--timing', 'real_time',
           '--duration', '60', '--no-record', '--domain-id', str(ros_domain),
           '--bags-dir', str(tmp_path), '--bag', 'dies']
    with graph_util.Spawned(cmd, env, tmp_path / 'test_logs', 'run_loop') as sp:
        log = tmp_path / 'dies.logs' / 'plant_sim.log'
        end = time.monotonic() + 60
        while time.monotonic() < end and 'progress' not in (
                log.read_text() if log.exists() else ''):
            time.sleep(0.2)
        victims = _node_proc(sp.proc.pid, 'controller')
        assert len(victims) == 1, victims
        victims[0].kill()
        rc = sp.wait(60)
        err = sp.stderr
    assert rc == 1, err
    assert 'node controller died during the run' in err, err


def _node_refusal(exe, override, ros_domain, tmp_path):
    """The one-line refusal of the real node started with ``-p override``."""
    cmd = graph_util.node_cmd(exe, '-p', override)
    res = subprocess.run(cmd, env=rosgraph.ros_env(ros_domain), capture_output=True,
                         text=True, timeout=120, cwd=str(tmp_path))
    assert res.returncode == 2, res.stderr
    line = [ln for ln in (res.stdout + res.stderr).splitlines() if 'invalid parameters' in ln]
    assert len(line) == 1, res.stdout + res.stderr
    return line[0].split('invalid parameters: ', 1)[1]


@pytest.mark.parametrize('exe,override', [
    ('controller', 'controller:h1:=-3.0'),
    ('controller', 'controller:h1:=3'),
    ('controller', 'controller:hh1:=3.0'),
    ('controller', 'controller:dsmc.k:=[1.0, 2.0]'),
    ('neural_observer', 'neural_observer:eta:=0.0'),
    ('neural_observer', 'neural_observer:sync:=sometimes'),
    ('plant_sim', 'plant_sim:x0:=[1.0]'),
    ('plant_sim', 'plant_sim:stale_command:=brake'),
])
def test_a_preflight_refusal_starts_nothing_and_says_what_the_node_says(
        tmp_path, ros_domain, exe, override):
    name = override.split(':=')[0].split(':')[1]
    cmd = ['bash', str(graph_util.RUN_LOOP), '--duration', '2', '--domain-id',
           str(ros_domain), '--bags-dir', str(tmp_path / 'bags'), '--bag', 'refused',
           '--param', override]
    proc = subprocess.Popen(cmd, env=rosgraph.ros_env(ros_domain), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    seen = set()
    try:
        while proc.poll() is None:  # every process run_loop starts, while it runs
            try:
                for p in psutil.Process(proc.pid).children(recursive=True):
                    seen.add(' '.join(p.cmdline()))
            except psutil.NoSuchProcess:
                pass
            time.sleep(0.005)
        out, err = proc.communicate(timeout=60)
    finally:
        graph_util.stop_tree(proc, 5)
    assert proc.returncode == 2, out + err
    assert not any(f'/lib/ndsmc/{e}' in c for c in seen
                   for e in ('plant_sim', 'neural_observer', 'controller', 'recorder')), seen
    assert not (tmp_path / 'bags').exists() or not any((tmp_path / 'bags').iterdir())
    lines = [ln for ln in err.splitlines() if 'invalid parameters' in ln]
    assert len(lines) == 1 and f"'{name}'" in lines[0], err
    assert 'nothing was started' in err
    # the very message the node itself gives for the same value
    assert lines[0].split('invalid parameters: ', 1)[1] == _node_refusal(
        exe, override, ros_domain, tmp_path)


def test_a_recorder_setting_is_preflighted_too(tmp_path, ros_domain):
    """run_loop --param recorder:... reaches the recorder, and a bad value is refused
    by the pre-flight with the recorder's own message, before anything starts."""
    cmd = ['bash', str(graph_util.RUN_LOOP), '--duration', '2', '--domain-id',
           str(ros_domain), '--bags-dir', str(tmp_path / 'bags'), '--bag', 'refused',
           '--param', 'recorder:rotate_s:=-1.0']
    env = rosgraph.ros_env(ros_domain)
    env['TMPDIR'] = str(tmp_path / 'tmp')     # where the overrides file is written first
    (tmp_path / 'tmp').mkdir()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'nothing was started' in res.stderr, res.stderr
    assert not any((tmp_path / 'tmp').iterdir())     # and removed after the refusal
    assert not (tmp_path / 'bags').exists() or not any((tmp_path / 'bags').iterdir())
    line = [ln for ln in res.stderr.splitlines() if 'invalid parameters' in ln]
    assert len(line) == 1 and "'rotate_s'" in line[0], res.stderr
    own = subprocess.run(graph_util.node_cmd('recorder', '-p', 'recorder:rotate_s:=-1.0',
                                             '-p', f'output:={tmp_path / "own"}',
                                             params=False),
                         env=rosgraph.ros_env(ros_domain), capture_output=True, text=True,
                         timeout=120)
    assert own.returncode == 2, own.stderr
    assert own.stderr.strip().splitlines()[-1] == 'recorder: ' + line[0].split(
        'invalid parameters: ', 1)[1]


def _loop_t(log):
    """The plant's last progress t (it logs 'progress t=...' once a second)."""
    import re
    found = re.findall(r'progress t=([0-9.]+)', log.read_text() if log.exists() else '')
    return float(found[-1]) if found else -1.0


def _node_proc(run_loop_pid, exe):
    """The live processes of ``exe`` that run_loop started (a killed one not yet reaped is
    a zombie: not listed)."""
    out = []
    for p in psutil.Process(run_loop_pid).children():
        try:
            if p.status() != psutil.STATUS_ZOMBIE and any(
                    a.endswith(f'/{exe}') for a in p.cmdline()):
                out.append(p)
        except psutil.Error:
            pass
    return out


def test_a_child_that_exited_unreaped_is_not_a_node_and_breaks_no_listing():
    # Seen in CI: run_loop.sh had a short-lived child that had exited and was not yet
    # reaped when the test listed its children, and reading a zombie's command line
    # raised psutil.ZombieProcess. Replayed here with a child of this process.
    child = subprocess.Popen(['true'])
    end = time.monotonic() + 10
    while psutil.Process(child.pid).status() != psutil.STATUS_ZOMBIE:
        assert time.monotonic() < end, 'the child did not exit'
        time.sleep(0.01)
    with pytest.raises(psutil.ZombieProcess):
        psutil.Process(child.pid).cmdline()
    assert _node_proc(os.getpid(), 'true') == []
    child.wait()


# 24 s: the observer, killed at 9 s, is back by about 12 s (outages of 2-3 s); the loop
# has 8 s to re-converge before the last 4 s, over which it is judged.
RESPAWN_RUN_S = 24.0


@pytest.mark.slow
@graph_util.real_time()
def test_respawn_restarts_killed_nodes_and_the_loop_reconverges(tmp_path, ros_domain):
    """SIGKILL the controller at t ~ 4 s and the observer at t ~ 9 s of a 24 s real-time
    --respawn run: each comes back and rejoins the running loop, the run succeeds, the
    bag holds every message of the topics nobody killed, the killed node's output stops
    and resumes, and the analysis marks both outages."""
    import json as _json
    import numpy as np
    from ndsmc_core import params, topics
    env = rosgraph.ros_env(ros_domain)
    bags = tmp_path / 'bags'
    cmd = ['bash', str(graph_util.RUN_LOOP), '--mode', 'dsmc', '--timing', 'real_time',
           '--duration', str(RESPAWN_RUN_S), '--respawn', '--respawn-delay', '0.5',
           '--domain-id', str(ros_domain), '--bags-dir', str(bags), '--bag', 'resp',
           *graph_util.NO_FIGURES]
    plant_log = bags / 'resp.logs' / 'plant_sim.log'
    killed = {}
    with graph_util.Spawned(cmd, env, tmp_path / 'test_logs', 'run_loop') as sp:
        for exe, at in (('controller', 4.0), ('neural_observer', 9.0)):
            end = time.monotonic() + 120
            while time.monotonic() < end and _loop_t(plant_log) < at:
                assert sp.proc.poll() is None, sp.stderr
                time.sleep(0.05)
            victims = _node_proc(sp.proc.pid, exe)
            assert len(victims) == 1, exe
            killed[exe] = (victims[0].pid, _loop_t(plant_log))
            victims[0].kill()
            end = time.monotonic() + 60   # wait until it is back (a new process)
            while time.monotonic() < end and not any(
                    p.pid != killed[exe][0] for p in _node_proc(sp.proc.pid, exe)):
                time.sleep(0.1)
        rc = sp.wait(240)
        out, err = sp.stdout, sp.stderr
    assert rc == 0, out + err
    for exe in killed:
        assert f'{exe} died and was restarted 1 time(s)' in out, out
    events = _json.loads((bags / 'resp.logs' / 'events.json').read_text())['events']
    assert [(e['node'], e['event']) for e in events] == [
        ('controller', 'died'), ('controller', 'restarted'),
        ('neural_observer', 'died'), ('neural_observer', 'restarted')]
    assert events[0]['signal'] == 'SIGKILL'
    bag = bags / 'resp'
    n = round(RESPAWN_RUN_S / params.DT)
    tail_from = RESPAWN_RUN_S - 4.0       # the last 4 s
    from bag_helpers import rosbags_logged_stamps, rosbags_stamps
    state_t = np.array(rosbags_stamps(bag, topics.STATE.topic))
    # the recorder's log time of a state minus its stamp: the log time on the loop's clock
    offset = np.median([ns / 1e9 - t for ns, t in rosbags_logged_stamps(bag, topics.STATE.topic)])
    assert state_t.size == n and np.allclose(np.diff(state_t), params.DT)   # every state
    t_first = killed['controller'][1]
    for topic, exe in ((topics.COMMAND.topic, 'controller'),
                       (topics.ESTIMATE.topic, 'neural_observer')):
        t = np.unique(rosbags_stamps(bag, topic))
        # every message up to the first kill, a silence at the node's own kill, and
        # every message again over the last 4 s
        before = t[t < t_first]
        assert np.allclose(before, state_t[:before.size]), topic
        assert before[-1] >= t_first - 1.1, topic
        # The stream is back over the last 4 s. Not one answer per state: in real time
        # a late estimate leaves a state unpaired now and then (counted as unmatched,
        # seen 3 of 400 on a quiet machine), which is the controller's choice, not a loss.
        end = state_t[state_t >= tail_from]
        got = np.isin(np.round(end, 6), np.round(t, 6))
        assert got.mean() >= 0.95, (topic, end[~got])
        tail = t[t >= tail_from]
        assert tail.size and np.diff(tail).max() <= 0.05 + 1e-9, (topic, np.diff(tail).max())
        # The silence is in arrival time (the recorder's log time on the loop's clock),
        # not in stamps: a restarted node first answers the states that reached it late,
        # the backlog its input's writer sent once the two had matched, so its stamps
        # can close over the outage that its arrivals show.
        arrived = np.array([ns for ns, _ in rosbags_logged_stamps(bag, topic)]) / 1e9
        arrived -= offset
        holes = arrived[:-1][np.diff(arrived) > 0.3]
        t_kill = killed[exe][1]
        assert np.any(np.abs(holes - t_kill) < 1.5), (topic, holes, t_kill)
    metrics = graph_util.metrics(bag)
    assert metrics['messages_rejected'] == {}
    sig = graph_util.read_signals(bag)
    st, y = np.asarray(sig['t']), np.abs(np.asarray(sig['x1']))
    assert np.all(np.isfinite(np.asarray(sig['v'])))
    assert np.abs(np.asarray(sig['v'])).max() <= 1000.0 + 1e-9      # v_max
    log = (bags / 'resp.logs' / 'neural_observer.log').read_text()
    assert 'joined a running loop' in log, log[-2000:]
    # each restarted process logs when each of its inputs began to flow
    again = (bags / 'resp.logs' / 'controller.log').read_text().split(
        'controller restarted')[-1]
    for topic in (topics.STATE.topic, topics.ESTIMATE.topic):
        assert f'first message on {topic} (stamp ' in again, again[-2000:]
    report = (bag / 'report.md').read_text()
    assert '## Gaps and outages' in report
    rows = [ln for ln in report.splitlines()
            if ln.startswith('| controller |') or ln.startswith('| neural_observer |')]
    assert len(rows) == 2, rows
    for row in rows:   # | node | died at t | how | restarted | came back at t |
        cells = [c.strip() for c in row.strip('|').split('|')]
        assert cells[2] == 'SIGKILL' and cells[4] != 'never', row
        assert float(cells[1].split()[0]) < float(cells[4].split()[0]), row
    # The loop re-converges: over the last 4 s |y| is back within the bounds of
    # graph_util.assert_converged (median 0.01, peak 0.1). The restarted observer joins
    # late and starts at the measured state (max_interval_s rule), which is what makes
    # this hold: from xhat0 it was lost in about half the runs.
    with graph_util.judged_in_real_time(bag):
        back = y[st >= tail_from]
        assert np.median(back) <= 0.01 and back.max() <= 0.1, \
            (float(np.median(back)), float(back.max()))


def test_param_overrides_are_stored_in_the_bag_and_used_by_its_analysis(tmp_path,
                                                                         ros_domain):
    """run_loop --param values reach the bag: an overrides parameters file next to the
    node logs, stored by the recorder with config/'s files, shown in the report, and the
    analysis takes the controller's gains from it (not the config/ values)."""
    import json
    import yaml
    from ndsmc_analysis import analyze, signals
    from ndsmc_bag import bagmeta
    from ndsmc_core import params
    bags = tmp_path / 'bags'
    res = graph_util.run_loop(ros_domain, bags, 'ov', '--mode', 'dsmc', '--timing',
                              'lockstep', '--duration', '1',
                              '--param', 'controller:dsmc.lam:=[9.0, 2.0]',
                              '--param', 'neural_observer:eta:=1.5')
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    # --figures none (graph_util.run_loop): metrics and report, no figure
    assert (bags / 'ov' / 'metrics.json').is_file() and (bags / 'ov' / 'report.md').is_file()
    assert not list(bags.glob('ov/**/*.png'))
    ov = bags / 'ov.logs' / 'overrides.yaml'
    assert yaml.safe_load(ov.read_text()) == {
        'controller': {'ros__parameters': {'dsmc.lam': [9.0, 2.0]}},
        'neural_observer': {'ros__parameters': {'eta': 1.5}}}
    custom = bagmeta.read_metadata(bags / 'ov')['custom_data']
    # stored under its file name: the bag holds no absolute path of the machine
    assert custom['params:overrides.yaml'] == ov.read_text()
    assert json.loads(custom['params_files'])[-1] == 'overrides.yaml'
    assert not any(k.startswith('params:/') for k in custom)
    run = signals.read_run(bags / 'ov')
    assert analyze.run_controller(run).dsmc_lam == (9.0, 2.0)
    assert params.ControllerParams().dsmc_lam != (9.0, 2.0)      # not the default's
    assert 'overrides.yaml' in (bags / 'ov' / 'report.md').read_text()


def test_dt_sets_every_nodes_period_and_the_bag_records_it(tmp_path, ros_domain):
    """--dt 0.002: 500 steps a second, stamps 2 ms apart, dt in the bag and its analysis."""
    import numpy as np
    import yaml
    from ndsmc_analysis import signals
    from ndsmc_bag import bagmeta
    bags = tmp_path / 'bags'
    res = graph_util.run_loop(ros_domain, bags, 'dt', '--mode', 'dsmc', '--timing',
                              'lockstep', '--duration', '1', '--dt', '0.002')
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    ov = yaml.safe_load((bags / 'dt.logs' / 'overrides.yaml').read_text())
    assert {n: v['ros__parameters']['dt'] for n, v in ov.items()} == {
        'plant_sim': 0.002, 'neural_observer': 0.002, 'controller': 0.002}
    custom = bagmeta.read_metadata(bags / 'dt')['custom_data']
    assert custom['dt'] == '0.002'
    run = signals.read_run(bags / 'dt')
    assert run.dt == 0.002 and run.steps == 500
    t = run.signals['t']
    np.testing.assert_allclose(np.diff(t), 0.002, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(run.signals['v']))


def test_the_nodes_run_the_plan_and_the_plant_reports_its_progress(tmp_path, ros_domain):
    """Each node's command line is the plan's (ndsmc_core.runplan), the plant writes its
    progress to the status file run_loop shows it from, ``--view`` serves the run, and the
    analysis at the end draws the figures."""
    import shutil
    from ndsmc_core import runevents, runplan
    bags = tmp_path / 'bags'
    argv = ['--domain-id', str(ros_domain), '--bags-dir', str(bags), '--bag', 'pl',
            '--mode', 'dsmc_ltro', '--timing', 'real_time', '--duration', '3',
            '--param', 'recorder:rotate_s:=60.0', '--view', '0']
    res = graph_util.run_loop(ros_domain, bags, 'pl', *argv[6:], figures=True)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    # the analysis at the end draws the run's figures unless told --figures none
    assert len(list((bags / 'pl' / 'figures').glob('*.png'))) >= 10
    plan = runplan.plan_from_argv(argv, str(graph_util.ROOT), ros2=shutil.which('ros2')
                                  is not None)
    logs = bags / 'pl.logs'
    for node in plan.nodes:
        assert (logs / f'{node}.cmd').read_text() == ' '.join(plan.command(node)) + '\n'
    status = runevents.read_status(str(logs / 'plant_sim.status.json'))
    assert status['total'] == 3.0 and 0 < status['t'] <= 3.0 and status['step'] >= 1, status
    assert status['text'] == runevents.progress_text(status)
    # --view: the viewer served the run's topics and stopped with it
    assert 'viewer' in plan.nodes and 'run_loop: live view on free ports' in res.stdout
    viewer = (logs / 'viewer.log').read_text()
    assert re.search(r'serving \d+ topics on ws://127\.0\.0\.1:\d+', viewer), viewer
    offered = re.search(r'offered/refused/sent: .*/plant/state (\d+)/0/', viewer)
    assert offered and int(offered.group(1)) > 0, viewer[-2000:]
