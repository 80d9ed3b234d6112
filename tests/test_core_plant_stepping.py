"""plant_sim's stepping decisions (ndsmc_core.plant_stepping), tested directly and fast.

The lockstep scheduler, the real-time command rule and the start-up gate.
"""

from ndsmc_core import plant_stepping

DT = 0.01


def test_lockstep_scheduler_waits_for_command_and_sync_topics():
    s = plant_stepping.LockstepScheduler(['/observer/estimate'])
    assert not s.command(0.01, 1.0, 5.0, 0.0) and s.unexpected == 1
    assert not s.command(0.0, 1.0, 5.0, None)            # not started
    assert s.command(0.0, 1.0, 5.0, 0.0)
    assert s.ready(0.0) is None
    s.sync('/observer/estimate', 0.0)
    assert s.ready(0.0) == (0.0, 1.0, 5.0)
    assert s.ready(0.0) is None                          # taken


def test_real_time_commands_only_for_published_stamps():
    r = plant_stepping.RealTimeCommands(0.05, 'hold', history=10)
    for k in range(20):
        r.published(k * DT)
    assert not r.command(1e12, 1.0, 0.0) and r.unknown_stamp == 1
    assert not r.command(0.05, 1.0, 0.0) and r.unknown_stamp == 2   # forgotten (history)
    assert r.command(0.15, 2.0, 1.0)
    assert not r.command(0.12, 3.0, 1.0) and r.unexpected == 1      # older than held
    assert r.for_step(0.15) == (2.0, False)
    assert r.for_step(0.25) == (2.0, True)                          # stale, hold
    z = plant_stepping.RealTimeCommands(0.05, 'zero')
    assert z.for_step(0.0) == (0.0, True)
    assert r.take_arrival(0.15) == 1.0 and r.take_arrival(0.15) is None


def test_start_gate():
    g = plant_stepping.StartGate(['controller'], 'recorder', settle=1.0)
    eps = frozenset({('/plant/state', 'sub', 'controller'), ('/plant/state', 'pub', 'plant'),
                     ('/plant/state', 'sub', 'recorder')})
    own = {'/plant/state': 2}
    ready, missing, unmatched = g.evaluate(frozenset({'controller'}), eps, own, 0.0)
    assert not ready and not missing and not unmatched     # settling
    assert g.evaluate(frozenset({'controller'}), eps, own, 1.0)[0]
    ready, missing, _ = g.evaluate(frozenset(), frozenset(), {}, 2.0)
    assert not ready and missing == ['controller']
    ready, _, unmatched = g.evaluate(frozenset({'controller'}), eps, {'/plant/state': 1}, 9.0)
    assert not ready and unmatched == ['/plant/state']


def test_start_gate_waits_for_managed_nodes_to_be_active():
    g = plant_stepping.StartGate(['controller', 'neural_observer', 'recorder'], settle=0.0)
    eps = frozenset({('/plant/state', 'sub', n)
                     for n in ('controller', 'neural_observer', 'recorder')})
    names = frozenset({'controller', 'neural_observer', 'recorder'})
    ready, missing, _ = g.evaluate(names, eps, {}, 0.0,
                                   {'controller': 'inactive', 'neural_observer': 'active'})
    assert not ready and missing == ['controller (inactive)']
    ready, missing, _ = g.evaluate(names, eps, {}, 1.0,
                                   {'controller': 'unknown', 'neural_observer': 'unknown'})
    assert not ready and missing == ['controller (unknown)', 'neural_observer (unknown)']
    # an unconfigured node has no subscription: missing by the graph already
    ready, missing, _ = g.evaluate(names, eps - {('/plant/state', 'sub', 'controller')}, {},
                                   2.0, {'controller': 'unconfigured'})
    assert not ready and missing == ['controller']
    # the recorder is not managed (not in the states): the graph alone judges it
    assert g.evaluate(names, eps, {}, 3.0, {'controller': 'active',
                                            'neural_observer': 'active'})[0]
    assert g.evaluate(names, eps, {}, 4.0)[0]
