"""params_ros.live_parameters in-process (rclpy, no other process): every refused live
change, whichever check refuses it (rclpy's descriptor range or read-only flag, the ROS
type, the core's rules), gets the core's message and reaches the node's refusal hook.

The graph test (tests/test_graph_live.py) proves the same through the parameter
services of the real nodes and their change log in the bag."""

import pytest


@pytest.fixture
def live_node(ros_domain):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from ndsmc import params_ros
    from ndsmc_core import params
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain, args=['probe'],
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('controller', context=ctx, start_parameter_services=False)
    specs = params.SPECS['controller']
    params_ros.declare_specs(node, specs, 'test')
    applied, refused = [], []

    def apply(changes, source):
        params.apply_changes(params.ControllerParams(), changes, source)
        applied.append(changes)

    cb = params_ros.live_parameters(node, specs, apply,
                                    lambda c, s, r: refused.append((c, s, r)))
    yield node, cb, applied, refused
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _set(node, **values):
    from rclpy.parameter import Parameter
    return node.set_parameters_atomically(
        [Parameter(n.replace('__', '.'), value=v) for n, v in values.items()])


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
    ({'ltro__phi': 1e12}, "'ltro.phi' = 1000000000000.0, 'ltro.mu' = 1.0 with 'dt'"),
])
def test_every_refused_change_has_the_core_reason_and_reaches_the_hook(live_node, values,
                                                                       says):
    node, _cb, applied, refused = live_node
    before = {n: node.get_parameter(n.replace('__', '.')).value for n in values}
    res = _set(node, **values)
    assert not res.successful and says in res.reason, res.reason
    assert res.reason.startswith('parameter service: ')
    assert [(s, r) for _c, s, r in refused] == [('parameter service', res.reason)]
    assert sorted(refused[0][0]) == sorted(n.replace('__', '.') for n in values)
    assert not applied
    for n, v in before.items():      # the node keeps its old value
        got = node.get_parameter(n.replace('__', '.')).value
        assert (list(got) if not isinstance(got, (str, float, int)) else got) == \
            (list(v) if not isinstance(v, (str, float, int)) else v)


def test_a_valid_change_is_applied_and_not_refused(live_node):
    from rclpy.parameter import Parameter
    node, _cb, applied, refused = live_node
    res = node.set_parameters([Parameter('h2', value=0.7)])
    assert [r.successful for r in res] == [True]
    assert applied == [{'h2': 0.7}] and not refused
    assert node.get_parameter('h2').value == 0.7


def test_after_stop_live_rclpy_alone_answers(live_node):
    from ndsmc import params_ros
    node, cb, applied, refused = live_node
    params_ros.stop_live(node, cb)
    res = _set(node, h2=-0.5)
    assert not res.successful and 'out of range' in res.reason   # rclpy's own check
    assert not refused
    res = _set(node, h2=0.9)         # no live callback: rclpy accepts, nothing applied
    assert res.successful and not applied


def test_a_plain_removal_of_the_callback_also_ends_the_precheck(live_node):
    node, cb, _applied, refused = live_node
    node.remove_on_set_parameters_callback(cb)
    res = _set(node, h2=-0.5)
    assert not res.successful and 'out of range' in res.reason and not refused
