"""The replay's decisions without ROS: which message plays when, under pause, rate and seek.

:class:`Timeline` maps steady time to bag time: ``bag = anchor_bag + (now - anchor_wall)
* rate`` while playing, constant while paused. Every control re-anchors it at the
current position, so a pause, a rate change or a seek never makes the playback jump or
replay what was already played (but a seek, which jumps by definition). :func:`play`
is the playback loop: it asks the timeline how long to wait before the next message,
calls ``wait`` (where the node answers its services and reads the keyboard) and
``publish``, and restarts the message source after a seek. The controls are the ones of
``ros2 bag play``: pause, resume, toggle, play-next (one message while paused; the
playback position moves to it), seek (to a bag time) and the rate, plus
``--start-paused`` and ``--playback-duration``; :data:`KEYS` maps its terminal keys.

Everything here takes the current steady time as an argument, so it is tested under a
simulated clock (tests/test_bag_playback.py); ``ndsmc.replay_node`` is the adapter.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Iterator, Optional, Tuple

__all__ = ['Timeline', 'play', 'KEYS', 'RATE_STEP', 'apply_key', 'split_keys', 'check_rate',
           'seek_target', 'MAX_RATE']

#: A message due within this many steady seconds is due now.
DUE_S = 1e-9

#: Longest steady time without a ``wait`` (where the controls are served) while messages
#: are due back to back, s.
SERVE_S = 0.05

#: The fastest playback rate; a larger one is refused.
MAX_RATE = 1e6

#: Factor of one rate step from the keyboard (``ros2 bag play``: 10 %).
RATE_STEP = 1.1

#: Terminal keys of ``ros2 bag play``: the byte sequence a terminal sends -> control.
KEYS = {
    b' ': 'toggle_paused',
    b'\x1b[C': 'play_next',       # right arrow
    b'\x1b[A': 'faster',          # up arrow
    b'\x1b[B': 'slower',          # down arrow
}


def check_rate(rate) -> float:
    """Return ``rate`` as a float, or raise ``ValueError`` if it is not finite and > 0."""
    try:
        r = float(rate)
    except (TypeError, ValueError):
        raise ValueError(f'rate must be a number > 0, got {rate!r}') from None
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f'rate must be finite and > 0, got {rate!r}')
    if r > MAX_RATE:
        raise ValueError(f'rate must be at most {MAX_RATE:g}, got {rate!r}')
    return r


def seek_target(seconds, bag_start_ns: int, timeline: 'Timeline') -> int:
    """Return the bag time (ns) of a seek to ``seconds`` after the bag start.

    Raises
    ------
    ValueError
        Not a number, or outside the part of the bag the timeline plays.
    """
    lo = (timeline.start_ns - bag_start_ns) / 1e9
    hi = (timeline.end_ns - bag_start_ns) / 1e9
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f'expected seconds after the bag start, got {seconds!r}') from None
    if not (math.isfinite(s) and lo <= s <= hi):
        raise ValueError(f'{seconds!r} s is outside the played part of the bag, '
                         f'[{lo:g}, {hi:g}] s after its start')
    t = bag_start_ns + int(round(s * 1e9))
    return min(max(t, timeline.start_ns), timeline.end_ns)


class Timeline:
    """The playback position of a bag as a function of steady time, and its controls.

    Parameters
    ----------
    start_ns, end_ns
        The bag times (log time, ns) playback starts at and the last message's.
    now
        The steady time (s) playback starts at.
    rate
        Bag seconds per steady second (> 0).
    paused
        Start paused (``--start-paused``).
    duration_s
        Play at most this many bag seconds from ``start_ns`` (``--playback-duration``);
        None: to the end.

    Raises
    ------
    ValueError
        A rate that is not finite and > 0, a negative or non-finite duration, or an end
        before the start.
    """

    def __init__(self, start_ns: int, end_ns: int, now: float, *, rate: float = 1.0,
                 paused: bool = False, duration_s: Optional[float] = None):
        if end_ns < start_ns:
            raise ValueError(f'end {end_ns} ns is before start {start_ns} ns')
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f'playback duration must be finite and >= 0 s, got {duration_s!r}')
        self.start_ns = int(start_ns)
        self.end_ns = int(end_ns)
        self.rate = check_rate(rate)
        self.paused = bool(paused)
        self.until_ns = (None if duration_s is None
                         else self.start_ns + int(round(duration_s * 1e9)))
        self._anchor_wall = float(now)
        self._anchor_bag = self.start_ns
        self._steps = 0
        self._seek: Optional[int] = None

    # -------------------------------------------------------------- position

    def position(self, now: float) -> int:
        """Return the bag time (ns) playing at steady time ``now``."""
        if self.paused:
            return self._anchor_bag
        return self._anchor_bag + int((now - self._anchor_wall) * self.rate * 1e9)

    def _anchor(self, now: float) -> None:
        self._anchor_bag = self.position(now)
        self._anchor_wall = float(now)

    def wait_for(self, log_ns: int, now: float) -> Optional[float]:
        """Return the steady seconds until the message of ``log_ns`` is due (0: now).

        None while paused with no play-next pending: nothing is due until a control.
        """
        if self.paused:
            return 0.0 if self._steps else None
        left = (log_ns - self._anchor_bag) / 1e9 / self.rate - (now - self._anchor_wall)
        # Below the clock's resolution it is due: a float clock cannot wait 1e-18 s.
        return left if left > DUE_S else 0.0

    def played(self, log_ns: int, now: float) -> None:
        """Note that the message of ``log_ns`` was published at ``now``.

        A play-next moves the position to the message's log time (as ``ros2 bag play``),
        so that a resume continues from there.
        """
        if self.paused and self._steps:
            self._steps -= 1
            self._anchor_bag = int(log_ns)
            self._anchor_wall = float(now)

    def beyond(self, log_ns: int) -> bool:
        """Return True if ``log_ns`` is past the playback duration."""
        return self.until_ns is not None and log_ns > self.until_ns

    # -------------------------------------------------------------- controls

    def pause(self, now: float) -> bool:
        """Pause; return False if it was paused already."""
        if self.paused:
            return False
        self._anchor(now)
        self.paused = True
        return True

    def resume(self, now: float) -> bool:
        """Resume from the current position; return False if it was playing already."""
        if not self.paused:
            return False
        self._anchor_wall = float(now)
        self.paused = False
        self._steps = 0
        return True

    def toggle_paused(self, now: float) -> bool:
        """Pause if playing, resume if paused; return the new paused state."""
        if self.paused:
            self.resume(now)
        else:
            self.pause(now)
        return self.paused

    def play_next(self) -> bool:
        """Let one more message play while paused; False (nothing done) if playing."""
        if not self.paused:
            return False
        self._steps += 1
        return True

    def set_rate(self, rate, now: float) -> float:
        """Change the rate from the current position on; return the new rate."""
        r = check_rate(rate)
        self._anchor(now)
        self.rate = r
        return r

    def seek(self, bag_ns: int, now: float) -> int:
        """Jump to bag time ``bag_ns`` (ns); the next message is the first at or after it.

        Raises
        ------
        ValueError
            A time outside the bag, [start, end].
        """
        t = int(bag_ns)
        if not self.start_ns <= t <= self.end_ns:
            raise ValueError(f'seek to {t} ns is outside the bag '
                             f'[{self.start_ns}, {self.end_ns}] ns')
        self._anchor_bag = t
        self._anchor_wall = float(now)
        self._steps = 0
        self._seek = t
        return t

    def take_seek(self) -> Optional[int]:
        """Return a pending seek's bag time once (None if none is pending)."""
        t, self._seek = self._seek, None
        return t

    @property
    def seek_pending(self) -> bool:
        return self._seek is not None


def apply_key(timeline: Timeline, key: bytes, now: float) -> Optional[str]:
    """Apply the control of a terminal ``key`` (:data:`KEYS`); return its name or None."""
    name = KEYS.get(key)
    if name == 'toggle_paused':
        timeline.toggle_paused(now)
    elif name == 'play_next':
        timeline.play_next()
    elif name == 'faster':
        timeline.set_rate(timeline.rate * RATE_STEP, now)
    elif name == 'slower':
        timeline.set_rate(timeline.rate / RATE_STEP, now)
    return name


def split_keys(data: bytes) -> list:
    """Split the bytes of one terminal read into keys (an arrow is three bytes)."""
    keys, i = [], 0
    while i < len(data):
        n = 3 if data[i:i + 2] == b'\x1b[' and i + 2 < len(data) else 1
        keys.append(data[i:i + n])
        i += n
    return keys


Message = Tuple[int, object]


def play(messages: Callable[[int], Iterable[Message]], timeline: Timeline,
         clock: Callable[[], float], wait: Callable[[Optional[float]], None],
         publish: Callable[[object, int], None],
         stopped: Callable[[], bool] = lambda: False) -> int:
    """Play messages from the timeline's start to the end (or the playback duration).

    Parameters
    ----------
    messages
        ``messages(start_ns)`` -> the ``(log_ns, message)`` pairs at or after
        ``start_ns`` in log-time order (called again after every seek).
    timeline
        The position and its controls; ``wait`` may change it (a service, a key).
    clock
        The steady clock (s).
    wait
        ``wait(seconds)``: return after at most ``seconds`` (None: while paused, a short
        poll; 0: serve what is pending, every :data:`SERVE_S` while messages are due back
        to back), earlier when a control came; where the caller serves its controls.
    publish
        ``publish(message, log_ns)``.
    stopped
        True ends the playback at once.

    Returns
    -------
    int
        The number of messages published.
    """
    published = 0
    start = timeline.take_seek()
    start = timeline.start_ns if start is None else start
    served = clock()
    while True:
        restart = None
        source: Iterator[Message] = iter(messages(start))
        for log_ns, msg in source:
            if timeline.beyond(log_ns):
                break
            if clock() - served > SERVE_S:     # a burst or a high rate: no wait in it
                wait(0.0)
                served = clock()
            while not stopped():
                if timeline.seek_pending:
                    break
                left = timeline.wait_for(log_ns, clock())
                if left == 0.0:
                    break
                wait(left)
                served = clock()
            if stopped():
                return published
            if timeline.seek_pending:
                restart = timeline.take_seek()
                break
            publish(msg, log_ns)
            timeline.played(log_ns, clock())
            published += 1
        if restart is None:
            return published
        start = restart
