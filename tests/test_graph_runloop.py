"""scripts/run_loop.sh as a user meets it: bad arguments, a node dying mid-run."""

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
        victims = [p for p in psutil.Process(sp.proc.pid).children()
                   if any(a.endswith('/controller') for a in p.cmdline())]
        assert len(victims) == 1, [p.cmdline() for p in psutil.Process(sp.proc.pid).children()]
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
