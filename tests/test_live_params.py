"""ndsmc.live_params in-process: a real rclpy node, its real parameter services and
``set_parameters``, a real core target and the node's change log.

Every refused live change, whichever check refuses it (rclpy's descriptor range or
read-only flag, the ROS type, the core's rules), carries the core's message, is a
``refused`` event and queues nothing; an accepted one is queued by the post-set
callback and applied at the target's next step; a change the schedule made is shown as
the parameter's value without being queued again. The last test pins the order of
rclpy's hooks that the refusal ahead of the descriptor checks relies on.

The graph test (tests/test_graph_live.py) proves the same through the real nodes'
parameter services and their change log in the bag.
"""

import pytest


@pytest.fixture
def ros(ros_domain):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain, args=['probe'],
               signal_handler_options=SignalHandlerOptions.NO)
    nodes = []

    def node(name, **kw):
        n = rclpy.create_node(name, context=ctx, **kw)
        nodes.append(n)
        return n

    yield ctx, node
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _served(ros, node_name, **kw):
    """A node of ``node_name`` with its specs declared, served to a real core target."""
    from ndsmc import live_params, node_support, params_ros
    from ndsmc_core import controllers, observer, params

    class Log(node_support.EventLog):
        """The node's real change log, which also keeps what it published."""

        def __init__(self, node):
            super().__init__(node)
            self.seen = []

        def publish(self, event):
            self.seen.append(dict(event))
            super().publish(event)

    _ctx, make = ros
    node = make(node_name, **kw)
    params_ros.declare_specs(node, params.SPECS[node_name], 'test')
    target = (controllers.SwitchingController() if node_name == 'controller'
              else observer.NeuralObserver())
    log = Log(node)
    live = live_params.LiveParameters(node, params.SPECS[node_name], target, log,
                                      lambda: 1.25)
    return node, target, log, live


def _set(node, **values):
    from rclpy.parameter import Parameter
    return node.set_parameters_atomically(
        [Parameter(n.replace('__', '.'), value=v) for n, v in values.items()])


def _plain(v):
    return v if isinstance(v, (str, float, int)) else list(v)


@pytest.mark.parametrize('values, says', [
    # out of the descriptor's floating_point_range: rclpy would refuse before any callback
    ({'h2': -0.5}, "parameter 'h2' = -0.5 is refused: not positive (rule: finite and > 0)"),
    # read-only descriptor: rclpy would refuse before any callback
    ({'dt': 0.02}, "parameter 'dt' = 0.02 is refused: read-only, the step of the plant"),
    # another ROS type: rclpy would refuse before any callback
    ({'h1': 3}, "parameter 'h1' = 3 is refused: not a double (write numbers with a "
                'decimal point, e.g. 2.0)'),
    # the core's own rules, in the on-set callback
    ({'mode': 'pid'}, "parameter 'mode' = 'pid' is refused: unknown value, expected one of "
                      'smc, dsmc, dsmc_ltro'),
    ({'dsmc__k': [10.0, -1.0, 0.1]}, "parameter 'dsmc.k' = [10.0, -1.0, 0.1] is refused: "
                                     'not positive'),
    # a cross-field rule (LTRO stability with mu and dt)
    ({'ltro__phi': 1e12}, "'ltro.phi' = 1000000000000.0, 'ltro.mu' = 1.0 with 'dt'"),
])
def test_a_refusal_carries_the_core_message_is_logged_and_queues_nothing(ros, values, says):
    node, ctrl, log, _live = _served(ros, 'controller', start_parameter_services=False)
    names = [n.replace('__', '.') for n in values]
    before = {n: _plain(node.get_parameter(n).value) for n in names}
    res = _set(node, **values)
    assert not res.successful and says in res.reason, res.reason
    assert res.reason.startswith('parameter service: ')
    assert ctrl.pending is None and ctrl.params == ctrl.initial_params
    assert [(e['kind'], e['t'], e['source'], e['reason']) for e in log.seen] == \
        [('refused', 1.25, 'parameter service', res.reason)]
    assert sorted(log.seen[0]['changes']) == sorted(names)
    assert {n: _plain(node.get_parameter(n).value) for n in names} == before


def test_a_refusal_through_the_set_parameters_service(ros):
    """What ``ros2 param set`` does: a SetParameters request to the node's service."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    node, ctrl, log, _live = _served(ros, 'controller')
    ctx, make = ros
    client_node = make('probe_client')
    cli = client_node.create_client(SetParameters, '/controller/set_parameters')
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(client_node)
    assert cli.wait_for_service(timeout_sec=10.0)

    def call(name, value):
        fut = cli.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        assert fut.done()
        (res,) = fut.result().results
        return res

    res = call('h2', -0.5)
    assert not res.successful
    assert res.reason == ("parameter service: parameter 'h2' = -0.5 is refused: not "
                          'positive (rule: finite and > 0)')
    assert [e['reason'] for e in log.seen] == [res.reason] and ctrl.pending is None
    res = call('h2', 0.7)
    assert res.successful and ctrl.pending.h2 == 0.7 and ctrl.params.h2 == 0.5
    assert node.get_parameter('h2').value == 0.7
    ex.shutdown()


def test_post_set_queues_for_the_next_step_and_changes_accumulate(ros):
    from rclpy.parameter import Parameter
    node, obs, log, live = _served(ros, 'neural_observer', start_parameter_services=False)
    res = node.set_parameters([Parameter('eta', value=2.5)])
    assert [r.successful for r in res] == [True]
    from ndsmc_core import params
    assert obs.params.eta == params.ObserverParams().eta and obs.pending.eta == 2.5  # queued
    assert _set(node, rho=4.0).successful
    assert obs.pending.eta == 2.5 and obs.pending.rho == 4.0
    live.after_step()                   # no step yet: nothing applied, nothing logged
    assert not log.seen
    obs.step(0.0, [0.1, 0.0], None)
    assert (obs.params.eta, obs.params.rho, obs.pending) == (2.5, 4.0, None)
    live.after_step()
    assert [(e['kind'], e['changes'], e['source']) for e in log.seen] == \
        [('retune', {'eta': 2.5, 'rho': 4.0}, 'parameter service')]
    live.after_step()                   # each event is logged once
    assert len(log.seen) == 1


def test_a_change_that_breaks_a_rule_on_top_of_the_queued_one_is_refused(ros):
    from ndsmc_core import params
    node, ctrl, log, _live = _served(ros, 'controller', start_parameter_services=False)
    assert _set(node, ltro__mu=0.5).successful
    res = _set(node, ltro__phi=1e12)
    assert not res.successful and "'ltro.mu' = 0.5 with 'dt'" in res.reason, res.reason
    assert ctrl.pending.ltro_mu == 0.5 and ctrl.pending.ltro_phi == \
        params.ControllerParams().ltro_phi
    assert [e['kind'] for e in log.seen] == ['refused']


def test_a_scheduled_change_is_shown_as_the_value_and_not_queued_again(ros):
    from ndsmc_core.loop import SCHEDULE_SOURCE
    node, obs, log, live = _served(ros, 'neural_observer', start_parameter_services=False)
    obs.change({'eta': 2.5}, f"{SCHEDULE_SOURCE} '0.0: eta=2.5'", at=0.0)
    obs.step(0.0, [0.1, 0.0], None)
    live.after_step()
    assert node.get_parameter('eta').value == 2.5       # what ros2 param get shows
    assert obs.pending is None and obs.params.eta == 2.5
    assert [(e['kind'], e['changes']) for e in log.seen] == [('retune', {'eta': 2.5})]
    obs.step(0.01, [0.1, 0.0], 0.0)
    live.after_step()
    assert len(obs.events) == 1 and len(log.seen) == 1


def test_after_close_rclpy_alone_answers(ros):
    node, ctrl, log, live = _served(ros, 'controller', start_parameter_services=False)
    live.close()
    res = _set(node, h2=-0.5)
    assert not res.successful and 'out of range' in res.reason   # rclpy's own check
    res = _set(node, h2=0.9)          # nothing serves: rclpy accepts, nothing queued
    assert res.successful and ctrl.pending is None and not log.seen


def test_rclpy_hook_order_that_the_refusal_ahead_relies_on(ros):
    """rclpy (7.1.6, pinned) checks the descriptors on the pre-set callback's list.

    ``LiveParameters._hand_refusal_to_on_set`` relies on it: the list a pre-set callback
    returns, not the one asked for, is what rclpy checks against the descriptors and
    hands, the same objects, to the on-set callback; the post-set callback follows only a
    successful set. Without a pre-set callback, rclpy refuses out of range with its own
    message. If a new rclpy changes any of this, this test fails.
    """
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, \
        SetParametersResult
    from rclpy.parameter import Parameter
    _ctx, make = ros
    node = make('hooks', start_parameter_services=False)
    rng = [FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]
    node.declare_parameter('a', 0.5, ParameterDescriptor(floating_point_range=rng))
    node.declare_parameter('b', 0.25)
    res = node.set_parameters_atomically([Parameter('a', value=2.0)])
    assert not res.successful and 'out of range' in res.reason     # rclpy's own refusal

    calls = []
    stand_in = node.get_parameter('b')

    def pre(parameters):
        calls.append(('pre', [p.name for p in parameters]))
        return [stand_in]

    def on(parameters):
        calls.append(('on', [p is stand_in for p in parameters]))
        return SetParametersResult(successful=on.ok, reason='from on-set')

    def post(parameters):
        calls.append(('post', [p is stand_in for p in parameters]))

    node.add_pre_set_parameters_callback(pre)
    node.add_on_set_parameters_callback(on)
    node.add_post_set_parameters_callback(post)
    on.ok = False
    res = node.set_parameters_atomically([Parameter('a', value=2.0)])
    assert (res.successful, res.reason) == (False, 'from on-set')
    assert calls == [('pre', ['a']), ('on', [True])]
    calls.clear()
    on.ok = True
    res = node.set_parameters_atomically([Parameter('a', value=2.0)])
    assert res.successful
    assert calls == [('pre', ['a']), ('on', [True]), ('post', [True])]
    assert node.get_parameter('a').value == 0.5 and node.get_parameter('b').value == 0.25
