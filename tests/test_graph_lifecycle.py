"""The managed (lifecycle) nodes, driven through lifecycle_msgs services.

The controller:

- configure with a bad parameter (a non-Hurwitz dsmc.k, only the core can judge it)
  fails with the core's message and creates no publisher;
- configure then activate starts the loop (commands for the states and estimates fed);
  while inactive nothing is published;
- deactivate publishes the safe command once and stops;
- activate again resumes bumplessly: the first command equals the safe command the plant
  got last, and the loop runs on;
- cleanup releases the publishers; the lifecycle state is on /diagnostics.

The neural observer and the plant simulator: configure with a bad parameter fails with
the core's message and the node publishes nothing (the same listener then hears a
healthy node of the same kind); configure then activate starts the estimates (the
plant's states); deactivate stops them (the plant does not advance while inactive);
activate again resumes (the observer restarts at the measured state, the plant at the
step after the last one published); cleanup releases the publishers.

run_loop.sh --manual-lifecycle: all three start unconfigured; driven with the
``lifecycle`` executable, plant first, the loop runs, is recorded, converges, and every
transition is in the bag's change log.
"""

import subprocess
import time

import pytest

import graph_util
import rosgraph
from ndsmc import messages
from ndsmc_core import runplan, topics

pytestmark = [pytest.mark.graph]

EST = [0.0, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0]


class _Manager:
    """What `ros2 lifecycle set/get` does: lifecycle_msgs services of one node."""

    def __init__(self, lst, node='controller'):
        from lifecycle_msgs.srv import ChangeState, GetState
        self.lst = lst
        self.change = lst.node.create_client(ChangeState, f'/{node}/change_state')
        self.get_cli = lst.node.create_client(GetState, f'/{node}/get_state')

    def ready(self):
        """Wait until both services answer, not only until their requests are matched.

        rmw_fastrtps sends a reply only if the service's reply writer has matched this
        client's reader within 100 ms of the request ("failed to send response
        (timeout)" otherwise, the reply lost for good); service_is_ready() tells only
        that the request path is matched. A GetState answered (read-only, so asking
        again is harmless) shows that the node has matched this client's reply
        readers, announced together with the change_state one.
        """
        from lifecycle_msgs.srv import GetState
        deadline = time.monotonic() + 60
        if not self.lst.spin_for(60, lambda: self.change.service_is_ready()
                                 and self.get_cli.service_is_ready()):
            return False
        while time.monotonic() < deadline:
            fut = self.get_cli.call_async(GetState.Request())
            if self.lst.spin_for(2, fut.done):
                return True
        return False

    def set(self, name):
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        tid = getattr(Transition, f'TRANSITION_{name.upper()}')
        fut = self.change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        assert self.lst.spin_for(20, fut.done)
        return fut.result().success

    def state(self):
        from lifecycle_msgs.srv import GetState
        fut = self.get_cli.call_async(GetState.Request())
        assert self.lst.spin_for(20, fut.done)
        return fut.result().current_state.label


def _listener(ros_domain, topic_list, node):
    lst = graph_util.Listener(ros_domain, topics=topic_list)
    from diagnostic_msgs.msg import DiagnosticArray
    lst.diag = []
    lst.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: lst.diag.extend({kv.key: kv.value for kv in s.values}
                                  for s in m.status if s.name.startswith(node)), 10)
    return lst


@pytest.fixture
def listener(ros_domain):
    lst = _listener(ros_domain, [topics.COMMAND.topic], 'controller')
    yield lst
    lst.close()


@pytest.fixture
def obs_listener(ros_domain):
    lst = _listener(ros_domain, [topics.ESTIMATE.topic, topics.WEIGHTS.topic],
                    'neural_observer')
    yield lst
    lst.close()


@pytest.fixture
def plant_listener(ros_domain):
    lst = _listener(ros_domain, [topics.STATE.topic, topics.UNCERTAINTY.topic,
                                 topics.PLANT_TIMING.topic], 'plant_sim')
    yield lst
    lst.close()


def _commands(lst):
    return lst.got[topics.COMMAND.topic]


def _publishers(lst, topic):
    lst.spin_for(0.5)
    return lst.node.count_publishers(topic)


def test_configure_with_a_bad_parameter_fails_and_publishes_nothing(listener, ros_domain,
                                                                      tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('controller', '-p', 'controller:autostart:=false',
                              '-p', 'controller:dsmc.k:=[10.0, -1.0, 0.1]')
    with graph_util.Spawned(cmd, env, tmp_path, 'ctrl') as sp:
        mgr = _Manager(listener)
        assert mgr.ready(), sp.stderr
        assert mgr.state() == 'unconfigured'
        assert not mgr.set('configure')
        assert mgr.state() == 'unconfigured'
        assert _publishers(listener, topics.COMMAND.topic) == 0
        assert _publishers(listener, topics.INTERNALS.topic) == 0
        assert sp.proc.poll() is None
        err = sp.stderr + sp.stdout
    assert "'dsmc.k'" in err and 'not positive' in err and 'configure failed' in err


def _feed(lst, k0, k1):
    for k in range(k0, k1):
        t = k * 0.01
        lst.publisher(topics.STATE.topic).publish(
            messages.to_msg(topics.STATE, [t, -0.5, 0.5]))
        lst.publisher(topics.ESTIMATE.topic).publish(
            messages.to_msg(topics.ESTIMATE, [t, -0.5, 0.5] + EST[2:]))
        lst.spin_for(0.01)


def test_lifecycle_configure_activate_deactivate_activate_cleanup(listener, ros_domain,
                                                                  tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('controller', '-p', 'controller:autostart:=false',
                              '-p', 'controller:input_timeout_s:=0.0')
    with graph_util.Spawned(cmd, env, tmp_path, 'ctrl') as sp:
        mgr = _Manager(listener)
        assert mgr.ready(), sp.stderr
        assert mgr.set('configure') and mgr.state() == 'inactive'
        assert _publishers(listener, topics.COMMAND.topic) == 1
        # inactive: subscribed, but nothing is published
        sub_ok = listener.spin_for(30, lambda: listener.node.count_subscribers(
            topics.STATE.topic) >= 1)
        assert sub_ok
        listener.spin_for(1.0)
        _feed(listener, 0, 5)
        listener.spin_for(1.0)
        assert _commands(listener) == []
        assert mgr.set('activate') and mgr.state() == 'active'
        _feed(listener, 5, 30)
        assert listener.spin_for(10, lambda: len(_commands(listener)) >= 25)
        active = list(_commands(listener))
        assert [round(r[0], 6) for r in active] == [round(k * 0.01, 6) for k in range(5, 30)]
        assert any(abs(r[1]) > 1e-6 for r in active)
        # deactivate: the safe command (0.0) once, stamped with the newest state
        assert mgr.set('deactivate') and mgr.state() == 'inactive'
        assert listener.spin_for(10, lambda: len(_commands(listener)) == len(active) + 1)
        safe = _commands(listener)[-1]
        assert safe == [pytest.approx(0.29), 0.0]
        _feed(listener, 30, 40)
        listener.spin_for(1.0)
        assert len(_commands(listener)) == len(active) + 1
        # activate again: resumes bumplessly from the safe command the plant got last
        assert mgr.set('activate')
        n = len(_commands(listener))
        _feed(listener, 40, 60)
        assert listener.spin_for(10, lambda: len(_commands(listener)) >= n + 20)
        resumed = _commands(listener)[n:]
        assert resumed[0][0] == pytest.approx(0.40)
        assert resumed[0][1] == pytest.approx(0.0, abs=1e-9)
        assert any(abs(r[1]) > 1e-6 for r in resumed[1:])
        assert listener.spin_for(5, lambda: any(d.get('lifecycle') == 'active'
                                                for d in listener.diag))
        assert mgr.set('deactivate') and mgr.set('cleanup')
        assert mgr.state() == 'unconfigured'
        assert listener.spin_for(10, lambda: listener.node.count_publishers(
            topics.COMMAND.topic) == 0)
        assert sp.proc.poll() is None, sp.stderr


# ------------------------------------------------------------------ neural observer

def _feed_observer(lst, k0, k1, x=(-0.5, 0.5)):
    """States k0..k1-1 and the command of each (v = 0.1), one period apart."""
    for k in range(k0, k1):
        t = k * 0.01
        lst.publisher(topics.STATE.topic).publish(
            messages.to_msg(topics.STATE, [t, x[0], x[1]]))
        lst.spin_for(0.005)
        lst.publisher(topics.COMMAND.topic).publish(
            messages.to_msg(topics.COMMAND, [t, 0.1]))
        lst.spin_for(0.005)


def _estimates(lst):
    return lst.got[topics.ESTIMATE.topic]


def _observer_cmd(*args):
    return graph_util.node_cmd('neural_observer', '-p', 'neural_observer:autostart:=false',
                               '-p', 'neural_observer:sync:=real_time', *args)


def _gone(lst, node):
    """Until the stopped node has left the graph (a new one's services are its own).

    A stopped managed node is listed until its participant's lease ends (docs/nodes.md):
    20 s by default, 10 s for a node started with the project's Fast DDS profile
    (:func:`_short_lease_env`).
    """
    return lst.spin_for(30, lambda: node not in lst.node.get_node_names())


def _short_lease_env(ros_domain):
    """A node's environment with config/fastdds.xml, as docs/nodes.md tells a user who
    starts a node by hand: its lease, so the wait in :func:`_gone`, is 10 s."""
    return rosgraph.ros_env(ros_domain, **{
        runplan.DDS_PROFILE_ENV: str(graph_util.ROOT / runplan.DDS_PROFILE)})


def _subscribed(lst, topic):
    return lst.spin_for(30, lambda: lst.node.count_subscribers(topic) >= 1)


def test_observer_configure_with_a_bad_parameter_fails_and_publishes_nothing(
        obs_listener, ros_domain, tmp_path):
    lst = obs_listener
    env = _short_lease_env(ros_domain)
    cmd = _observer_cmd('-p', 'neural_observer:Q:=[20.0, -30.0]')
    with graph_util.Spawned(cmd, env, tmp_path, 'obs_bad') as sp:
        mgr = _Manager(lst, 'neural_observer')
        assert mgr.ready(), sp.stderr
        assert not mgr.set('configure')
        assert mgr.state() == 'unconfigured'
        _feed_observer(lst, 0, 30)
        lst.spin_for(1.0)
        assert _publishers(lst, topics.ESTIMATE.topic) == 0
        assert _publishers(lst, topics.WEIGHTS.topic) == 0
        assert lst.node.count_subscribers(topics.STATE.topic) == 0
        assert all(not v for v in lst.got.values()) and not lst.diag
        assert sp.proc.poll() is None
        err = sp.stderr + sp.stdout
    assert "'Q'" in err and 'configure failed' in err, err
    assert _gone(lst, 'neural_observer')
    # The control: a healthy observer, driven the same way, is heard by this listener.
    with graph_util.Spawned(_observer_cmd(), env, tmp_path, 'obs_ok') as sp:
        mgr = _Manager(lst, 'neural_observer')
        assert mgr.ready(), sp.stderr
        assert mgr.set('configure') and mgr.set('activate'), sp.stderr
        assert _subscribed(lst, topics.STATE.topic)
        lst.spin_for(1.0)
        _feed_observer(lst, 0, 30)
        assert lst.spin_for(10, lambda: len(_estimates(lst)) >= 29), sp.stderr


def test_observer_lifecycle_stops_and_resumes_the_estimates(obs_listener, ros_domain,
                                                            tmp_path):
    lst = obs_listener
    env = rosgraph.ros_env(ros_domain)
    with graph_util.Spawned(_observer_cmd(), env, tmp_path, 'obs') as sp:
        mgr = _Manager(lst, 'neural_observer')
        assert mgr.ready(), sp.stderr
        assert mgr.set('configure') and mgr.state() == 'inactive'
        assert _subscribed(lst, topics.STATE.topic)
        lst.spin_for(1.0)
        _feed_observer(lst, 0, 10)
        lst.spin_for(1.0)
        assert _estimates(lst) == []                     # inactive: nothing published
        assert mgr.set('activate') and mgr.state() == 'active'
        _feed_observer(lst, 10, 40)
        assert lst.spin_for(10, lambda: len(_estimates(lst)) >= 29), sp.stderr
        first = list(_estimates(lst))
        assert round(first[0][0], 6) == 0.10              # from the first state fed
        # deactivate: the estimates stop
        assert mgr.set('deactivate') and mgr.state() == 'inactive'
        lst.spin_for(0.5)
        n = len(_estimates(lst))
        _feed_observer(lst, 40, 60)
        lst.spin_for(1.0)
        assert len(_estimates(lst)) == n
        # activate again, 2 s of stamps later at another state: a clean restart there
        assert mgr.set('activate')
        _feed_observer(lst, 260, 290, x=(0.3, -0.2))
        assert lst.spin_for(10, lambda: len(_estimates(lst)) >= n + 29), sp.stderr
        resumed = _estimates(lst)[n:]
        assert round(resumed[0][0], 6) == 2.60
        assert resumed[0][1:3] == [pytest.approx(0.3), pytest.approx(-0.2)]
        assert all(0 < b[0] - a[0] < 0.011 for a, b in zip(resumed, resumed[1:]))
        assert lst.spin_for(5, lambda: any(d.get('lifecycle') == 'active'
                                           and int(d.get('reinitialisations', 0)) >= 1
                                           for d in lst.diag))
        assert mgr.set('deactivate') and mgr.set('cleanup')
        assert mgr.state() == 'unconfigured'
        assert lst.spin_for(10, lambda: lst.node.count_publishers(
            topics.ESTIMATE.topic) == 0)
        assert sp.proc.poll() is None, sp.stderr


# ------------------------------------------------------------------ plant simulator

def _plant_cmd(lst, *args):
    return graph_util.node_cmd('plant_sim', '-p', 'plant_sim:autostart:=false',
                               '-p', f"plant_sim:wait_for:=['{lst.name}']",
                               '-p', 'plant_sim:settle_s:=0.2', *args)


def _states(lst):
    return lst.got[topics.STATE.topic]


def test_plant_configure_with_a_bad_parameter_fails_and_publishes_nothing(
        plant_listener, ros_domain, tmp_path):
    lst = plant_listener
    env = _short_lease_env(ros_domain)
    with graph_util.Spawned(_plant_cmd(lst, '-p', 'plant_sim:x0:=[1.0]'), env, tmp_path,
                            'plant_bad') as sp:
        mgr = _Manager(lst, 'plant_sim')
        assert mgr.ready(), sp.stderr
        assert not mgr.set('configure')
        assert mgr.state() == 'unconfigured'
        lst.spin_for(2.0)
        assert _publishers(lst, topics.STATE.topic) == 0
        assert all(not v for v in lst.got.values()) and not lst.diag
        assert sp.proc.poll() is None
        err = sp.stderr + sp.stdout
    assert "'x0'" in err and 'configure failed' in err, err
    assert _gone(lst, 'plant_sim')
    # The control: a healthy plant, driven the same way, is heard by this listener.
    with graph_util.Spawned(_plant_cmd(lst), env, tmp_path, 'plant_ok') as sp:
        mgr = _Manager(lst, 'plant_sim')
        assert mgr.ready(), sp.stderr
        assert mgr.set('configure') and mgr.set('activate'), sp.stderr
        assert lst.spin_for(30, lambda: len(_states(lst)) >= 10), sp.stderr
        assert _states(lst)[0][0] == 0.0


def test_plant_lifecycle_pauses_and_resumes_the_run(plant_listener, ros_domain, tmp_path):
    lst = plant_listener
    env = rosgraph.ros_env(ros_domain)
    with graph_util.Spawned(_plant_cmd(lst), env, tmp_path, 'plant') as sp:
        mgr = _Manager(lst, 'plant_sim')
        assert mgr.ready(), sp.stderr
        assert mgr.set('configure') and mgr.state() == 'inactive'
        assert _publishers(lst, topics.STATE.topic) == 1
        lst.spin_for(2.0)
        assert _states(lst) == []                        # inactive: no step
        assert mgr.set('activate') and mgr.state() == 'active'
        assert lst.spin_for(30, lambda: len(_states(lst)) >= 30), sp.stderr
        assert mgr.set('deactivate') and mgr.state() == 'inactive'
        lst.spin_for(0.5)
        n = len(_states(lst))
        last = _states(lst)[-1]
        lst.spin_for(1.5)
        assert len(_states(lst)) == n                    # paused: no state, no time
        assert lst.spin_for(5, lambda: any(d.get('lifecycle') == 'inactive'
                                           for d in lst.diag))
        assert mgr.set('activate')
        assert lst.spin_for(30, lambda: len(_states(lst)) >= n + 30), sp.stderr
        states = _states(lst)
        t = [round(r[0], 6) for r in states]
        assert t == [round(k * 0.01, 6) for k in range(len(t))]   # no step skipped
        # the state it resumed from is the one it paused at: nothing advanced meanwhile
        assert states[n][0] == pytest.approx(last[0] + 0.01)
        assert mgr.set('deactivate') and mgr.set('cleanup')
        assert mgr.state() == 'unconfigured'
        assert lst.spin_for(10, lambda: lst.node.count_publishers(topics.STATE.topic) == 0)
        assert sp.proc.poll() is None, sp.stderr


# ------------------------------------------------------------- run_loop, by hand

def _lifecycle_cli(node, transition, env):
    return subprocess.run([str(graph_util.PREFIX / 'lifecycle'), node, transition,
                           '--timeout', '60'], env=env, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.slow
def test_run_loop_manual_lifecycle_runs_once_the_operator_activated_every_node(
        tmp_path, ros_domain):
    import numpy as np
    from ndsmc_analysis.events import read_events
    env = rosgraph.ros_env(ros_domain)
    cmd = ['bash', str(graph_util.RUN_LOOP), '--mode', 'dsmc', '--timing', 'lockstep',
           '--duration', '4', '--manual-lifecycle', '--domain-id', str(ros_domain),
           '--bags-dir', str(tmp_path), '--bag', 'manual', *graph_util.NO_FIGURES]
    nodes = ('controller', 'neural_observer', 'plant_sim')
    plant_log = tmp_path / 'manual.logs' / 'plant_sim.log'
    with graph_util.Spawned(cmd, env, tmp_path / 'test_logs', 'run_loop') as sp:
        for node in nodes:
            res = _lifecycle_cli(node, 'get', env)
            assert res.returncode == 0, res.stderr + sp.stdout + sp.stderr
            assert res.stdout.strip() == f'/{node}: unconfigured', res.stdout
        # The operator, in an order that makes the plant wait: the plant first, the
        # controller last.
        for node, transition in (('plant_sim', 'configure'), ('plant_sim', 'activate'),
                                 ('neural_observer', 'configure'),
                                 ('controller', 'configure'),
                                 ('neural_observer', 'activate')):
            res = _lifecycle_cli(node, transition, env)
            assert res.returncode == 0, res.stderr + plant_log.read_text()[-3000:]
        time.sleep(3.0)      # longer than the plant's settle_s: it would have started
        assert 'graph ready' not in plant_log.read_text()
        res = _lifecycle_cli('controller', 'activate', env)
        assert res.returncode == 0 and res.stdout.strip() == '/controller: active', res
        rc = sp.wait(180)
        out, err = sp.stdout, sp.stderr
    assert rc == 0, out[-4000:] + err[-4000:]
    assert 'unconfigured: controller neural_observer plant_sim' in out
    assert 'lifecycle NODE configure' in out
    bag = tmp_path / 'manual'
    m = graph_util.metrics(bag)
    assert m['samples'] == 400
    assert m['messages_recorded'] == m['messages_expected']
    # the run, once started, is the loop's: lockstep equals ndsmc-sim
    graph = graph_util.read_signals(bag)
    offline = graph_util.offline_samples('dsmc', tmp_path / 'sim', duration=4)
    for c in ('x1', 'x2', 'x1hat', 'g1hat', 'v', 's1', 's2'):
        np.testing.assert_allclose(graph[c], offline[c], rtol=0, atol=1e-9, err_msg=c)
    # every transition is in the bag's change log
    got = {(e['node'], e['transition']) for e in read_events(bag)
           if e['kind'] == 'lifecycle'}
    assert got == {(n, t) for n in nodes for t in ('configure', 'activate')}, got
