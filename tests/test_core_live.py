"""Live changes in the core: retune, state round trips, bumpless switching, the schedule."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from ndsmc_core import (controllers, events, live, loop, metrics, observer, params, plant,
                        schedule)
from ndsmc_core.errors import NonFiniteError

C = params.CommonParams()


def _run(sched=(), duration=8.0, mode='dsmc', **ctrl):
    common = dataclasses.replace(C, schedule=tuple(sched))
    cl = loop.build(common, params.PlantParams(duration=duration), params.ObserverParams(),
                    params.ControllerParams(mode=mode, **ctrl))
    return cl, cl.run(duration)


# ------------------------------------------------------------------ parameter contract

def test_every_spec_is_live_or_read_only_with_a_reason():
    for node, specs in params.SPECS.items():
        for s in specs:
            assert s.live != s.read_only
            if s.read_only:
                assert s.reason and s.reason in s.describe(), s.name
            else:
                assert 'Live' in s.describe()
    with pytest.raises(AssertionError, match='reason'):
        params.ParamSpec('x', 'float', 1.0, 'd', 'r', read_only=True)


def test_ranges_follow_the_rules():
    spec = {s.name: s for s in params.SPECS['controller']}
    lo, hi = spec['h1'].ros_range()
    assert 0.0 < lo < 1e-300 and hi == np.finfo(float).max
    assert spec['v_max'].ros_range()[0] == 0.0
    assert spec['dsmc.k'].ros_range() is None       # ROS ranges are for scalars only
    assert spec['mode'].ros_range() is None


def test_dataclasses_are_generated_from_the_specs():
    for cls, specs in ((params.ControllerParams, params.CONTROLLER_SPECS),
                       (params.ObserverParams, params.OBSERVER_SPECS),
                       (params.CommonParams, params.COMMON_SPECS)):
        assert [f.name for f in dataclasses.fields(cls)] == [s.field for s in specs]
        assert cls.SPECS == specs
    assert params.CommonParams().A == ((0.0, 1.0), (-5.0, -2.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.ControllerParams().h1 = 3.0


@pytest.mark.parametrize('changes, match', [
    ({'dsmc.k': [10.0, -1.0, 0.1]}, r"'dsmc.k'.*not positive.*Hurwitz"),
    ({'h2': -0.5}, r"'h2'.*not positive"),
    ({'mode': 'pid'}, r"'mode'.*unknown value, expected one of smc, dsmc, dsmc_ltro"),
    ({'dt': 0.02}, r"'dt'.*read-only, the step of the plant"),
    ({'a1': 4.0}, r"'a1'.*read-only"),
    ({'gain': 1.0}, r"'gain'.*unknown parameter"),
    ({'ltro.phi': 1e9}, r"'ltro.phi'.*'dt' = 0.01.*unstable"),
])
def test_live_change_is_validated_like_start_up(changes, match):
    with pytest.raises(params.ParameterError, match=match):
        params.apply_changes(params.ControllerParams(), changes, 'live', C)


@pytest.mark.parametrize('changes, says', [
    ({'h2': -0.5}, "parameter 'h2' = -0.5 is refused: not positive (rule: finite and > 0)"),
    ({'h1': 0.0}, "parameter 'h1' = 0.0 is refused: not positive"),
    ({'dt': 0.02}, "parameter 'dt' = 0.02 is refused: read-only, the step"),
    ({'qos_depth': 5}, "parameter 'qos_depth' = 5 is refused: read-only, a graph-level"),
    ({'etaa': 1.0}, "parameter 'etaa' = 1.0 is refused: unknown parameter (rule: one of "),
    ({'mode': 'pid'}, 'expected one of smc, dsmc, dsmc_ltro'),
])
def test_check_change_refuses_each_parameter_before_rclpy_would(changes, says):
    # what the nodes run ahead of rclpy's descriptor checks (range, read-only)
    with pytest.raises(params.ParameterError, match='^parameter service: ') as exc:
        params.check_change(params.SPECS['controller'], changes, 'parameter service')
    assert says in str(exc.value)


def test_check_change_returns_canonical_values_and_leaves_cross_rules_to_apply_changes():
    got = params.check_change(params.SPECS['controller'],
                              {'h1': 3, 'dsmc.k': [10, 2, 0.1], 'mode': 'smc'})
    assert got == {'h1': 3.0, 'dsmc.k': (10.0, 2.0, 0.1), 'mode': 'smc'}
    # phi, mu valid one by one; the combination with dt is apply_changes' rule
    assert params.check_change(params.SPECS['controller'], {'ltro.phi': 1e12})
    with pytest.raises(params.ParameterError, match='LTRO'):
        params.apply_changes(params.ControllerParams(), {'ltro.phi': 1e12, 'ltro.mu': 1e-9})


def test_cross_field_rule_also_at_start_up():
    with pytest.raises(params.ParameterError, match='unstable'):
        params.controller_params({'ltro.phi': 1e9}, 'x.yaml')
    with pytest.raises(params.ParameterError, match="'dt' = 0.05"):
        params.controller_params({'dt': 0.05, 'ltro.phi': 1e6}, 'x.yaml')
    params.controller_params({'dt': 0.01, 'ltro.phi': 1e6}, 'x.yaml')


# --------------------------------------------------------------- state / retune

@pytest.mark.parametrize('mode', params.MODES)
def test_controller_state_round_trip_continues_identically(mode):
    p = params.ControllerParams(mode=mode)
    a = controllers.make_controller(p, C)
    obs = observer.NeuralObserver()
    pl = plant.PlantModel(params.PlantParams())
    x, v = (-1.0, 3.0), None
    for k in range(300):
        if k == 150:
            b = controllers.make_controller(p, C)
            b.load_state(a.state())
            o2 = observer.NeuralObserver()
            o2.load_state(obs.state())
        t = k * C.dt
        est = obs.step(t, x, v)
        out = a.step(t, x, est)
        if k >= 150:
            est2 = o2.step(t, x, v)
            np.testing.assert_array_equal(est.ghat_ddot, est2.ghat_ddot)
            assert b.step(t, x, est2).v == out.v
        v = out.v
        x = pl.step_floats(t, x[0], x[1], v, C.dt)
    with pytest.raises(ValueError, match='unknown state entry'):
        b.load_state({'bogus': 1.0})
    with pytest.raises(ValueError, match='nan'):
        b.load_state({'xd2': math.nan})
    with pytest.raises(ValueError, match='unknown state entry'):
        o2.load_state({'bogus': 1.0})
    with pytest.raises(ValueError, match='state of mode'):
        b.load_state({'mode': 'other'})
    with pytest.raises(ValueError, match="state 'xd2' cannot be None"):
        b.load_state({'xd2': None})
    with pytest.raises(ValueError, match="state 'W' needs 6 values, got 5"):
        o2.load_state({'W': [0.0] * 5})
    before = o2.state()
    with pytest.raises(ValueError, match='inf'):
        o2.load_state({'W': [1.0] * 6, 'xh': [0.0, math.inf]})
    assert o2.state() == before          # a refused checkpoint sets nothing
    o2.load_state({'vprev': None})       # the observer's previous input may be unknown
    assert o2.state()['vprev'] is None


def test_retune_to_another_mode_needs_the_switching_controller():
    with pytest.raises(ValueError, match='SwitchingController'):
        controllers.DSMC().retune(params.ControllerParams(mode='smc'))


def test_ltro_retune_recomputes_the_riccati_gains():
    law = controllers.DSMCLTRO()
    L1 = law.L1.copy()
    law.retune(params.ControllerParams(mode='dsmc_ltro', ltro_phi=1e6))
    ref = controllers.ltro_gains(1e6, 1.0)
    np.testing.assert_allclose(law.L1, ref['L1'])
    assert not np.allclose(law.L1, L1)


def test_live_gain_change_applies_at_the_step_boundary_and_changes_behaviour():
    _, base = _run(duration=8.0)
    cl, tuned = _run(['3.0: switching=sat, boundary_layer=0.5'], duration=8.0)
    k = 300
    for col in base:
        np.testing.assert_array_equal(tuned[col][:k], base[col][:k], err_msg=col)
    # step 300 evaluates the laws with the new gains: u' changes there; u (an
    # integrator advanced with the derivative of step 299) and so v only from 301 on
    assert tuned['udot'][k] != base['udot'][k]
    assert tuned['v'][k] == base['v'][k]
    assert tuned['v'][k + 1] != base['v'][k + 1]
    # measurably: the boundary layer takes most of the chattering out of v
    tail = base['t'] >= 4.0
    tv = [np.sum(np.abs(np.diff(s['v'][tail]))) for s in (base, tuned)]
    assert tv[1] < 0.5 * tv[0]
    assert [e['step'] for e in cl.events] == [k]
    assert cl.events[0]['changes'] == {'switching': 'sat', 'boundary_layer': 0.5}


def test_observer_retune_keeps_its_state_and_changes_the_adaptation():
    _, base = _run(duration=4.0)
    cl, tuned = _run(['2.0: eta=1.0, Q=[10.0, 40.0]'], duration=4.0)
    k = 200
    for col in ('x1hat', 'W11', 'g1hat'):
        np.testing.assert_array_equal(tuned[col][:k], base[col][:k])
    assert tuned['W11'][k] != base['W11'][k]
    assert cl.events[0]['node'] == 'neural_observer'


def test_invalid_live_change_is_refused_and_the_loop_runs_on_unchanged():
    sw = controllers.SwitchingController(params.ControllerParams(), C)
    ref = controllers.make_controller(params.ControllerParams(), C)
    obs = observer.NeuralObserver()
    pl = plant.PlantModel(params.PlantParams())
    x, v = (-1.0, 3.0), None
    for k in range(400):
        t = k * C.dt
        est = obs.step(t, x, v)
        if k == 200:
            for bad in ({'dsmc.k': [10.0, 1.0, -0.1]}, {'h2': -1.0}, {'mode': 'pid'},
                        {'dt': 0.02}):
                with pytest.raises(params.ParameterError):
                    sw.change(bad, 'test')
                assert sw.pending is None
        out = sw.step(t, x, est)
        assert out.v == ref.step(t, x, est).v
        v = out.v
        x = pl.step_floats(t, x[0], x[1], v, C.dt)
    assert sw.events == [] and sw.params == params.ControllerParams()


def test_a_failing_step_keeps_the_change_queued_and_the_law_as_it_was():
    sw = controllers.SwitchingController(params.ControllerParams(), C)
    obs = observer.NeuralObserver()
    est = obs.step(0.0, (-1.0, 3.0), None)
    sw.step(0.0, (-1.0, 3.0), est)
    before = sw.law.state()
    sw.change({'mode': 'smc'})
    bad = dataclasses.replace(est, ghat=np.array([math.nan, 0.0]))
    with pytest.raises(NonFiniteError):
        sw.step(0.01, (-1.0, 3.0), bad)
    assert sw.mode == 'dsmc' and sw.law.state() == before
    assert sw.pending.mode == 'smc'
    est = obs.step(0.01, (-0.99, 2.9), 0.0)
    sw.step(0.01, (-0.99, 2.9), est)
    assert sw.mode == 'smc' and sw.pending is None


# ------------------------------------------------------------------ bumpless switch

def _within_bound(ev, bound):
    """|v_new - v_old| <= bound, up to the rounding of the computation itself.

    In exact arithmetic v_new - v_old is the switching terms, at most ``bound``; in floats
    v_new and v_old each carry a few units of rounding of their own terms (a switch into
    smc with bound 5.5 measured 5.500000000000001). 16 eps of |v_old| + |v_new| + bound
    covers the dozen operations of each law, and nothing a real excess could hide in.
    """
    slack = 16 * np.finfo(float).eps * (abs(ev['v_old']) + abs(ev['v_new']) + bound)
    return abs(ev['v_new'] - ev['v_old']) <= bound + slack


@pytest.mark.parametrize('old, new', list(itertools.permutations(params.MODES, 2)))
def test_switch_keeps_v_within_the_stated_bound(old, new):
    p_new = params.ControllerParams(mode=new)
    bound = controllers.switch_jump_bound(p_new)
    jumps = []
    for t_switch in (1.0, 2.37, 4.0, 6.55, 9.0):
        cl, sig = _run([f'{t_switch}: mode={new}'], duration=t_switch + 0.5, mode=old)
        (ev,) = cl.events
        assert ev['kind'] == 'switch' and (ev['from_mode'], ev['to_mode']) == (old, new)
        assert ev['t'] == pytest.approx(t_switch, abs=1e-9)
        k = ev['step']
        assert sig['v'][k] == ev['v_new']
        assert _within_bound(ev, bound)
        jumps.append(abs(ev['jump']))
        assert np.all(np.isfinite(sig['v']))
    if new == 'smc':
        assert bound == pytest.approx(0.5 * (1 / 0.1 + 1 / 1.0))
        assert max(jumps) > 0.0     # the bound is not vacuous: SMC's terms do jump
    else:
        assert bound == 0.0 and max(jumps) == 0.0


def test_switch_sequence_converges_in_every_segment():
    cl, sig = _run(['6.0: mode=dsmc_ltro', '12.0: mode=smc', '18.0: mode=dsmc'],
                   duration=24.0)
    segs = metrics.segments(sig, cl.events, 'dsmc', duration=24.0)
    assert [s['mode'] for s in segs] == ['dsmc', 'dsmc_ltro', 'smc', 'dsmc']
    for s in segs:
        m = s['metrics']
        tail = (sig['t'] >= s['t_end'] - 1.0) & (sig['t'] < s['t_end'])
        assert np.max(np.abs(sig['x1'][tail])) < 0.01, s['mode']
        assert m['s1_tail_max'] < 0.2 and m['s2_tail_max'] < 0.2, s['mode']
    assert segs[1]['switch']['jump'] == 0.0
    (into_smc,) = [e for e in cl.events if e.get('to_mode') == 'smc']
    assert segs[2]['switch']['jump'] == into_smc['jump']
    assert _within_bound(into_smc, segs[2]['switch']['jump_bound'])
    # LTRO columns only in the dsmc_ltro segment
    ltro = (sig['t'] >= 6.0) & (sig['t'] < 12.0)
    assert np.all(np.isfinite(sig['X1hat0'][ltro])) and np.all(np.isnan(sig['X1hat0'][~ltro]))


# ------------------------------------------------------------------------- schedule

@pytest.mark.parametrize('entry, match', [
    ('5.0 mode=smc', "no ':'"),
    ('five: mode=smc', 'not a number'),
    ('-1: mode=smc', '>= 0'),
    ('5: mode', 'not name=value'),
    ('5: dt=0.02', 'read-only'),
    ('5: x0=[0.0, 0.0]', 'read-only'),
    ('5: nope=1.0', 'unknown parameter'),
    ('5: h2=-1.0', "'h2'.*not positive"),
    ('5: mode=pid', 'unknown value'),
    ('5: h1=2.0, eta=1.0', 'mixes parameters'),
    ('5: h1=[1.0', 'not valid YAML'),
])
def test_bad_schedule_entries_are_refused_naming_the_entry(entry, match):
    with pytest.raises(params.ParameterError, match=match) as exc:
        schedule.parse([entry], 'run.yaml')
    assert 'run.yaml' in str(exc.value) and 'entry 0' in str(exc.value)


def test_schedule_must_be_in_time_order_and_every_point_valid():
    with pytest.raises(params.ParameterError, match='non-decreasing'):
        schedule.parse(['5: h1=3.0', '4: h1=2.0'])
    with pytest.raises(params.ParameterError, match="entry 1.*unstable"):
        schedule.Schedule(['5: ltro.mu=1.0', '6: ltro.phi=1e9'], 's', C,
                          params.ObserverParams(), params.ControllerParams())
    with pytest.raises(params.ParameterError, match='schedule'):
        params.common_params({'schedule': ['x']}, 'c.yaml')
    assert params.common_params({'schedule': ['1: h1=3']}).schedule == ('1: h1=3',)


def test_schedule_applies_at_the_first_stamp_reaching_each_time():
    s = schedule.Schedule(['0.05: h1=3.0', '0.05: h2=1.0', '0.072: eta=1.0'])
    cur = s.cursor()
    got = {k: [c.text for c in cur.due(k * 0.01)] for k in range(10)}
    assert got[5] == ['0.05: h1=3.0', '0.05: h2=1.0']
    assert got[8] == ['0.072: eta=1.0']
    assert sum(len(v) for v in got.values()) == 3
    assert [c.node for c in s.changes] == ['controller', 'controller', 'neural_observer']
    assert s.cursor('neural_observer').due(1.0)[0].as_dict() == {'eta': 1.0}


def test_ndsmc_sim_schedule_writes_events_and_segments(tmp_path, capsys):
    import json

    from ndsmc_core import cli
    rc = cli.main(['--mode', 'dsmc', '--duration', '6', '--out', str(tmp_path),
                   '--schedule', '2.0: mode=dsmc_ltro', '4.0: mode=smc, h2=0.4'])
    assert rc == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    events = json.loads((tmp_path / 'events.json').read_text())
    assert [s['mode'] for s in m['segments']] == ['dsmc', 'dsmc_ltro', 'smc']
    assert [e['step'] for e in events] == [200, 400]
    assert m['segments'][2]['switch']['jump_bound'] == pytest.approx(0.4 * 11.0)
    assert 'jump' in capsys.readouterr().out
    rc = cli.main(['--out', str(tmp_path / 'bad'), '--schedule', '2.0: dt=0.1'])
    assert rc == 2 and not (tmp_path / 'bad').exists()
    assert "'dt' cannot be scheduled: read-only" in capsys.readouterr().err


def test_observer_live_change_waits_for_its_stamp_and_a_failed_step_keeps_it():
    obs = observer.NeuralObserver()
    obs.step(0.0, (-1.0, 3.0), None)
    obs.change({'eta': 1.0}, 'svc', at=0.05)
    eta0 = params.ObserverParams().eta
    obs.step(0.01, (-1.0, 3.0), 0.0)
    assert obs.params.eta == eta0 and obs.pending.eta == 1.0
    with pytest.raises(NonFiniteError):
        obs.step(0.05, (math.nan, 3.0), 0.0)
    assert obs.params.eta == eta0 and obs.pending.eta == 1.0 and obs.events == []
    obs.step(0.05, (-1.0, 3.0), 0.0)
    assert obs.params.eta == 1.0 and obs.pending is None
    assert obs.events == [{'kind': 'retune', 'node': 'neural_observer', 't': 0.05,
                           'changes': {'eta': 1.0}, 'source': 'svc'}]
    with pytest.raises(params.ParameterError, match='read-only'):
        obs.change({'xhat0': [1.0, 1.0]})
    obs.reinitialize((0.0, 0.0))            # an outage keeps the live parameters
    assert obs.params.eta == 1.0
    obs.restore_initial()
    assert obs.params == params.ObserverParams() and obs.events == []


# ------------------------------------------------------- ndsmc_core.live: LiveChanges

def _live(node='controller'):
    target = (controllers.SwitchingController(params.ControllerParams(), C)
              if node == 'controller' else observer.NeuralObserver(params.ObserverParams(), C))
    return live.LiveChanges(node, params.SPECS[node], target), target


@pytest.mark.parametrize('typed, says', [
    ({'h1': (3, 'PARAMETER_INTEGER')},
     "parameter service: parameter 'h1' = 3 is refused: not a double (write numbers with "
     'a decimal point, e.g. 2.0)'),
    ({'mode': (True, 'PARAMETER_BOOL')},
     "parameter service: parameter 'mode' = True is refused: not a string"),
    ({'dt': (0.02, 'PARAMETER_DOUBLE')},
     "parameter service: parameter 'dt' = 0.02 is refused: read-only, the step of the plant"),
    ({'h2': (-0.5, 'PARAMETER_DOUBLE')},
     "parameter service: parameter 'h2' = -0.5 is refused: not positive (rule: finite and "
     '> 0)'),
    # the first refusal found, in the order asked
    ({'h1': (1.0, 'PARAMETER_DOUBLE'), 'v_max': (-1.0, 'PARAMETER_DOUBLE')},
     "parameter service: parameter 'v_max' = -1.0 is refused: negative"),
])
def test_refusal_ahead_has_the_core_message(typed, says):
    lc, sw = _live()
    reason = lc.refusal_ahead(typed)
    assert reason is not None and reason.startswith(says), reason
    assert sw.pending is None


def test_refusal_ahead_leaves_other_parameters_and_unset_types_alone():
    lc, _sw = _live()
    assert lc.refusal_ahead({'use_sim_time': (True, 'PARAMETER_BOOL')}) is None
    assert lc.refusal_ahead({'h1': (3.0, 'PARAMETER_DOUBLE'),
                             'dsmc.k': ([10.0, 1.0, 0.2], 'PARAMETER_DOUBLE_ARRAY')}) is None
    assert lc.refusal_ahead({'h1': (3.0, 'PARAMETER_NOT_SET')}) is None
    assert live.type_name('PARAMETER_BOOL_ARRAY') == 'bool array'


def test_refusal_of_the_whole_change_queues_nothing():
    lc, sw = _live()
    assert lc.refusal({'dt': 0.02, 'h1': 3.0, 'qos_depth': 5}) == (
        'controller: dt, qos_depth cannot change while the node runs (read-only or not a '
        'parameter of this node)')
    why = lc.refusal({'ltro.phi': 1e12})
    assert why.startswith("parameter service: parameters 'ltro.phi' = 1000000000000.0, "
                          "'ltro.mu' = 1.0 with 'dt' = 0.01 are refused: the LTRO"), why
    assert lc.refusal({'ltro.phi': 1e12}, check_target=False) is None
    assert lc.refusal({'h1': 3.0}) is None
    assert sw.pending is None and sw.params == params.ControllerParams()
    with pytest.raises(ValueError, match='plant_sim: no live parameter'):
        live.LiveChanges('plant_sim', params.SPECS['plant_sim'], None)


def test_accepted_changes_accumulate_and_apply_as_one_event_at_the_next_step():
    lc, sw = _live()
    for change in ({'h1': 3.0}, {'ltro.mu': 0.5}, {'h1': 2.5}):
        assert lc.refusal(change) is None
        lc.accept(change)
    assert sw.params == params.ControllerParams()           # nothing in force yet
    assert (sw.pending.h1, sw.pending.ltro_mu) == (2.5, 0.5)
    # validated on top of what is queued: phi is refused with the queued mu
    why = lc.refusal({'ltro.phi': 1e12})
    assert "'ltro.mu' = 0.5 with 'dt'" in why, why
    obs = observer.NeuralObserver(params.ObserverParams(), C)
    est = obs.step(0.0, (-1.0, 3.0), None)
    sw.step(0.0, (-1.0, 3.0), est)
    assert (sw.params.h1, sw.params.ltro_mu, sw.pending) == (2.5, 0.5, None)
    assert [(e['kind'], e['t'], e['changes'], e['source']) for e in sw.events] == \
        [('retune', 0.0, {'h1': 2.5, 'ltro.mu': 0.5}, 'parameter service')]
    sw.step(0.01, (-1.0, 3.0), obs.step(0.01, (-1.0, 3.0), 0.0))
    assert len(sw.events) == 1


def test_refused_event_is_a_change_log_event():
    lc, _sw = _live('neural_observer')
    why = lc.refusal_ahead({'eta': (-1.0, 'PARAMETER_DOUBLE')})
    ev = lc.refused_event({'eta': -1.0}, why, 0.25)
    assert ev == {'kind': 'refused', 't': 0.25, 'changes': {'eta': -1.0},
                  'source': 'parameter service', 'reason': why}
    assert events.decode(events.encode(dict(ev, node='neural_observer'))) == \
        dict(ev, node='neural_observer')


def test_schedule_made_changes_are_told_apart_and_not_queued_twice():
    lc, obs = _live('neural_observer')
    sched = schedule.Schedule(('0.0: eta=2.5',), 'test', C, params.ObserverParams(), None)
    loop.apply_due(sched.cursor().due(0.0), {'neural_observer': obs})
    obs.step(0.0, (-1.0, 3.0), None)
    lc.accept({'rho': 4.0})
    obs.step(0.01, (-1.0, 3.0), 0.0)
    assert [e['changes'] for e in obs.events] == [{'eta': 2.5}, {'rho': 4.0}]
    (ev,) = live.scheduled(obs.events)
    assert ev['changes'] == {'eta': 2.5} and ev['source'].startswith(loop.SCHEDULE_SOURCE)
    # showing it as the parameter's value: in force already, so not checked on top of
    # what is queued and never accepted (queued) again
    assert lc.refusal(live.relevant(dict(ev['changes'], use_sim_time=True)),
                      check_target=False) is None
    assert obs.pending is None and obs.params.eta == 2.5
