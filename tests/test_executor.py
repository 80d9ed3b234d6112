"""ndsmc.executor: the nodes' executor (rclpy's EventsExecutor), in-process over real DDS.

Each feature the nodes rely on is exercised on the executor they spin in, driven as
they drive it (``spin_step`` from a loop): steady timers, subscriptions in order, raw
subscriptions with extra takes from the callback (the recorder), the parameter and
lifecycle services, a bounded wait when nothing comes, and the choice of executor.
"""

import time

import pytest

from ndsmc import executor


@pytest.fixture
def ros(ros_domain, monkeypatch):
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    monkeypatch.delenv('NDSMC_EXECUTOR', raising=False)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    ex = executor.make_executor(context=ctx)
    nodes = []

    def node(name, cls=None, **kw):
        n = (cls or Node)(name, context=ctx, **kw)
        ex.add_node(n)
        nodes.append(n)
        return n
    yield ctx, ex, node
    ex.shutdown()
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _spin_until(ex, cond, timeout=20.0):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        executor.spin_step(ex)
    return cond()


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_the_choice_is_events_by_default_and_rclpys_own_on_request():
    assert executor.executor_choice({}) == 'events'
    assert executor.executor_choice({'NDSMC_EXECUTOR': 'rclpy'}) == 'rclpy'
    with pytest.raises(ValueError, match="NDSMC_EXECUTOR='lean': expected one of events, rclpy"):
        executor.executor_choice({'NDSMC_EXECUTOR': 'lean'})


def test_the_nodes_spin_in_the_events_executor(ros):
    from rclpy.executors import SingleThreadedExecutor
    _ctx, ex, _node = ros
    assert not isinstance(ex, SingleThreadedExecutor)
    assert type(ex).__name__ == 'EventsExecutor'


def test_messages_in_order_steady_timers_and_parameter_services(ros):
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64MultiArray
    _ctx, ex, node = ros
    a = node('ev_a')
    b = node('ev_b')
    b.declare_parameter('gain', 1.0)
    got, ticks = [], []
    pub = a.create_publisher(Float64MultiArray, '/ev/x', _qos())
    b.create_subscription(Float64MultiArray, '/ev/x', lambda m: got.append(m.data[0]),
                          _qos())
    steady = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
    b.create_timer(0.01, lambda: ticks.append(1), clock=steady)
    assert _spin_until(ex, lambda: pub.get_subscription_count() == 1)
    end = time.monotonic() + 60
    for i in range(200):
        pub.publish(Float64MultiArray(data=[float(i)]))
        while len(got) <= i and time.monotonic() < end:
            executor.spin_step(ex)
    assert got == [float(i) for i in range(200)]      # every message, in order
    n = len(ticks)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_step(ex)
    assert len(ticks) >= n + 3                        # the steady timer runs too
    cli = a.create_client(SetParameters, '/ev_b/set_parameters')
    assert _spin_until(ex, cli.service_is_ready)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=3.0)
    fut = cli.call_async(SetParameters.Request(parameters=[Parameter(name='gain',
                                                                     value=value)]))
    assert _spin_until(ex, fut.done)
    assert fut.result().results[0].successful and b.get_parameter('gain').value == 3.0


def test_raw_subscriptions_with_takes_from_the_callback_lose_nothing(ros):
    """The recorder's pattern: the callback takes what else is queued on its handle."""
    from std_msgs.msg import Float64MultiArray
    _ctx, ex, node = ros
    a = node('ev_raw')
    seen = []
    holder = {}

    def on_message(data):
        seen.append(data)
        sub = holder['sub']
        for _ in range(100):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                break
            seen.append(taken[0])

    holder['sub'] = a.create_subscription(Float64MultiArray, '/ev/raw', on_message,
                                          _qos(), raw=True)
    pub = a.create_publisher(Float64MultiArray, '/ev/raw', _qos())
    assert _spin_until(ex, lambda: pub.get_subscription_count() == 1)
    for i in range(500):
        pub.publish(Float64MultiArray(data=[float(i)]))
        if i % 50 == 49:
            executor.spin_step(ex)
    assert _spin_until(ex, lambda: len(seen) >= 500, timeout=10.0)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_step(ex)
    from rclpy.serialization import deserialize_message
    values = [deserialize_message(d, Float64MultiArray).data[0] for d in seen]
    assert values == [float(i) for i in range(500)]   # once each, in order


def test_lifecycle_transitions_through_the_service(ros):
    from lifecycle_msgs.srv import ChangeState
    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

    class Managed(LifecycleNode):
        configured = False

        def on_configure(self, state):
            self.configured = True
            return TransitionCallbackReturn.SUCCESS

    _ctx, ex, node = ros
    managed = node('ev_lc', cls=Managed)
    operator = node('ev_operator')
    cli = operator.create_client(ChangeState, '/ev_lc/change_state')
    assert _spin_until(ex, cli.service_is_ready)
    req = ChangeState.Request()
    req.transition.id = 1      # configure
    fut = cli.call_async(req)
    assert _spin_until(ex, fut.done)
    assert fut.result().success and managed.configured


def test_a_step_returns_within_its_timeout_when_nothing_comes(ros):
    _ctx, ex, node = ros
    node('ev_idle')
    t0 = time.monotonic()
    executor.spin_step(ex)
    assert 0.5 * executor.STEP_TIMEOUT_S <= time.monotonic() - t0 < 5.0
