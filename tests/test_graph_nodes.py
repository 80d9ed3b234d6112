"""Single nodes on the real graph: parameter validation and input validation.

- Invalid parameters (from a file or -p): the node exits with status 2, its message
  names the parameter, and it publishes nothing: a listener spins for as long as the
  refused node lives (and a little after), and the same listener, spun the same way,
  then receives a healthy plant_sim's states, so the "nothing" is an observation.
- Non-finite, wrong-size or wrongly labelled input is dropped (and warned about); no
  output ever carries a NaN, and valid input keeps being served.
"""

import math
import time

import pytest

import graph_util
import rosgraph
from ndsmc import messages
from ndsmc_core import topics

pytestmark = [pytest.mark.graph]


@pytest.fixture
def listener(ros_domain):
    lst = graph_util.Listener(ros_domain)
    yield lst
    lst.close()


def _bad_yaml(tmp_path, node, body):
    path = tmp_path / f'{node}_bad.yaml'
    path.write_text(f'{node}:\n  ros__parameters:\n{body}')
    return path


def _spin_while_alive(listener, sp, timeout=60.0):
    """Spin ``listener`` until the process of ``sp`` has ended (then 0.5 s more)."""
    assert listener.spin_for(timeout, lambda: sp.proc.poll() is not None), 'node did not end'
    listener.spin_for(0.5)
    return sp.proc.returncode


def _assert_listener_sees_a_healthy_node(listener, ros_domain, tmp_path):
    """The control of a "publishes nothing": a plant_sim that does publish (0.3 s of real
    time, waiting for the listener only) is heard by the same listener spun the same way."""
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('plant_sim', '-p', f"plant_sim:wait_for:=['{listener.name}']",
                              '-p', 'plant_sim:settle_s:=0.2', '-p', 'plant_sim:duration:=0.3')
    with graph_util.Spawned(cmd, env, tmp_path / 'healthy', 'plant_sim') as sp:
        rc = _spin_while_alive(listener, sp)
        err = sp.stderr
    assert rc == 0, err
    states = listener.got[topics.STATE.topic]
    assert len(states) >= 1 and states[0][0] == 0.0, (len(states), err[-2000:])


CASES = [
    # (executable, extra ros args, what the message must name)
    ('plant_sim', ['-p', 'dt:=-0.01'], "'dt'"),
    ('plant_sim', ['-p', 'plant_sim:x0:=[1.0]'], "'x0'"),
    ('neural_observer', ['-p', 'neural_observer:eta:=-1.0'], "'eta'"),
    ('neural_observer', ['-p', 'neural_observer:law:=magic'], "'law'"),
    ('controller', ['-p', 'controller:mode:=pid'], "'mode'"),
    ('controller', ['-p', 'controller:h1:=2'], "'h1'"),          # integer for a double
    ('controller', ['-p', 'controller:gain_typo:=1.0'], "'gain_typo'"),
]


@pytest.mark.parametrize('exe,args,named', CASES)
def test_invalid_parameter_exits_2_naming_it_and_publishes_nothing(
        listener, ros_domain, tmp_path, exe, args, named):
    env = rosgraph.ros_env(ros_domain)
    with graph_util.Spawned(graph_util.node_cmd(exe, *args), env, tmp_path, exe) as sp:
        rc = _spin_while_alive(listener, sp)
        err = sp.stderr
    assert rc == 2, err
    assert named in err, err
    assert all(not v for v in listener.got.values()), listener.got
    _assert_listener_sees_a_healthy_node(listener, ros_domain, tmp_path)


def test_invalid_value_in_a_params_file_names_the_file(listener, ros_domain, tmp_path):
    bad = _bad_yaml(tmp_path, 'neural_observer', '    rho: -3.0\n')
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('neural_observer', '--params-file', str(bad))
    with graph_util.Spawned(cmd, env, tmp_path, 'obs') as sp:
        rc = _spin_while_alive(listener, sp)
        err = sp.stderr
    assert rc == 2, err
    assert "'rho'" in err and str(bad) in err, err
    assert all(not v for v in listener.got.values()), listener.got
    _assert_listener_sees_a_healthy_node(listener, ros_domain, tmp_path)


def _pub(listener, layout, data, label=None):
    msg = messages.to_msg(layout, data) if len(data) == layout.size else None
    if msg is None:
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=layout.label, size=len(data),
                                              stride=len(data))]
        msg.data = [float(v) for v in data]
    if label is not None:
        msg.layout.dim[0].label = label
    listener.publisher(layout.topic).publish(msg)


def _wait_matched(listener, topic, node, timeout=30):
    """Wait until ``node`` subscribes ``topic`` and our publisher is matched with it."""
    pub = listener.publisher(topic)

    def ready():
        subs = listener.node.get_subscriptions_info_by_topic(topic)
        return (any(i.node_name == node for i in subs)
                and pub.get_subscription_count() >= len(subs))
    assert listener.spin_for(timeout, ready), f'{node} never subscribed {topic}'
    listener.spin_for(0.5)


def _all_finite(rows):
    return all(math.isfinite(v) for row in rows for v in row)


def test_observer_drops_bad_input_and_never_outputs_nan(listener, ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('neural_observer', '-p', 'neural_observer:sync:=real_time')
    with graph_util.Spawned(cmd, env, tmp_path, 'obs') as sp:
        _wait_matched(listener, topics.STATE.topic, 'neural_observer')
        _wait_matched(listener, topics.COMMAND.topic, 'neural_observer')
        est = listener.got[topics.ESTIMATE.topic]
        _pub(listener, topics.STATE, [0.0, -1.0, 3.0])
        assert listener.spin_for(10, lambda: len(est) >= 1)
        _pub(listener, topics.COMMAND, [0.0, 1.5])
        _pub(listener, topics.STATE, [0.01, math.nan, 3.0])        # non-finite
        _pub(listener, topics.STATE, [0.01, -1.0])                 # wrong size
        _pub(listener, topics.STATE, [0.01, -1.0, 3.0], label='a,b,c')   # wrong label
        _pub(listener, topics.COMMAND, [0.01, math.inf])           # non-finite command
        _pub(listener, topics.STATE, [0.01, -0.98, 3.01])          # valid again
        assert listener.spin_for(10, lambda: len(est) >= 2)
        listener.spin_for(0.5)
        assert sp.proc.poll() is None, sp.stderr
        err = sp.stderr
    assert [row[0] for row in est] == [0.0, 0.01]
    assert _all_finite(est) and _all_finite(listener.got[topics.WEIGHTS.topic])
    assert 'dropped' in err and 'non-finite' in err and 'label' in err, err


def test_controller_drops_bad_input_and_never_outputs_nan(listener, ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    # The watchdog is off here: this test holds the inputs back on purpose (the
    # watchdog's safe command would answer t=0.01); test_graph_badinput.py tests it.
    cmd = graph_util.node_cmd('controller', '-p', 'controller:mode:=dsmc',
                              '-p', 'controller:input_timeout_s:=0.0')
    with graph_util.Spawned(cmd, env, tmp_path, 'ctrl') as sp:
        _wait_matched(listener, topics.STATE.topic, 'controller')
        _wait_matched(listener, topics.ESTIMATE.topic, 'controller')
        cmds = listener.got[topics.COMMAND.topic]
        good_est = [0.0, 0.0, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0]
        _pub(listener, topics.STATE, [0.0, -1.0, 3.0])
        _pub(listener, topics.ESTIMATE, good_est)
        assert listener.spin_for(10, lambda: len(cmds) >= 1)
        _pub(listener, topics.STATE, [0.01, -1.0, 3.0])
        _pub(listener, topics.ESTIMATE, [0.01] + [math.nan] * 8)   # non-finite estimate
        _pub(listener, topics.ESTIMATE, [0.01, 0.0, 0.0])          # wrong size
        listener.spin_for(1.0)
        assert len(cmds) == 1, cmds                                 # nothing for t=0.01
        _pub(listener, topics.STATE, [0.02, -0.9, 2.9])
        _pub(listener, topics.ESTIMATE, [0.02] + good_est[1:])
        assert listener.spin_for(10, lambda: len(cmds) >= 2)
        listener.spin_for(0.5)
        assert sp.proc.poll() is None, sp.stderr
        err = sp.stderr
    assert [row[0] for row in cmds] == [0.0, 0.02]
    assert _all_finite(cmds) and _all_finite(listener.got[topics.INTERNALS.topic])
    assert 'dropped' in err, err


def test_plant_ignores_bad_commands_and_advances_on_valid_ones(listener, ros_domain,
                                                               tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd(
        'plant_sim', '-p', 'plant_sim:timing:=lockstep', '-p', 'plant_sim:duration:=0.03',
        '-p', "plant_sim:wait_for:=['test_listener']", '-p', 'plant_sim:settle_s:=0.2')
    states = listener.got[topics.STATE.topic]
    with graph_util.Spawned(cmd, env, tmp_path, 'plant') as sp:
        listener.publisher(topics.COMMAND.topic)
        assert listener.spin_for(30, lambda: len(states) >= 1), sp.stderr
        _pub(listener, topics.COMMAND, [0.0, math.nan])
        _pub(listener, topics.COMMAND, [0.0, 1.0, 2.0])
        listener.spin_for(1.0)
        assert len(states) == 1                        # bad commands do not advance it
        for k in range(3):
            _pub(listener, topics.COMMAND, [states[-1][0], 0.5])
            assert listener.spin_for(10, lambda: len(states) >= k + 2 or sp.proc.poll()
                                     is not None)
        rc = sp.wait(30)
        err = sp.stderr
    assert rc == 0, err
    assert [row[0] for row in states] == [0.0, 0.01, 0.02]
    assert _all_finite(states) and _all_finite(listener.got[topics.UNCERTAINTY.topic])
    timing = listener.got[topics.PLANT_TIMING.topic]
    assert [row[0] for row in timing] == [0.0, 0.01, 0.02]
    assert 'dropped' in err, err


def test_read_only_parameters_are_refused_and_described(listener, ros_domain, tmp_path):
    """A read-only parameter cannot be set at run time; its descriptor says why, and the
    live ones carry their range and rule (what ``ros2 param describe`` shows)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    env = rosgraph.ros_env(ros_domain)
    with graph_util.Spawned(graph_util.node_cmd('controller'), env, tmp_path, 'ctrl') as sp:
        cli = listener.node.create_client(SetParameters, '/controller/set_parameters')
        desc = listener.node.create_client(DescribeParameters,
                                           '/controller/describe_parameters')
        assert listener.spin_for(30, cli.service_is_ready), sp.stderr
        req = SetParameters.Request(parameters=[Parameter(
            name='dt', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                            double_value=0.02))])
        fut = cli.call_async(req)
        assert listener.spin_for(10, fut.done)
        res = fut.result().results[0]
        assert not res.successful and 'read-only' in res.reason and 'dt' in res.reason
        assert listener.spin_for(10, desc.service_is_ready)
        fut = desc.call_async(DescribeParameters.Request(names=['dt', 'h1', 'v_max']))
        assert listener.spin_for(10, fut.done)
        dt, h1, vmax = fut.result().descriptors
        assert dt.read_only and 'Read-only: the step of the plant' in dt.description
        assert not h1.read_only and 'Live' in h1.description
        assert h1.floating_point_range[0].from_value > 0.0
        assert vmax.floating_point_range[0].from_value == 0.0
        assert 'finite and > 0' in h1.additional_constraints
        assert sp.proc.poll() is None


def test_qos_overrides_are_refused_by_name(ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd(
        'controller', '-p', 'qos_overrides./controller/command.publisher.depth:=5')
    with graph_util.Spawned(cmd, env, tmp_path, 'ctrl') as sp:
        assert sp.wait(60) == 2
        assert 'qos_overrides' in sp.stderr and 'qos_depth' in sp.stderr, sp.stderr