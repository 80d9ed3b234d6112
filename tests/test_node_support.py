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


def _two_participants(ros_domain):
    """Two contexts of this process, so two DDS participants: one to watch the other."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ctxs = [rclpy.Context(), rclpy.Context()]
    for ctx in ctxs:
        rclpy.init(context=ctx, domain_id=ros_domain,
                   signal_handler_options=SignalHandlerOptions.NO)
    probe = rclpy.create_node('graph_probe', context=ctxs[1],
                              start_parameter_services=False)
    return rclpy, ctxs, probe


def _listed_for(probe, name, seconds, want):
    """Until ``name`` is (``want``) or is not in ``probe``'s graph, or ``seconds``.

    The graph is rmw's cache, kept by its own thread: nothing needs to spin.
    """
    import time
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if (name in probe.get_node_names()) == want:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize('kind', ['ndsmc', 'rclpy'])
def test_a_destroyed_managed_node_leaves_the_graph_at_once(ros_domain, kind):
    """node_support.ManagedNode (every loop node) leaves the other participants' graph.

    The control, rclpy's own LifecycleNode, stays listed after its ``destroy_node``: its
    state machine still holds the node (until the participant's lease ends, 20 s, in
    a process that exits without garbage collection). Should the control fail, rclpy
    destroys the state machine itself and ``ManagedNode.destroy_node`` can go.
    """
    from ndsmc import node_support
    from rclpy.lifecycle import LifecycleNode
    rclpy, ctxs, probe = _two_participants(ros_domain)
    cls = node_support.ManagedNode if kind == 'ndsmc' else LifecycleNode
    try:
        node = cls('managed_probe', context=ctxs[0])
        assert _listed_for(probe, 'managed_probe', 20.0, want=True)
        node.destroy_node()
        left = _listed_for(probe, 'managed_probe', 3.0, want=False)
        assert left if kind == 'ndsmc' else not left
    finally:
        probe.destroy_node()
        for ctx in ctxs:
            rclpy.try_shutdown(context=ctx)
