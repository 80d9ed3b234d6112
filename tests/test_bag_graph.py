"""Recorder and replay on the real ndsmc graph (plant_sim, neural_observer, controller).

A 10 s lockstep run is recorded; its bag must hold every topic at 100 Hz with no gap,
read back alike by rosbags and by mcap + mcap-ros2-support. Replaying its /plant/state
and /controller/command into a fresh neural_observer must reproduce the recorded
/observer/estimate.
"""

import json
import signal
import subprocess
import time

import numpy as np
import pytest

import bag_helpers as bh
import rosgraph
from ndsmc_bag import bag_cli, bagmeta
from ndsmc_core import topics

CONFIG = bh.ROOT / 'config'
STEPS = 1000
LOOP_TOPICS = [t for t in topics.LAYOUTS]  # every contract topic is published by plant_sim

pytestmark = [pytest.mark.graph]


def params(node):
    return ['--params-file', CONFIG / 'common.yaml', '--params-file', CONFIG / f'{node}.yaml']


def start_recorder(procs, out, *extra):
    argv = [bh.exe('recorder'), '--ros-args', '-p', f'output:={out}', *extra]
    rec = procs.start(f'recorder_{out.name}', argv)
    procs.wait_log(rec, 'recording into')
    return rec


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """Bag of a 10 s lockstep DSMC run of the real graph, recorder stopped last."""
    tmp = tmp_path_factory.mktemp('lockstep')
    out = tmp / 'lockstep'
    sim = ['-p', 'use_sim_time:=true']
    with rosgraph.domain_id() as did:
        procs = bh.Procs(did, tmp / 'logs')
        try:
            rec = start_recorder(
                procs, out, *sim, '-p', "custom_data:=['mode=dsmc','timing=lockstep']",
                '-p', f"params_files:=['{CONFIG / 'common.yaml'}','{CONFIG / 'plant_sim.yaml'}',"
                f"'{CONFIG / 'neural_observer.yaml'}','{CONFIG / 'controller.yaml'}']")
            ctl = procs.start('controller', [bh.exe('controller'), '--ros-args',
                                             *params('controller'), *sim,
                                             '-p', 'controller:mode:=dsmc'])
            obs = procs.start('neural_observer', [bh.exe('neural_observer'), '--ros-args',
                                                  *params('neural_observer'), *sim])
            # plant_sim checks its own publishers' matches; the controller's and the
            # observer's publishers must be matched by the recorder too (DDS matching).
            for name in ('/controller/command', '/controller/internals',
                         '/observer/estimate', '/observer/weights'):
                procs.wait_log(rec, f'matched {name}: 1 publisher', timeout=30)
            ready = procs.python('ready', bh.ROOT / 'tests' / 'bag_call.py',
                                 '--until-success', '30', '/recorder/is_ready')
            assert ready.wait(60) == 0, procs.log(ready)
            plant = procs.start('plant_sim', [
                bh.exe('plant_sim'), '--ros-args', *params('plant_sim'), *sim,
                '-p', 'plant_sim:timing:=lockstep', '-p', 'plant_sim:duration:=10.0',
                '-p', "plant_sim:wait_for:=['neural_observer','controller','recorder']",
                '-p', 'plant_sim:wait_for_recorder:=recorder'])
            assert plant.wait(120) == 0, procs.log(plant)
            for p in (ctl, obs):
                procs.stop(p, signal.SIGINT)
            assert procs.stop(rec, signal.SIGINT) == 0, procs.log(rec)
        finally:
            procs.close()
    return out


def test_lockstep_run_holds_every_topic_at_100hz(lockstep_bag):
    assert bag_cli.verify(lockstep_bag) == []
    by_rosbags = bh.rosbags_counts(lockstep_bag)
    assert by_rosbags == bh.mcap_counts(lockstep_bag)
    for name in LOOP_TOPICS:
        stamps = bh.rosbags_stamps(lockstep_bag, name)
        assert len(stamps) == STEPS, name
        np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-9, err_msg=name)
        assert stamps[0] == 0.0
    assert by_rosbags['/clock'] >= STEPS
    meta = bagmeta.read_metadata(lockstep_bag)
    assert meta['custom_data']['recorder.use_sim_time'] == 'True'
    # Sim-time log times: the bag starts at the plant's t = 0.
    assert meta['starting_time']['nanoseconds_since_epoch'] < 1_000_000_000


@pytest.mark.parametrize('stepped', [False, True], ids=['plain', 'paused_and_stepped'])
def test_replay_into_fresh_observer_reproduces_estimate(lockstep_bag, ros_domain, tmp_path,
                                                        stepped):
    """Also when the replay starts paused, plays 21 messages one by one and resumes."""
    out = tmp_path / 'replayed'
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        rec = start_recorder(procs, out, '-p', "topics:=['/observer/estimate']")
        obs = procs.start('neural_observer', [bh.exe('neural_observer'), '--ros-args',
                                              *params('neural_observer'),
                                              '-p', 'neural_observer:sync:=lockstep',
                                              # A bag's log times come in bursts when the
                                              # recorder was descheduled: a deep queue.
                                              '-p', 'neural_observer:qos_depth:=1000'])
        procs.wait_log(rec, 'matched /observer/estimate: 1 publisher')
        play = procs.start('replay', [bh.exe('replay'), lockstep_bag, '--rate', '2',
                                      '--topics', '/plant/state', '/controller/command',
                                      '--wait-for-subscribers', '--delay', '1.0',
                                      *(['--start-paused'] if stepped else [])])
        if stepped:
            steps = procs.python('steps', bh.ROOT / 'tests' / 'bag_call.py',
                                 *['/replay/play_next'] * 21, '/replay/resume')
            assert steps.wait(120) == 0, procs.log(steps)
            assert procs.log(steps).count('/replay/play_next True') == 21
        assert play.wait(120) == 0, procs.log(play)
        assert f'published {2 * STEPS} messages' in procs.log(play)
        time.sleep(2.0)  # the observer works off its queue; the estimates reach the recorder
        procs.stop(obs, signal.SIGINT)
        assert procs.stop(rec, signal.SIGINT) == 0, procs.log(rec)
    finally:
        procs.close()
    recorded = np.array(bh.rosbags_rows(lockstep_bag, '/observer/estimate'))
    replayed = np.array(bh.rosbags_rows(out, '/observer/estimate'))
    assert replayed.shape == recorded.shape == (STEPS, topics.ESTIMATE.size)
    # Log-time order is DDS arrival order, not always stamp order (docs/bags.md): align by t.
    recorded = recorded[np.argsort(recorded[:, 0], kind='stable')]
    replayed = replayed[np.argsort(replayed[:, 0], kind='stable')]
    np.testing.assert_allclose(replayed, recorded, rtol=0, atol=1e-12)


def test_replay_controls_over_dds(lockstep_bag, ros_domain, tmp_path):
    """Each control of the replay node (services and live parameters), from another
    process: nothing plays while paused, play_next plays one message, a bad rate or
    seek is refused with its reason, seek and rate apply, pause holds, toggle resumes,
    and no message is lost or played twice."""
    stamps = bh.rosbags_logged_stamps(lockstep_bag, '/plant/state')
    procs = bh.Procs(ros_domain, tmp_path / 'logs')
    try:
        play = procs.start('replay', [bh.exe('replay'), lockstep_bag, '--topics', '/plant/state',
                                      '--start-paused'])
        probe = procs.python('probe', bh.ROOT / 'tests' / 'replay_probe.py', '/plant/state')
        assert probe.wait(180) == 0, procs.log(probe)
        assert play.wait(60) == 0, procs.log(play)
    finally:
        procs.close()
    got = json.loads(procs.log(probe).strip().splitlines()[-1])
    assert got['while_paused'] == []
    assert got['play_next'] == [[True, 'one more message']] * 3
    assert got['stepped'] == [t for _ns, t in stamps[:3]]
    assert got['is_paused'] == [True, 'paused']
    assert got['bad_rate'] == [False, 'rate must be finite and > 0, got -1.0']
    assert got['bad_seek'][0] is False
    assert got['bad_seek'][1].startswith('seek: 1e+300 s is outside the played part')
    assert got['rate'] == got['seek'] == [True, '']
    assert got['resume'] == [True, 'playing'] and got['pause'] == [True, 'paused']
    assert got['during_pause'] == []
    assert got['toggle'] == [True, 'playing']
    assert got['after_seek'] == [t for ns, t in stamps if ns >= 5_000_000_000]
    assert f'published {3 + len(got["after_seek"])} messages' in procs.log(play)


def test_replay_keys_in_a_terminal(lockstep_bag, ros_domain, tmp_path):
    """The keys of ros2 bag play in replay's terminal (a real pseudo-terminal as its
    controlling terminal): right arrow plays the next message while paused, up arrow
    raises the rate by 10 %, space resumes; the terminal's mode is restored at exit."""
    import fcntl
    import os
    import pty
    import termios
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)

    def own_terminal():
        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    log = tmp_path / 'replay.log'
    with open(log, 'w') as out:
        play = subprocess.Popen(
            [bh.exe('replay'), str(lockstep_bag), '--topics', '/plant/state', '--start-paused',
             '--playback-duration', '1.0'], stdin=slave, stdout=out, stderr=subprocess.STDOUT,
            env=rosgraph.ros_env(ros_domain), cwd=bh.ROOT, preexec_fn=own_terminal)
    try:
        def wait_for(text, count=1):
            deadline = time.monotonic() + 30
            while log.read_text().count(text) < count:
                assert play.poll() is None and time.monotonic() < deadline, log.read_text()
                time.sleep(0.05)

        wait_for('keys: space pause/resume')
        for i, (key, text) in enumerate([(b'\x1b[C', 'play_next: paused, rate 1'),
                                         (b'\x1b[C', 'play_next: paused, rate 1'),
                                         (b'\x1b[A', 'faster: paused, rate 1.1'),
                                         (b' ', 'toggle_paused: playing, rate 1.1')]):
            os.write(master, key)
            wait_for(text, 2 if i == 1 else 1)
        assert play.wait(60) == 0, log.read_text()
        after = termios.tcgetattr(slave)
    finally:
        if play.poll() is None:
            play.kill()
        os.close(master)
        os.close(slave)
    assert after == before
    expected = sum(1 for ns, _t in bh.rosbags_logged_stamps(lockstep_bag, '/plant/state')
                   if ns <= 1_000_000_000)
    assert f'published {expected} messages' in log.read_text()


def test_run_loop_lockstep_records_every_topic(ros_domain, tmp_path):
    """scripts/run_loop.sh --timing lockstep records a complete, gapless bag."""
    steps = 300
    res = subprocess.run(
        ['bash', bh.ROOT / 'scripts' / 'run_loop.sh', '--timing', 'lockstep',
         '--duration', str(steps * 0.01), '--bags-dir', tmp_path, '--bag', 'rl',
         '--domain-id', str(ros_domain), '--figures', 'none'],
        capture_output=True, text=True, timeout=300, start_new_session=True)
    bag = tmp_path / 'rl'
    assert (bag / 'metadata.yaml').is_file(), res.stdout + res.stderr
    assert bag_cli.verify(bag) == []
    assert bh.rosbags_counts(bag) == bh.mcap_counts(bag)
    for name in LOOP_TOPICS:
        assert len(bh.rosbags_stamps(bag, name)) == steps, name
    custom = bagmeta.read_metadata(bag)['custom_data']
    assert custom['mode'] == 'dsmc' and custom['timing'] == 'lockstep'
