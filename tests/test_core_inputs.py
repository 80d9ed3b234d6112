"""The ROS-free input pipeline (ndsmc_core.inputs), tested directly and fast.

Each decision class on its own: layout/finiteness/magnitude check, the stamp gate with
re-synchronisation, the interval rule, the controller's and observer's matchers, the
watchdog and the second-publisher watch (plant_sim's schedulers and start gate:
tests/test_core_plant_stepping.py). Plus the two inputs that killed the loop (issue
10): a stamp of 1e12 followed by normal stamps, and the finite absurd state
[1.0, 1e300, -1e300]; and hypothesis: arbitrary message sequences never give a
non-finite output nor a gate or matcher that is stuck.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ndsmc_core import inputs, params, topics

DT = 0.01
LIMITS = params.node_settings('controller')


def _state_check():
    return inputs.MessageCheck(topics.STATE, LIMITS.state_limit)


# ------------------------------------------------------------------ message check

@pytest.mark.parametrize('data,label,reason', [
    ([], None, 'size'),
    ([0.0, 1.0], None, 'size'),
    ([0.0, 1.0, 2.0, 3.0], None, 'size'),
    ([0.0, 1.0], topics.STATE.label, 'size'),
    ([0.0, 1.0, 2.0], 't,a,b', 'label'),
    ([0.0, math.nan, 1.0], None, 'non_finite'),
    ([0.0, 1.0, math.inf], topics.STATE.label, 'non_finite'),
    ([math.inf, 1.0, 1.0], None, 'non_finite'),
    ([1.0, 1e300, -1e300], None, 'magnitude'),
    ([1.0, 0.0, 1001.0], topics.STATE.label, 'magnitude'),
])
def test_message_check_drops_each_bad_class_with_its_reason(data, label, reason):
    chk = _state_check()
    with pytest.raises(inputs.InputRejected) as exc:
        chk.check(data, label)
    assert exc.value.reason == reason
    assert chk.counts[reason] == 1 and chk.dropped == 1 and chk.accepted == 0
    assert topics.STATE.topic in str(exc.value)


def test_message_check_names_what_was_expected():
    chk = _state_check()
    with pytest.raises(inputs.InputRejected, match=r'0 values and no label; expected 3'):
        chk.check([], None)
    with pytest.raises(inputs.InputRejected, match=r'x2 = -1e\+300 is beyond its limit'):
        chk.check([1.0, 0.5, -1e300], None)
    with pytest.raises(inputs.InputRejected, match='data_offset 2 is not supported'):
        chk.check([0.0, 1.0, 2.0], None, 2)


def test_message_check_accepts_good_and_limit_values():
    chk = _state_check()
    np.testing.assert_array_equal(chk.check([0.5, 1000.0, -1000.0], topics.STATE.label),
                                  [0.5, 1000.0, -1000.0])
    assert chk.accepted == 1 and chk.dropped == 0


def test_default_limits_are_far_above_the_paper_runs():
    # The maxima of the paper runs (ndsmc-sim, 3 modes x 2 models, 10 s) are in the
    # spec descriptions; the defaults keep two orders of magnitude above them.
    from ndsmc_core import loop
    peak = {'x': 0.0, 'est': np.zeros(8), 'v': 0.0}
    for mode in params.MODES:
        run = loop.build(params.CommonParams(), params.PlantParams(), params.ObserverParams(),
                         params.ControllerParams(mode=mode)).run(10.0)
        peak['x'] = max(peak['x'], np.abs(run['x1']).max(), np.abs(run['x2']).max())
        peak['v'] = max(peak['v'], np.abs(run['v']).max())
        if mode != 'dsmc_ltro':
            est = np.abs(np.column_stack([run[f] for f in topics.ESTIMATE.fields[1:]]))
            peak['est'] = np.maximum(peak['est'], est.max(axis=0))
    assert 100 * peak['x'] < min(LIMITS.state_limit)
    assert np.all(50 * peak['est'] < np.array(LIMITS.estimate_limit))
    assert 5 * peak['v'] < params.ControllerParams().v_max
    assert 50 * peak['v'] < params.node_settings('plant_sim').command_limit


# --------------------------------------------------------------------- stamp gate

def _gate():
    s = params.node_settings('controller')
    return inputs.StampGate(s.max_stamp_gap, s.resync_after_s, s.max_stamp_skip)


def test_far_future_stamp_is_dropped_and_never_becomes_the_reference():
    # Killer 1 of issue 10: one state stamped 1e12, after which every real state was
    # "not newer than 1e12".
    g = _gate()
    now = 100.0
    assert g.offer(0.0, now) == inputs.FIRST
    for k in range(1, 50):
        if k == 10:
            assert g.offer(1e12, now) == inputs.JUMP
        assert g.offer(k * DT, now) == inputs.ACCEPT
        now += DT
    assert g.reference == 49 * DT and g.counts[inputs.JUMP] == 1 and g.resyncs == 0


def test_backwards_and_repeated_stamps_are_dropped():
    g = _gate()
    assert g.offer(1.0, 0.0) == inputs.FIRST
    assert g.offer(1.0, 0.01) == inputs.OLD
    assert g.offer(0.5, 0.02) == inputs.OLD
    assert g.offer(1.01, 0.03) == inputs.ACCEPT
    assert g.counts[inputs.OLD] == 2


def test_a_paused_stream_may_continue_by_the_elapsed_time():
    # A driver stalled for 1 s then continues with its true stamps: plausible.
    g = _gate()
    g.offer(0.0, 0.0)
    assert g.offer(0.06, 0.0) == inputs.JUMP           # 6 periods at once: no
    assert g.offer(1.0, 1.0) == inputs.ACCEPT          # 1 s later, 1 s on: yes


def test_lost_messages_are_skipped_after_three_consistent_ones():
    # A reader that lost messages behind a bursting writer: stamps jump ahead by more
    # than the allowance, then continue. The third is taken; the two before count as
    # skip, not jump, and the stream goes on.
    g = _gate()
    for k in range(10):
        g.offer(k * DT, 0.0)
    assert g.offer(0.3, 0.001) == inputs.JUMP
    assert g.offer(0.31, 0.002) == inputs.JUMP
    assert g.offer(0.32, 0.003) == inputs.SKIP
    assert g.offer(0.33, 0.004) == inputs.ACCEPT
    assert g.counts == {inputs.OLD: 0, inputs.JUMP: 0, inputs.SKIP: 2} and g.skips == 1


def test_a_stray_stream_ahead_of_the_live_one_never_takes_over():
    g = _gate()
    now = 0.0
    for k in range(300):
        assert g.offer(k * DT, now) in (inputs.FIRST, inputs.ACCEPT)
        assert g.offer(0.5 + k * DT, now + DT / 2) == inputs.JUMP   # 0.5 s ahead
        now += DT
    assert g.skips == 0 and g.resyncs == 0 and g.counts[inputs.JUMP] == 300


def test_far_future_triples_are_not_skips():
    g = _gate()
    g.offer(5.0, 0.0)
    for k in range(3):
        assert g.offer(1e12 + k * DT, 0.001 * k) == inputs.JUMP
    assert g.offer(5.01, 0.01) == inputs.ACCEPT and g.skips == 0


def test_clock_restart_is_followed_within_the_bound_and_once():
    # A driver restarted its clock at 0: rejected as old for resync_after, then the
    # new stream is the reference (RESYNC once), and it is followed from then on.
    g = _gate()
    now, t = 0.0, 0.0
    for _ in range(300):
        g.offer(t, now)
        t, now = t + DT, now + DT
    t = 0.0
    verdicts = []
    restart = now
    while True:
        v = g.offer(t, now)
        verdicts.append(v)
        t, now = t + DT, now + DT
        if v == inputs.RESYNC:
            break
        assert now - restart < g.resync_after + 2 * DT, 'not followed within the bound'
    assert set(verdicts[:-1]) == {inputs.OLD}
    assert g.resyncs == 1
    for _ in range(100):
        assert g.offer(t, now) == inputs.ACCEPT
        t, now = t + DT, now + DT
    assert g.resyncs == 1


def test_single_wild_messages_never_resync():
    # One wild stamp now and then, while the real stream stopped: never a new reference.
    g = _gate()
    g.offer(5.0, 0.0)
    for i in range(1, 200):
        assert g.offer(1e6 * i, 0.1 * i) == inputs.JUMP
    assert g.resyncs == 0 and g.reference == 5.0


def test_a_consistent_stray_stream_beside_the_live_one_never_resyncs():
    # A stray replay of an old bag while the real stream runs: dropped, no takeover.
    g = _gate()
    now = 0.0
    for k in range(500):
        assert g.offer(10.0 + k * DT, now) in (inputs.FIRST, inputs.ACCEPT)
        assert g.offer(k * DT, now + DT / 2) == inputs.OLD
        now += DT
    assert g.resyncs == 0


def test_resync_disabled_with_zero():
    g = inputs.StampGate(0.05, 0.0)
    g.offer(5.0, 0.0)
    for k in range(500):                      # the stream from 0 never reaches 5.0
        assert g.offer(k * DT, 1.0 + k * DT) == inputs.OLD
    assert g.resyncs == 0


def test_a_stamp_within_the_answered_streams_newest_is_no_jump_however_late_its_reference():
    """An observer stopped for 2.5 s delivered its last estimate (5.37) on waking and the
    next (8.01) 1.1 s later: by elapsed time a jump, but the controller has the state."""
    g = inputs.StampGate(0.05, 0.5, 1.0)
    g.offer(5.36, 100.0)
    assert g.offer(5.37, 102.5) == inputs.ACCEPT           # delivered late
    assert g.offer(8.01, 103.6) == inputs.JUMP              # elapsed alone: 1.1 s
    g = inputs.StampGate(0.05, 0.5, 1.0)
    g.offer(5.36, 100.0)
    g.offer(5.37, 102.5)
    assert g.offer(8.01, 103.6, ceiling=8.9) == inputs.ACCEPT and g.reference == 8.01
    assert g.offer(8.94, 103.61, ceiling=8.9) == inputs.ACCEPT     # within max_gap
    # beyond the answered stream's newest by more than max_gap: still a jump, and 1e12
    assert g.offer(9.2, 103.62, ceiling=9.0) == inputs.JUMP
    assert g.offer(1e12, 103.63, ceiling=9.0) == inputs.JUMP
    assert g.offer(8.5, 103.64, ceiling=9.0) == inputs.OLD         # never backwards
    assert g.counts == {inputs.OLD: 1, inputs.JUMP: 2, inputs.SKIP: 0} and g.resyncs == 0


def test_interval_rule():
    r = inputs.IntervalRule(0.1)
    assert not r.needs_reset(None, 5.0)
    assert not r.needs_reset(1.0, 1.1)
    assert r.needs_reset(1.0, 1.2) and r.resets == 1


# -------------------------------------------------------------------- matchers

def test_state_pairing_pairs_by_stamp_and_discards_the_older():
    p = inputs.StatePairing(max_pending=5)
    assert p.add_state(0.0, [1.0, 2.0]) is None
    t, x, est = p.add_estimate(0.0, np.arange(9.0))
    assert t == 0.0 and list(x) == [1.0, 2.0] and est[8] == 8.0
    p.consume(0.0)
    assert p.add_state(0.01, [0, 0]) is None          # its estimate never comes
    assert p.add_estimate(0.02, np.zeros(9)) is None
    assert p.add_state(0.02, [0, 0])[0] == 0.02
    assert p.unmatched == 1 and p.last_older == 1
    p.consume(0.02)
    assert p.add_state(0.02, [0, 0]) is None and p.unmatched == 2   # already used


def test_state_pairing_uses_the_estimate_that_came_before_a_switch():
    """dsmc_ltro -> smc: the estimate stamped t came before the state that queued the switch."""
    p = inputs.StatePairing()
    p.consume(3.99)                                     # dsmc_ltro stepped on its state
    p.remember_estimate(4.0, np.full(9, 4.0))           # not paired while in dsmc_ltro
    t, x, est = p.add_state(4.0, [1.0, 2.0])            # the switch needs it now
    assert t == 4.0 and list(x) == [1.0, 2.0] and est[0] == 4.0
    assert p.unmatched == 0
    # A spare of another stamp is never paired, and is gone after the next state.
    p.consume(4.0)
    p.remember_estimate(4.01, np.zeros(9))
    assert p.add_state(4.02, [0, 0]) is None and p.spare is None
    assert p.add_estimate(4.02, np.zeros(9))[0] == 4.02


def test_state_pairing_is_bounded():
    p = inputs.StatePairing(max_pending=5)
    for k in range(100):
        p.add_state(k * DT, [0, 0])
    assert len(p.states) <= 6


def test_command_pairing_lockstep_waits_real_time_uses_latest():
    for sync in ('lockstep', 'real_time'):
        p = inputs.CommandPairing(sync)
        p.add_state(0.0, [1, 2])
        t, x, v = p.pop_ready()
        assert (t, v) == (0.0, None)
        p.commit(0.0, None)
        p.add_state(0.01, [1, 2])
        assert p.pop_ready() is None                   # command of 0.0 not in yet
        p.add_state(0.02, [1, 2])
        got = p.pop_ready()
        if sync == 'lockstep':
            assert got is None
            p.add_command(0.0, 3.0)
            got = p.pop_ready()
            assert got[2] == 3.0
        else:
            assert got[0] == 0.01 and got[2] == 0.0 and p.late_commands == 1


def test_command_pairing_keeps_early_commands_and_evicts_junk_first():
    # A command may arrive before its state (a replayed bag's backlog): it is kept and
    # used; over the bound a far-future junk stamp goes before the real commands.
    p = inputs.CommandPairing('lockstep', max_pending=3)
    p.add_state(0.0, [0, 0])
    p.commit(*p.pop_ready()[::2])
    for t in (0.0, 0.01, 0.02):
        assert p.add_command(t, t)
    assert p.add_command(1e12, 1.0) and 1e12 not in p.commands and p.commands_evicted == 1
    p.add_state(0.01, [0, 0])
    assert p.pop_ready()[2] == 0.0


def test_command_pairing_index_matches_its_commands_and_the_brute_force_input():
    """The sorted index of the stored commands (a step looks up the newest and drops the
    oldest in O(log n)) is the dict's stamps in order after every operation, and the
    no-echo input of each step is the one computed from all stored commands, over
    seeded sequences with late, duplicate, far-future commands and evictions."""
    rng = np.random.default_rng(7)
    for case in range(40):
        tau = float(rng.choice([0.005, 0.03, 0.2]))
        p = inputs.CommandPairing('real_time', max_pending=int(rng.choice([5, 50, 10000])),
                                  no_echo_latency=tau)
        k, checked = 0, 0
        for _ in range(600):
            op = rng.random()
            if op < 0.45:      # a command: mostly the next one, some late, some repeated
                s = 0.01 * max(k - int(rng.integers(0, 8)), 0)
                if rng.random() < 0.03:
                    s = float(rng.choice([1e12, 1e300, -5.0]))
                p.add_command(s, float(rng.normal()))
            elif op < 0.8:
                k += 1
                p.add_state(0.01 * k, [0.0, 0.0])
            else:
                t0 = p.prev_t
                want = None
                if p.pending and t0 is not None:
                    t = p.pending[0][0]
                    want = inputs.assumed_input(
                        sorted(c for c in p.commands.items() if c[0] + tau < t), tau, t0, t)
                got = p.pop_ready()
                if got is not None:
                    if want is not None and not p.echoing:
                        assert (got[2], p.v_mean) == want, (case, got[0])
                        checked += 1
                    before = dict(p.commands)
                    p.commit(got[0], got[2])
                    assert p.commands == {s: v for s, v in before.items()
                                          if not s < got[0] - p.keep_s}, case
            assert p._keys == sorted(p.commands), case
        assert checked > 0, case


def test_command_pairing_takes_the_command_the_plant_held():
    """plant_sim's /plant/timing names the command it held over a step: the observer
    integrates with it, not with the one stamped for that step (late at the plant)."""
    for sync in ('lockstep', 'real_time'):
        p = inputs.CommandPairing(sync)
        p.add_state(0.0, [0, 0])
        p.commit(*p.pop_ready()[::2])
        assert p.add_applied(0.0, -1.0)              # nothing held yet: v = 0
        p.add_command(0.0, 5.0)                       # late at the plant's tick
        p.add_state(0.01, [0, 0])
        r = p.pop_ready()
        assert r[0] == 0.01 and r[2] == 0.0
        p.commit(r[0], r[2])
        p.add_command(0.01, 7.0)
        assert p.add_applied(0.01, 0.0)              # the plant held command 0.0
        p.add_state(0.02, [0, 0])
        r = p.pop_ready()
        assert r[0] == 0.02 and r[2] == 5.0
        p.commit(r[0], r[2])
        # an applied command the observer never got: the stamp rule decides
        assert p.add_applied(0.02, 0.015)
        p.add_command(0.02, 9.0)
        p.add_state(0.03, [0, 0])
        assert p.pop_ready()[2] == 9.0
        assert not p.add_applied(0.0, 0.0)           # an interval already integrated


def _step(p, t):
    p.add_state(t, [0, 0])
    r = p.pop_ready()
    if r is not None:
        p.commit(r[0], r[2])
    return r


def test_without_an_echo_the_pairing_assumes_the_latency_in_real_time():
    """A driver that never echoes: command s holds from s + no_echo_latency on; the
    input in force at t and the mean of the piecewise input over the interval."""
    p = inputs.CommandPairing('real_time', no_echo_latency=0.004)
    _step(p, 0.0)
    p.add_command(0.0, 1.0)
    r = _step(p, 0.01)
    assert r[2] == 1.0 and p.v_mean == pytest.approx(0.6)       # 0 for 4 ms, then 1
    p.add_command(0.01, 2.0)
    r = _step(p, 0.02)
    assert r[2] == 2.0 and p.v_mean == pytest.approx(1.6)       # 1 for 4 ms, then 2
    # a latency above the interval: the command of the previous sample holds throughout
    q = inputs.CommandPairing('real_time', no_echo_latency=0.012)
    _step(q, 0.0)
    q.add_command(0.0, 1.0)
    r = _step(q, 0.01)
    assert r[2] == 0.0 and q.v_mean == 0.0
    q.add_command(0.01, 2.0)
    r = _step(q, 0.02)
    assert r[2] == 1.0 and q.v_mean == pytest.approx(0.8)       # 0 for 2 ms, then 1
    assert inputs.assumed_input([(0.0, 1.0), (0.01, 2.0)], 0.012, 0.01, 0.02) == (
        r[2], q.v_mean)


def test_the_assumed_latency_is_unused_in_lockstep_and_while_the_plant_echoes():
    lock = inputs.CommandPairing('lockstep', no_echo_latency=0.004)
    _step(lock, 0.0)
    lock.add_command(0.0, 1.0)
    r = _step(lock, 0.01)
    assert r[2] == 1.0 and lock.v_mean is None                  # the stamp rule
    p = inputs.CommandPairing('real_time', no_echo_latency=0.004)
    _step(p, 0.0)
    for k in range(1, 300):
        p.add_command((k - 1) * DT, float(k))
        if k < 100:
            p.add_applied((k - 1) * DT, (k - 1) * DT)          # echoed for 1 s
        r = _step(p, k * DT)
        assert r[2] == float(k)
        if k <= 195:                 # echoed, or its last word less than 1 s ago
            assert p.echoing and p.v_mean is None, k
        elif k >= 205:               # the echo stopped over 1 s ago: the assumed latency
            assert not p.echoing and p.v_mean == pytest.approx(k - 0.4), k


@pytest.mark.parametrize('bad', [-0.001, math.nan, math.inf, 1e300, 1.0])
def test_a_bad_assumed_latency_is_refused_by_name(bad):
    with pytest.raises(ValueError, match='no_echo_latency'):
        inputs.CommandPairing('real_time', no_echo_latency=bad)


def test_pairing_gives_the_mean_of_the_piecewise_input_a_driver_echoes():
    """A driver that applies on arrival says from when the named command held; before
    it the previous interval's input did: v_mean is the mean over the interval."""
    p = inputs.CommandPairing('real_time')
    p.add_state(0.0, [0, 0])
    p.commit(*p.pop_ready()[::2])
    p.add_command(0.0, 2.0)
    assert p.add_applied(0.0, 0.0)                    # held throughout: no mean
    p.add_state(0.01, [0, 0])
    r = p.pop_ready()
    assert r[2] == 2.0 and p.v_mean is None
    p.commit(r[0], r[2])
    p.add_command(0.01, 5.0)
    assert p.add_applied(0.01, 0.01, 0.004)           # 2.0 for 4 ms, then 5.0 for 6 ms
    p.add_state(0.02, [0, 0])
    r = p.pop_ready()
    assert r[2] == 5.0 and p.v_mean == pytest.approx((0.004 * 2.0 + 0.006 * 5.0) / 0.01)
    p.commit(r[0], r[2])
    # finite nonsense: an onset past the interval is the old input throughout, for this
    # interval only
    p.add_command(0.02, 7.0)
    assert p.add_applied(0.02, 0.02, 1e300)
    p.add_state(0.03, [0, 0])
    r = p.pop_ready()
    assert r[2] == 7.0 and p.v_mean == 5.0
    p.commit(r[0], r[2])
    p.add_command(0.03, 1.0)
    p.add_state(0.04, [0, 0])                         # no echo for this interval
    r = p.pop_ready()
    assert r[2] == 1.0 and p.v_mean is None


# ------------------------------------------------------------ watchdog, publishers

def test_watchdog_trips_once_per_outage_and_only_when_armed():
    w = inputs.Watchdog(0.2)
    assert not w.poll(100.0)                   # never kicked: disarmed
    w.kick(0.0)
    assert not w.poll(0.2)
    assert w.poll(0.21) and w.poll(0.5) and w.trips == 1 and w.tripped
    w.kick(0.6)
    assert not w.tripped and not w.poll(0.7)
    assert w.poll(1.0) and w.trips == 2
    off = inputs.Watchdog(0.0)
    off.kick(0.0)
    assert not off.poll(1e9)


def _outage_return(hold):
    """Phase-locked return of an outage: the timer 2 ms, the estimate 4 ms after a state.

    The observer is back at k = 100. Returns (stamp of the first step or None, the
    stamps the safe command answered, the watchdog).
    """
    dt = 0.01
    pairing, w = inputs.StatePairing(), inputs.Watchdog(0.5, hold=hold)
    w.kick(0.0)
    pairing.consume(0.0)
    answered = []
    for k in range(60, 300):
        t, now = round(k * dt, 2), k * dt
        pairing.add_state(t, [0.0, 0.0])
        if w.poll(now + 0.002):
            pairing.consume(t)
            w.answered(t)
            answered.append(t)
        if k < 100:
            continue
        pair = pairing.add_estimate(t, [t])
        if pair is not None:
            w.kick(now + 0.004)
            return pair[0], answered, w
        w.late(t, now + 0.004)
    return None, answered, w


def test_a_late_estimate_of_an_answered_stamp_holds_the_safe_command_until_a_pair():
    # without the hold the timer answers every state before its estimate comes
    stepped, answered, w = _outage_return(0.0)
    assert stepped is None and answered[-1] == 2.99 and w.tripped and w.holds == 0
    # with it, the state after the first late estimate waits for its own
    stepped, answered, w = _outage_return(0.05)
    assert w.trips == 1 and answered[0] == 0.6 and answered[-1] == 1.0
    assert stepped == 1.01 and not w.tripped and w.holds == 1


def test_watchdog_holds_only_for_recent_answered_stamps_and_only_while_tripped():
    w = inputs.Watchdog(0.5, hold=0.05)
    w.kick(0.0)
    assert not w.late(0.1, 0.1)                  # not tripped: nothing to hold
    assert w.poll(1.0)
    w.answered(1.0)
    assert not w.late(0.4, 1.0)                  # older than timeout before 1.0: backlog
    assert not w.late(1.2, 1.0)                  # not answered yet: it will pair
    assert w.late(0.6, 1.0) and w.holds == 1
    assert not w.poll(1.04) and w.tripped        # held: still an outage, no command
    assert w.poll(1.05)                          # the hold ran out: the safe command again
    assert w.trips == 1
    none = inputs.Watchdog(0.5)                  # hold 0: never holds
    none.kick(0.0)
    assert none.poll(1.0)
    none.answered(1.0)
    assert not none.late(1.0, 1.0) and none.poll(1.01)
    w.kick(2.0)                                  # a step ends the trip and the hold
    assert not w.late(1.0, 2.0) and not w.poll(2.4) and w.poll(2.6) and w.trips == 2


def test_publisher_watch_names_both_and_warns_once_per_change():
    w = inputs.PublisherWatch('/plant/state')
    assert w.update(['plant_sim']) is None
    text = w.update(['plant_sim', 'bad_driver'])
    assert 'bad_driver' in text and 'plant_sim' in text and w.events == 1
    assert w.update(['bad_driver', 'plant_sim']) is None
    assert w.update(['plant_sim']) is None
    assert w.update(['plant_sim', 'replay']) is not None and w.events == 2
    assert 'two drivers or a stray replay' in w.update(['plant_sim', 'other'])


def test_publisher_watch_says_when_one_name_is_there_twice():
    """After a respawn DDS still lists the SIGKILLed instance: the warning says so."""
    w = inputs.PublisherWatch('/controller/command')
    text = w.update(['controller', 'controller'])
    assert text.startswith('2 publishers on /controller/command: controller, controller')
    assert 'restarted node' in text and 'lease' in text and w.events == 1


# ------------------------------------------------------------------- hypothesis

_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, 1.0, -1.0, 1e300, -1e300, 1e12, 5e-324]))
_msgs = st.lists(st.tuples(st.lists(_values, min_size=0, max_size=5),
                           st.sampled_from([None, topics.STATE.label, 'x,y']),
                           st.floats(0.0, 0.2)), max_size=60)


@settings(max_examples=150, deadline=None)
@given(_msgs)
def test_arbitrary_sequences_never_give_non_finite_output_nor_a_stuck_gate(seq):
    chk = _state_check()
    gate = _gate()
    pairing = inputs.StatePairing()
    now = 0.0
    for data, label, wait in seq:
        now += wait
        try:
            arr = chk.check(data, label)
        except inputs.InputRejected:
            continue
        assert np.all(np.isfinite(arr)) and np.all(np.abs(arr[1:]) <= 1000.0)
        if gate.offer(arr[0], now) in (inputs.OLD, inputs.JUMP):
            continue
        assert gate.reference == arr[0]
        pairing.add_state(arr[0], arr[1:])
    # Not stuck: whatever came before, a clean stream from some stamp on is followed,
    # at the latest after resync_after, and pairs.
    base = 0.0 if gate.reference is None else gate.reference
    # ahead (a pause) or far behind; ahead only where float64 still resolves 10 ms
    t0 = base + 1.0 if len(seq) % 2 and abs(base) < 1e9 else -1000.0
    now += 1.0
    accepted = 0
    for k in range(200):
        t = t0 + k * DT
        arr = chk.check([t, 0.5, -0.5], topics.STATE.label)
        verdict = gate.offer(arr[0], now)
        if verdict not in (inputs.OLD, inputs.JUMP):
            accepted += 1
            if pairing.is_stale(t):
                pairing.clear()      # what the node does on RESYNC
            pairing.add_state(t, arr[1:])
            assert pairing.add_estimate(t, np.zeros(9)) is not None
            pairing.consume(t)
        now += DT
    assert accepted >= 200 - (gate.resync_after + 2 * DT) / DT


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(['s', 'c']), st.floats(-1.0, 2.0),
                          st.floats(-2e4, 2e4)), max_size=80))
def test_command_pairing_never_sticks(seq):
    p = inputs.CommandPairing('real_time', max_pending=50)
    for kind, t, v in seq:
        if kind == 's':
            p.add_state(t, [0.0, 0.0])
        elif v > 1e4:
            p.add_applied(t, v - 1.5e4)   # the plant's word, some stamps unknown
        else:
            p.add_command(t, v)
        while (r := p.pop_ready()) is not None:
            assert r[2] is None or math.isfinite(r[2])
            p.commit(r[0], r[2])
    assert len(p.pending) <= 51 and len(p.commands) <= 50 and len(p.applied) <= 50
    # A fresh stream after the last stamp always gets through.
    t = (p.prev_t or 0.0) + 10.0
    p.clear()
    for k in range(5):
        p.add_state(t + k * DT, [0.0, 0.0])
        p.add_command(t + k * DT, 1.0)
        r = p.pop_ready()
        assert r is not None and r[0] == t + k * DT
        p.commit(r[0], r[2])


# ------------------------------------------- the pipeline around the real core loop

def _loop_with_junk(junk, mode='dsmc', steps=500):
    """The closed loop of design.md on the simulated graph (ndsmc_core.simgraph: the
    nodes' own runners, ROS-free), with ``junk`` {step: [(data, label), ...]} published
    on /plant/state before the real state of that step. Returns the plant's states and
    every estimate and command the nodes published."""
    from ndsmc_core import simgraph
    inject = {k: [(topics.STATE.topic, d, label) for d, label in msgs]
              for k, msgs in junk.items()}
    out = simgraph.Graph(controller=params.ControllerParams(mode=mode)).run(steps, inject)
    return {'x': out['x'], 'est': out['estimate'], 'cmd': out['command']}


_JUNK = st.lists(st.tuples(
    st.integers(1, 400),
    st.one_of(
        st.lists(_values, max_size=4).map(lambda d: (d, None)),
        st.tuples(st.floats(-1e13, 1e13), _values, _values).map(lambda d: (list(d), None)),
        st.sampled_from([([1.0, 1e300, -1e300], None), ([1e12, 0.0, 0.0], None),
                         ([0.0, 0.0, 0.0], topics.STATE.label)]))), max_size=12)


@settings(max_examples=12, deadline=None)
@given(_JUNK)
def test_junk_on_the_state_topic_never_changes_the_loop(junk_list):
    # The two killers of issue 10 and any other junk: the loop through the pipeline is
    # exactly the clean loop (every junk message is dropped), all outputs finite.
    junk = {}
    for k, msg in junk_list:
        junk.setdefault(k, []).append(msg)
    clean = _CLEAN.setdefault('dsmc', _loop_with_junk({}))
    got = _loop_with_junk(junk)
    for key in ('x', 'est', 'cmd'):
        assert np.all(np.isfinite(got[key]))
    # A junk message with a plausible stamp and small values is indistinguishable from
    # a real state; it may pass. Then the loop differs but stays bounded and converges.
    # Plausible: injected before the state of step k, so after the reference (k - 1) DT
    # and within max_stamp_gap plus the DT elapsed (hypothesis found 0.0078 at k = 1).
    gap = params.node_settings('controller').max_stamp_gap
    plausible = any(len(d) == 3 and all(map(math.isfinite, d)) and max(map(abs, d[1:])) <= 1e3
                    and 0 < d[0] - (k - 1) * DT <= gap + DT for k, (d, _l) in junk_list)
    if not plausible:
        np.testing.assert_array_equal(got['cmd'], clean['cmd'])
        np.testing.assert_array_equal(got['x'], clean['x'])
    assert np.abs(got['x'][-100:, 1]).max() < 0.05


_CLEAN = {}
