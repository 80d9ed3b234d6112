"""The loop nodes' decisions (ndsmc_core.runners), tested without ROS or a wall clock.

The neural observer and controller nodes are adapters of these runners, so each rule
tested here (gap reset, late join, divergence restart, re-activation, re-synchronisation,
watchdog and its bumpless return, the safe command at deactivation, junk dropped with a
reason) is the node's. The simulated lockstep graph (ndsmc_core.simgraph) runs the same
runners against the plant and must equal ndsmc-sim (loop.ClosedLoop) bit for bit.
"""

import math

import numpy as np
import pytest

from ndsmc_core import loop, params, runners, schedule, simgraph, topics

DT = 0.01
COMMON = params.CommonParams()


def _observer(sync='lockstep', obs=params.ObserverParams(), **settings):
    st = params.node_settings('neural_observer', dict(settings, dt=DT))
    r = runners.ObserverRunner(obs, COMMON, st, sync,
                               schedule.Schedule((), '<s>', COMMON, None, None))
    r.activate()
    return r


def _controller(watchdog=True, mode='dsmc', **settings):
    st = params.node_settings('controller', dict(settings, dt=DT))
    cp = params.ControllerParams(mode=mode)
    r = runners.ControllerRunner(cp, COMMON, st,
                                 schedule.Schedule((), '<s>', COMMON, None, cp),
                                 watchdog=watchdog)
    r.activate()
    return r


def _published(actions, layout=None):
    return [a.data for a in actions if isinstance(a, runners.Publish)
            and (layout is None or a.layout.topic == layout.topic)]


def _texts(actions):
    return [a.text for a in actions if isinstance(a, (runners.Warn, runners.Log))]


def _feed_observer(r, t, x, v_prev_stamp=None, v=0.0, received=None):
    """The command of the previous stamp, then the state; returns the state's actions."""
    if v_prev_stamp is not None:
        r.on_command([v_prev_stamp, v], received=t)
    return r.on_state([t, *x], received=t if received is None else received)


# ---------------------------------------------------------------- simulated graph

@pytest.mark.parametrize('mode', params.MODES)
def test_the_simulated_lockstep_graph_equals_ndsmc_sim(mode):
    cp = params.ControllerParams(mode=mode)
    got = simgraph.Graph(controller=cp).run(300)
    ref = loop.build(controller=cp).run(3.0)
    np.testing.assert_array_equal(got['x'][:, 1], ref['x1'])
    np.testing.assert_array_equal(got['x'][:, 2], ref['x2'])
    np.testing.assert_array_equal(got['v'], ref['v'])
    np.testing.assert_array_equal(got['estimate'][:, 1], ref['x1hat'])


def test_the_bus_delivers_in_time_then_publication_order():
    bus, seen = simgraph.Bus(), []
    bus.subscribe('/a', lambda d, _l: seen.append(('a', d[0], bus.now)), latency=0.005)
    bus.subscribe('/b', lambda d, _l: seen.append(('b', d[0], bus.now)))
    bus.publish('/a', [1.0])
    bus.publish('/b', [2.0])
    bus.publish('/b', [3.0])
    bus.run_until(0.004)
    assert seen == [('b', 2.0, 0.0), ('b', 3.0, 0.0)]
    bus.run_until(0.01)
    assert seen[2] == ('a', 1.0, 0.005) and bus.now == 0.01 and bus.idle()


# ----------------------------------------------------------------- the observer

def test_observer_restarts_at_the_measurement_after_a_gap_and_keeps_w():
    r = _observer(obs=params.ObserverParams(start='fixed'))   # so that W learns here
    for k in range(20):
        out = _feed_observer(r, k * DT, (1.0, 0.0), (k - 1) * DT if k else None)
        assert len(_published(out, topics.ESTIMATE)) == 1
    w = list(r.observer._W)
    assert max(map(abs, w)) > 0
    t = 19 * DT + 0.5          # a stalled driver: 0.5 s > max_interval_s
    out = _feed_observer(r, t, (0.3, -0.2), 19 * DT, received=t)
    (est,) = _published(out, topics.ESTIMATE)
    assert any('observer restarted' in s and 'max_interval_s' in s for s in _texts(out))
    assert r.interval.resets == 1 and r.reinits == 1
    # restarted at the measurement: the estimate is the measured state, W as learnt
    assert est[1:3] == pytest.approx([0.3, -0.2], abs=1e-12)
    assert list(r.observer._W) == w


def test_observer_joining_a_running_loop_starts_at_the_measured_state():
    r = _observer()
    out = _feed_observer(r, 42.0, (0.7, 0.1))
    (est,) = _published(out, topics.ESTIMATE)
    assert any('joined a running loop at t=42.0' in s for s in _texts(out))
    assert est[1:3] == pytest.approx([0.7, 0.1]) and r.interval.joins == 1


def test_observer_does_not_publish_a_diverged_estimate_and_restarts():
    r = _observer(estimate_limit=[1e-3] * 8)
    out = _feed_observer(r, 0.0, (1.0, 0.0))
    assert _published(out) == []
    assert r.divergence_resets == 1
    assert any('beyond estimate_limit' in s and 'not published' in s for s in _texts(out))


def test_observer_ignores_inputs_while_inactive_and_restarts_cleanly_on_activation():
    r = _observer()
    for k in range(5):
        _feed_observer(r, k * DT, (1.0, 0.0), (k - 1) * DT if k else None)
    r.deactivate()
    assert _feed_observer(r, 5 * DT, (1.0, 0.0), 4 * DT) == []
    assert r.steps == 5
    r.activate()
    out = _feed_observer(r, 2.0, (0.4, 0.0), received=2.0)
    assert any('after a re-activation' in s for s in _texts(out))
    assert _published(out, topics.ESTIMATE)[0][1] == pytest.approx(0.4)


def test_observer_waits_for_the_command_in_lockstep_and_not_in_real_time():
    for sync, published in (('lockstep', 0), ('real_time', 1)):
        r = _observer(sync)
        _feed_observer(r, 0.0, (1.0, 0.0))
        _feed_observer(r, DT, (1.0, 0.0))            # command of t = 0 missing
        out = _feed_observer(r, 2 * DT, (1.0, 0.0))  # ... and now a newer state waits
        assert len(_published(out, topics.ESTIMATE)) == published, sync
        assert r.pairing.late_commands == published


def test_junk_is_dropped_with_the_reason_and_never_reaches_the_observer():
    r = _observer()
    for bad, why in (([0.0, math.nan, 0.0], 'non-finite'), ([0.0, 1e300, -1e300], 'beyond'),
                     ([0.0, 1.0], 'expected 3')):
        out = r.on_state(bad)
        assert _published(out) == [] and any(why in s for s in _texts(out)), (bad, out)
    assert r.steps == 0 and r.state_in.dropped == 3
    assert r.counters()['state_magnitude'] == 1
    assert r.health() == ('warn', 'invalid input dropped')


# --------------------------------------------------------------- the controller

def _estimate(t, x):
    return [t, *x] + [0.0] * (topics.ESTIMATE.size - 3)


def _pair(r, t, x, now):
    out = r.on_state([t, *x], received=now, now=now)
    return out + r.on_estimate(_estimate(t, x), received=now, now=now)


def test_controller_watchdog_publishes_the_safe_command_then_returns_bumplessly():
    r = _controller(input_timeout_s=0.05, safe_command=0.3)
    for k in range(10):
        out = _pair(r, k * DT, (0.5, 0.0), k * DT)
        assert len(_published(out, topics.COMMAND)) == 1
    assert r.last_v != pytest.approx(0.3)
    assert r.on_tick(0.1) == []                       # 0.01 s after the last step
    out = r.on_tick(9 * DT + 0.06)                    # 0.06 s > the 0.05 s timeout
    assert _published(out, topics.COMMAND) == [[9 * DT, 0.3]]
    assert any('watchdog' in s for s in _texts(out)) and r.health()[0] == 'warn'
    assert r.watchdog.trips == 1
    assert not any('watchdog' in s for s in _texts(r.on_tick(9 * DT + 0.07)))  # once
    t = 9 * DT + 0.08
    out = _pair(r, t, (0.5, 0.0), t)
    assert any('re-initialised' in s and 'watchdog' in s for s in _texts(out))
    assert r.watchdog.tripped is False and r.reinits == 1
    # bumpless (dsmc, Eq. 4): the first command equals the safe one last published
    (cmd,) = _published(out, topics.COMMAND)
    assert cmd == [t, pytest.approx(0.3, abs=1e-12)]


def test_controller_without_watchdog_never_publishes_on_the_timer():
    r = _controller(watchdog=False)
    _pair(r, 0.0, (0.5, 0.0), 0.0)
    assert r.on_tick(100.0) == []


def test_controller_deactivation_publishes_the_safe_command_for_the_newest_state():
    r = _controller(safe_command=0.25)
    _pair(r, 0.0, (0.5, 0.0), 0.0)
    r.on_state([DT, 0.5, 0.0], received=DT)           # its estimate never comes
    out = r.deactivate()
    assert _published(out) == [[DT, 0.25]]
    assert r.on_state([2 * DT, 0.5, 0.0], received=2 * DT) == []


def test_controller_follows_a_restarted_clock_and_restarts_cleanly():
    r = _controller(resync_after_s=0.05)
    for k in range(50):
        _pair(r, k * DT, (0.5, 0.0), k * DT)
    # the driver restarts its clock at 0: rejected until the new stream is consistent
    texts, steps = [], r.steps
    for k in range(20):
        now = 0.5 + k * DT
        texts += _texts(_pair(r, k * DT, (0.5, 0.0), now))
    assert any('re-synchronised to /plant/state' in s for s in texts)
    assert r.state_in.resyncs == 1 and r.reinits >= 1 and r.steps > steps


def test_a_schedule_applies_at_its_stamp_and_reports_the_change():
    cp = params.ControllerParams(mode='dsmc')
    sched = schedule.Schedule(['0.05: mode=smc'], '<s>', COMMON, None, cp)
    r = runners.ControllerRunner(cp, COMMON, params.node_settings('controller', {'dt': DT}),
                                 sched)
    r.activate()
    kinds = []
    for k in range(8):
        kinds += [type(a) for a in _pair(r, k * DT, (0.5, 0.0), k * DT)]
    assert r.mode == 'smc' and kinds.count(runners.Changed) == 1
