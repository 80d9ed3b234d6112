"""ndsmc.executor.LeanExecutor, in-process over real DDS (rclpy, one process): it runs
what rclpy's SingleThreadedExecutor runs, in the same order, builds a wait set only when
the entities change, and lets go of destroyed entities."""

import time

import pytest


@pytest.fixture
def ros(ros_domain):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    from ndsmc.executor import LeanExecutor
    ex = LeanExecutor(context=ctx)
    nodes = []

    def node(name, **kw):
        n = rclpy.create_node(name, context=ctx, **kw)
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
        ex.spin_once(timeout_sec=0.05)
    return cond()


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_make_executor_is_lean_on_the_pinned_rclpy_and_rclpys_own_on_request(monkeypatch):
    from ndsmc import executor
    assert executor.follows_this_rclpy()       # else the nodes run rclpy's own, untested
    monkeypatch.setattr(executor, 'LeanExecutor', lambda: 'lean')
    monkeypatch.setattr(executor, 'SingleThreadedExecutor', lambda: 'rclpy')
    monkeypatch.delenv('NDSMC_EXECUTOR', raising=False)
    assert executor.make_executor() == 'lean'
    monkeypatch.setenv('NDSMC_EXECUTOR', 'rclpy')
    assert executor.make_executor() == 'rclpy'
    monkeypatch.delenv('NDSMC_EXECUTOR')
    monkeypatch.setattr(executor, 'follows_this_rclpy', lambda: False)
    assert executor.make_executor() == 'rclpy'


def test_messages_timers_and_services_run_and_the_wait_set_is_kept(ros):
    from rcl_interfaces.srv import GetParameters
    from std_msgs.msg import Float64MultiArray
    _ctx, ex, node = ros
    a = node('lean_a')
    b = node('lean_b')
    got, ticks = [], []
    pub = a.create_publisher(Float64MultiArray, '/lean/x', _qos())
    b.create_subscription(Float64MultiArray, '/lean/x', lambda m: got.append(m.data[0]),
                          _qos())
    b.create_timer(0.01, lambda: ticks.append(1))
    assert _spin_until(ex, lambda: pub.get_subscription_count() == 1)
    ex.spin_once()          # untimed, as the nodes spin (the 10 ms timer bounds each wait)
    builds, reuses = ex.builds, ex.reuses
    end = time.monotonic() + 60
    for i in range(200):
        pub.publish(Float64MultiArray(data=[float(i)]))
        while len(got) <= i and time.monotonic() < end:
            ex.spin_once()
    assert got == [float(i) for i in range(200)]      # every message, in order
    n = len(ticks)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once()
    assert len(ticks) >= n + 3                        # the timer runs too
    assert ex.builds == builds and ex.reuses >= reuses + 200     # one wait set, kept
    # the parameter services of lean_a answer a client of lean_b
    cli = b.create_client(GetParameters, '/lean_a/get_parameters')
    assert _spin_until(ex, cli.service_is_ready)
    fut = cli.call_async(GetParameters.Request(names=['use_sim_time']))
    assert _spin_until(ex, fut.done)
    assert fut.result().values[0].bool_value is False


def test_a_destroyed_subscription_is_let_go_and_its_successor_served(ros):
    from std_msgs.msg import Float64MultiArray
    _ctx, ex, node = ros
    a = node('lean_c')
    first, second = [], []
    pub = a.create_publisher(Float64MultiArray, '/lean/y', _qos())
    sub = a.create_subscription(Float64MultiArray, '/lean/y',
                                lambda m: first.append(m.data[0]), _qos())
    a.create_timer(0.01, lambda: None)
    assert _spin_until(ex, lambda: pub.get_subscription_count() == 1)
    pub.publish(Float64MultiArray(data=[1.0]))
    assert _spin_until(ex, lambda: first == [1.0])
    for _ in range(5):
        ex.spin_once()
    builds = ex.builds
    a.destroy_subscription(sub)
    assert sub.handle.pointer != 0        # the kept wait set holds it: not destroyed yet
    a.create_subscription(Float64MultiArray, '/lean/y', lambda m: second.append(m.data[0]),
                          _qos())
    ex.spin_once()
    assert ex.builds == builds + 1        # new entities, new wait set
    assert sub.handle.pointer == 0        # and the old one let go: destroyed now
    assert _spin_until(ex, lambda: pub.get_subscription_count() == 1)
    pub.publish(Float64MultiArray(data=[2.0]))
    assert _spin_until(ex, lambda: second == [2.0])
    assert first == [1.0]


def test_a_timed_wait_returns_when_nothing_comes(ros):
    _ctx, ex, node = ros
    node('lean_d')
    t0 = time.monotonic()
    ex.spin_once(timeout_sec=0.2)
    assert 0.15 <= time.monotonic() - t0 < 5.0
