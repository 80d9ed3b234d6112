"""node_support's spin loop, in-process (rclpy, no other process): what the nodes' main
loop does and does not accumulate."""

import pytest


@pytest.fixture
def ros(ros_domain):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('spin_probe', context=ctx,
                             start_parameter_services=False)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield rclpy, ctx, node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _ticking(node, n):
    """A 1 kHz timer whose n-th call completes the returned future."""
    from rclpy.task import Future
    done = Future()
    calls = []

    def tick():
        calls.append(1)
        if len(calls) == n:
            done.set_result(True)
    node.create_timer(0.001, tick)
    return done, calls


def test_spin_until_stopped_adds_no_callback_to_the_future_per_step(ros):
    from ndsmc import node_support
    _rclpy, _ctx, node, ex = ros
    done, calls = _ticking(node, 300)
    node_support.spin_until_stopped(ex, lambda: False, done)
    assert done.done() and len(calls) == 300
    assert done._callbacks == []   # rclpy.task.Future's list of done-callbacks


def test_rclpys_spin_until_future_complete_adds_one_per_step(ros):
    """The cause of plant_sim's memory growth, shown on rclpy itself: the control."""
    _rclpy, _ctx, node, ex = ros
    done, calls = _ticking(node, 300)
    seen = []
    orig = done.add_done_callback
    done.add_done_callback = lambda cb: (seen.append(cb), orig(cb))
    ex.spin_until_future_complete(done)
    assert done.done()
    assert len(seen) >= 300   # one lambda per spin_once_until_future_complete, kept


def test_spin_until_stopped_returns_when_stopped(ros):
    from ndsmc import node_support
    _rclpy, _ctx, node, ex = ros
    done, calls = _ticking(node, 10 ** 9)
    node_support.spin_until_stopped(ex, lambda: len(calls) >= 50, done)
    assert 50 <= len(calls) < 60 and not done.done()
