"""The controller as a managed (lifecycle) node, driven through lifecycle_msgs services.

- configure with a bad parameter (a non-Hurwitz dsmc.k, only the core can judge it)
  fails with the core's message and creates no publisher;
- configure then activate starts the loop (commands for the states and estimates fed);
  while inactive nothing is published;
- deactivate publishes the safe command once and stops;
- activate again resumes bumplessly: the first command equals the safe command the plant
  got last, and the loop runs on;
- cleanup releases the publishers; the lifecycle state is on /diagnostics.
"""

import pytest

import graph_util
import rosgraph
from ndsmc import messages
from ndsmc_core import topics

pytestmark = [pytest.mark.graph]

EST = [0.0, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0]


class _Manager:
    """What `ros2 lifecycle set/get` does: lifecycle_msgs services of the controller."""

    def __init__(self, lst):
        from lifecycle_msgs.srv import ChangeState, GetState
        self.lst = lst
        self.change = lst.node.create_client(ChangeState, '/controller/change_state')
        self.get_cli = lst.node.create_client(GetState, '/controller/get_state')

    def ready(self):
        return self.lst.spin_for(60, lambda: self.change.service_is_ready()
                                 and self.get_cli.service_is_ready())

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


@pytest.fixture
def listener(ros_domain):
    lst = graph_util.Listener(ros_domain, topics=[topics.COMMAND.topic])
    from diagnostic_msgs.msg import DiagnosticArray
    lst.diag = []
    lst.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: lst.diag.extend({kv.key: kv.value for kv in s.values}
                                  for s in m.status if s.name.startswith('controller')), 10)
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
