"""The replay's playback decisions (ndsmc_bag.playback) under a simulated steady clock.

No ROS: the loop of ``play`` runs with a clock that ``wait`` advances, and controls
applied at given steady times, as the replay node's services, parameters and keys apply
them between two messages. tests/test_bag_graph.py drives the same controls over DDS.
"""

import random
import re

import pytest

from ndsmc_bag import playback
from ndsmc_bag.playback import Timeline

MS = 1_000_000
LOGS = [i * 10 * MS for i in range(100)]         # a 100 Hz bag of 1 s, log times in ns


class Sim:
    """A steady clock that only ``wait`` advances, and controls due at steady times."""

    def __init__(self, controls=(), poll=0.05):
        self.t = 0.0
        self.poll = poll
        self.controls = sorted(controls, key=lambda c: c[0])
        self.out = []                            # (steady time, log_ns) published
        self.paused_waits = 0

    def clock(self):
        return self.t

    def wait(self, left):
        if left is None:
            self.paused_waits += 1
        step = self.poll if left is None else min(left, self.poll)
        if self.controls:                        # a control comes at its own time
            step = min(step, max(0.0, self.controls[0][0] - self.t))
        self.t += step
        self._apply()

    def _apply(self):
        while self.controls and self.controls[0][0] <= self.t + 1e-12:
            _at, act = self.controls.pop(0)
            act(self.tl, self.t)

    def run(self, tl, logs=LOGS):
        self.tl = tl
        self._apply()

        def messages(start):
            return [(ns, ns) for ns in logs if ns >= start]

        return playback.play(messages, tl, self.clock, self.wait,
                             lambda msg, ns: self.out.append((self.t, ns)))


def times(sim):
    return [t for t, _ in sim.out]


def logs(sim):
    return [ns for _, ns in sim.out]


def test_each_message_at_its_log_time_over_the_rate():
    sim = Sim()
    assert sim.run(Timeline(0, LOGS[-1], 0.0, rate=2.0)) == 100
    assert logs(sim) == LOGS
    assert times(sim) == pytest.approx([ns / 1e9 / 2.0 for ns in LOGS], abs=1e-9)


def test_a_pause_delays_the_rest_by_its_length_and_loses_nothing():
    sim = Sim([(0.305, lambda tl, now: tl.pause(now)),
               (1.305, lambda tl, now: tl.resume(now))])
    sim.run(Timeline(0, LOGS[-1], 0.0))
    assert logs(sim) == LOGS
    ts = times(sim)
    assert not [t for t in ts if 0.305 < t < 1.305]
    assert ts[:31] == pytest.approx([ns / 1e9 for ns in LOGS[:31]], abs=1e-9)
    assert ts[31:] == pytest.approx([ns / 1e9 + 1.0 for ns in LOGS[31:]], abs=1e-9)


def test_a_rate_change_continues_from_the_position_at_the_new_rate():
    sim = Sim([(0.5, lambda tl, now: tl.set_rate(4.0, now))])
    sim.run(Timeline(0, LOGS[-1], 0.0))
    assert logs(sim) == LOGS
    after = [(t, ns) for t, ns in sim.out if t > 0.5]
    assert [t for t, _ in after] == pytest.approx([0.5 + (ns / 1e9 - 0.5) / 4.0
                                                   for _, ns in after], abs=1e-9)


def test_start_paused_plays_next_one_at_a_time_and_resumes_from_the_last_one():
    steps = [(0.1 * (i + 1), lambda tl, now: tl.play_next()) for i in range(3)]
    sim = Sim(steps + [(2.0, lambda tl, now: tl.resume(now))])
    sim.run(Timeline(0, LOGS[-1], 0.0, paused=True))
    assert logs(sim) == LOGS
    ts = times(sim)
    assert ts[:3] == pytest.approx([0.1, 0.2, 0.3], abs=1e-9)
    # The position moved to the third message (log 0.02 s); resumed at 2.0 s.
    assert ts[3:] == pytest.approx([2.0 + ns / 1e9 - 0.02 for ns in LOGS[3:]], abs=1e-9)
    assert sim.paused_waits > 0


def test_play_next_while_playing_does_nothing():
    tl = Timeline(0, LOGS[-1], 0.0)
    assert tl.play_next() is False
    assert tl.pause(0.0) and tl.play_next() is True
    assert tl.pause(0.0) is False and tl.resume(0.0) and tl.resume(0.0) is False


@pytest.mark.parametrize('target_s', [0.2, 0.8])
def test_a_seek_plays_from_the_first_message_at_or_after_the_target(target_s):
    target = int(target_s * 1e9)
    sim = Sim([(0.505, lambda tl, now: tl.seek(target, now))])
    sim.run(Timeline(0, LOGS[-1], 0.0))
    before, after = logs(sim)[:51], sim.out[51:]
    assert before == LOGS[:51] and times(sim)[50] == pytest.approx(0.5, abs=1e-9)
    assert [ns for _, ns in after] == [ns for ns in LOGS if ns >= target]
    assert [t for t, _ in after] == pytest.approx(
        [0.505 + (ns - target) / 1e9 for _, ns in after], abs=1e-9)


def test_the_playback_duration_ends_the_playback():
    sim = Sim()
    assert sim.run(Timeline(100 * MS, LOGS[-1], 0.0, duration_s=0.25)) == 26
    assert logs(sim) == [ns for ns in LOGS if 100 * MS <= ns <= 350 * MS]


def test_a_stop_ends_at_once():
    stop = {'now': False}
    sim = Sim([(0.2, lambda tl, now: stop.update(now=True))])
    n = playback.play(lambda s: [(ns, ns) for ns in LOGS], Timeline(0, LOGS[-1], 0.0),
                      sim.clock, lambda left: (setattr(sim, 'tl', None), sim.wait(left)),
                      lambda m, ns: sim.out.append((sim.t, ns)), lambda: stop['now'])
    # The message due at 0.2 s, when the stop came, is not published.
    assert n == len(sim.out) == 20 and logs(sim) == LOGS[:20]


def test_the_controls_are_served_while_messages_are_due_back_to_back():
    """At the highest rate every message is due at once: the loop still serves the
    controls (wait(0)) every SERVE_S, so a pause takes effect within the burst."""
    t = {'now': 0.0}
    waits = []

    def publish(msg, ns):
        t['now'] += 0.001                        # publishing takes 1 ms

    def wait(left):
        waits.append(left)
        if len(waits) == 1:
            tl.pause(t['now'])

    def resume_later(left):
        wait(left)
        if left is None:
            tl.resume(t['now'])

    tl = Timeline(0, LOGS[-1], 0.0, rate=playback.MAX_RATE)
    n = playback.play(lambda s: [(ns, ns) for ns in LOGS], tl, lambda: t['now'],
                      resume_later, publish)
    assert n == 100
    assert waits[0] == 0.0 and None in waits          # served within the burst, paused
    assert waits.index(None) == 1


@pytest.mark.parametrize('rate, expected', [
    (0.0, 'rate must be finite and > 0, got 0.0'),
    (-1, 'rate must be finite and > 0, got -1'),
    (float('nan'), 'rate must be finite and > 0, got nan'),
    (1e400, 'rate must be finite and > 0, got inf'),
    ('fast', "rate must be a number > 0, got 'fast'"),
    (1e300, 'rate must be at most 1e+06, got 1e+300'),
])
def test_a_bad_rate_is_refused_and_changes_nothing(rate, expected):
    tl = Timeline(0, LOGS[-1], 0.0, rate=2.0)
    with pytest.raises(ValueError, match=re.escape(expected)):
        tl.set_rate(rate, 0.3)
    assert tl.rate == 2.0 and tl.position(0.5) == 1_000_000_000
    with pytest.raises(ValueError, match='rate must be finite'):
        Timeline(0, 1, 0.0, rate=rate if rate not in ('fast', 1e300) else 0)


@pytest.mark.parametrize('target', [-1, LOGS[-1] + 1, 10 ** 30])
def test_a_seek_outside_the_bag_is_refused_and_changes_nothing(target):
    tl = Timeline(0, LOGS[-1], 0.0)
    with pytest.raises(ValueError, match=r'outside the bag \[0, 990000000\] ns'):
        tl.seek(target, 0.4)
    assert not tl.seek_pending and tl.position(0.5) == 500 * MS


@pytest.mark.parametrize('seconds, expected', [
    (0.5, 1_500_000_000), ('0.25', 1_250_000_000), (0.0, 1_000_000_000),
    (1e300, None), (-1.0, None), (float('nan'), None), (0.991, None), ('soon', None)])
def test_the_seek_target_in_seconds_after_the_bag_start(seconds, expected):
    tl = Timeline(1_000_000_000, 1_990_000_000, 0.0)
    if expected is None:
        with pytest.raises(ValueError, match='outside the played part of the bag, '
                           r'\[0, 0.99\] s after its start|expected seconds'):
            playback.seek_target(seconds, 1_000_000_000, tl)
    else:
        assert playback.seek_target(seconds, 1_000_000_000, tl) == expected


def test_bad_durations_are_refused():
    for bad in (-0.1, float('inf'), float('nan')):
        with pytest.raises(ValueError, match='playback duration must be finite and >= 0'):
            Timeline(0, 1, 0.0, duration_s=bad)


def test_the_keys_of_ros2_bag_play():
    assert playback.split_keys(b' \x1b[C\x1b[A\x1b[Bx\x1b') == [
        b' ', b'\x1b[C', b'\x1b[A', b'\x1b[B', b'x', b'\x1b']
    tl = Timeline(0, LOGS[-1], 0.0)
    assert playback.apply_key(tl, b' ', 0.1) == 'toggle_paused' and tl.paused
    assert playback.apply_key(tl, b'\x1b[C', 0.1) == 'play_next' and tl.wait_for(0, 0.1) == 0
    assert playback.apply_key(tl, b'\x1b[A', 0.1) == 'faster'
    assert tl.rate == pytest.approx(1.1)
    assert playback.apply_key(tl, b'\x1b[B', 0.1) == 'slower'
    assert tl.rate == pytest.approx(1.0)
    assert playback.apply_key(tl, b'q', 0.1) is None and tl.paused


@pytest.mark.parametrize('seed', range(20))
def test_random_controls_play_every_message_once_in_order(seed):
    """Seeded sequences of pause, resume, toggle, play-next and rate changes: every
    message is published once, in log order, at non-decreasing times, and none while
    paused but the ones asked for with play-next."""
    rng = random.Random(seed)
    acts = [lambda tl, now: tl.pause(now), lambda tl, now: tl.resume(now),
            lambda tl, now: tl.toggle_paused(now), lambda tl, now: tl.play_next(),
            lambda tl, now: tl.set_rate(rng.uniform(0.1, 10.0), now)]
    controls = sorted((rng.uniform(0, 3), rng.choice(acts)) for _ in range(40))
    controls.append((5.0, lambda tl, now: tl.resume(now)))
    sim = Sim(controls)
    unasked = []

    def publish(msg, ns):
        if sim.tl.paused and sim.tl._steps == 0:
            unasked.append(ns)
        sim.out.append((sim.t, ns))

    sim.tl = Timeline(0, LOGS[-1], 0.0, paused=rng.random() < 0.5)
    n = playback.play(lambda s: [(ns, ns) for ns in LOGS if ns >= s], sim.tl, sim.clock,
                      sim.wait, publish)
    assert n == 100 and logs(sim) == LOGS
    assert all(a <= b for a, b in zip(times(sim), times(sim)[1:]))
    assert unasked == []
