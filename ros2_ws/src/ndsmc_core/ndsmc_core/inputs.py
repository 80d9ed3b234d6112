"""The input pipeline of the loop nodes, ROS-free: every decision about an incoming message.

The nodes (package ``ndsmc``) are adapters: they turn a ROS message into
``(data, label, data_offset)`` and the current steady time, hand them to the classes
here, and act on the answer (step the core, reset it, drop and count, publish the safe
command). Each class is small, holds its own state and is tested directly
(tests/test_core_inputs.py), so the gates are written once for the three nodes.

Order of the checks for one message (docs/nodes.md, "Input gates"):

1. :class:`MessageCheck` -- layout label, size, data offset, every value finite
   (:func:`check_layout`), then the magnitude gate: ``|value| <= limit`` per field.
2. :class:`StampGate` -- the stamp must advance (``old``), and may not jump forward by
   more than ``max_stamp_gap`` plus the steady time elapsed since the last accepted
   message (``jump``: a stamp of 1e12). Rejected stamps never become the reference.
   A consistent rejected stream that lasts ``resync_after`` while nothing is accepted
   becomes the new reference (``resync``: the node resets its integrators).
3. The pairing of the node: :class:`StatePairing` (controller: state and estimate of
   the same stamp), :class:`CommandPairing` (observer: the state stamped t_k and the
   command applied since t_{k-1}); plant_sim's are in :mod:`ndsmc_core.plant_stepping`.
4. :class:`IntervalRule` -- an interval between two core steps longer than
   ``max_interval`` is a reset, never one long Euler step.

:class:`Watchdog` (controller: inputs older than a timeout -> the safe command) and
:class:`PublisherWatch` (a second publisher on an input topic) complete it.

Times named ``now`` are steady (monotonic) seconds supplied by the caller; stamps are
the message's ``t`` (element 0, seconds of the plant's clock).
"""

from __future__ import annotations

import bisect
from collections import OrderedDict
import math
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from . import topics

__all__ = [
    'REASONS', 'InputRejected', 'check_layout', 'MessageCheck', 'StampGate',
    'ACCEPT', 'FIRST', 'OLD', 'JUMP', 'RESYNC', 'SKIP', 'IntervalRule', 'StatePairing',
    'assumed_input', 'CommandPairing', 'Watchdog', 'PublisherWatch',
]

#: Why a message was dropped; the keys of every per-reason counter.
REASONS = ('label', 'size', 'offset', 'non_finite', 'magnitude', 'old', 'jump', 'skip')

#: Verdicts of :meth:`StampGate.offer`.
ACCEPT, FIRST, OLD, JUMP, RESYNC, SKIP = 'accept', 'first', 'old', 'jump', 'resync', 'skip'


class InputRejected(topics.LayoutError):
    """A message failed a check; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, text: str):
        super().__init__(text)
        self.reason = reason


# ------------------------------------------------------------------ layout and values

def check_layout(data: Sequence[float], label: Optional[str], data_offset: int,
                 layouts: Iterable[topics.Layout]) -> topics.Layout:
    """Return the layout among ``layouts`` that a message satisfies.

    Parameters
    ----------
    data : sequence of float
        The message values.
    label : str or None
        ``layout.dim[0].label`` of the message, None if it has no dimension (a
        hand-written publisher); then the size selects the layout.
    data_offset : int
        ``layout.data_offset``; only 0 is supported.
    layouts : iterable of topics.Layout
        What the subscriber accepts (the first one names the topic).

    Raises
    ------
    InputRejected
        Naming what is wrong and what was expected: label, size, data offset or a
        non-finite field.
    """
    layouts = tuple(layouts)
    topic = layouts[0].topic
    if data_offset != 0:
        raise InputRejected('offset', f'{topic}: data_offset {data_offset} is not supported')
    if label is not None:
        matching = [lay for lay in layouts if lay.label == label]
        if not matching:
            raise InputRejected('label', f'{topic}: label {label!r} is not '
                                f'{" or ".join(repr(lay.label) for lay in layouts)}')
    else:
        matching = [lay for lay in layouts if lay.size == len(data)]
        if not matching:
            raise InputRejected('size', f'{topic}: {len(data)} values and no label; expected '
                                f'{" or ".join(str(lay.size) for lay in layouts)}')
    layout = matching[0]
    try:
        layout.check(data)
    except topics.LayoutError as exc:
        reason = 'non_finite' if 'non-finite' in str(exc) else 'size'
        raise InputRejected(reason, str(exc)) from None
    return layout


class MessageCheck:
    """Layout, finiteness and magnitude gate of one input topic.

    Parameters
    ----------
    layouts : topics.Layout or sequence of them
        Accepted layouts (the first names the topic).
    limits : sequence of float, optional
        Bound of ``|value|`` per field after ``t``, in layout order (the first layout's);
        None: no magnitude gate. A message with a field beyond its bound is finite
        nonsense (e.g. ``[1.0, 1e300, -1e300]``) and is dropped as ``magnitude``.

    Attributes
    ----------
    counts : dict
        Reason -> messages dropped for it (keys :data:`REASONS`).
    accepted : int
    """

    def __init__(self, layouts, limits: Optional[Sequence[float]] = None):
        if isinstance(layouts, topics.Layout):
            layouts = (layouts,)
        self.layouts = tuple(layouts)
        self.topic = self.layouts[0].topic
        self.limits = None if limits is None else np.asarray(limits, dtype=float)
        self._limits = None if limits is None else [float(v) for v in self.limits]
        if self.limits is not None and self.limits.shape != (self.layouts[0].size - 1,):
            raise ValueError(f'{self.topic}: {self.layouts[0].size - 1} limits expected')
        self.counts: Dict[str, int] = {r: 0 for r in REASONS}
        self.accepted = 0

    @property
    def dropped(self) -> int:
        """Messages dropped by this check (every reason)."""
        return sum(self.counts.values())

    def check(self, data: Sequence[float], label: Optional[str] = None,
              data_offset: int = 0) -> np.ndarray:
        """Return the values as a float64 array, or raise (and count) InputRejected."""
        try:
            layout = check_layout(data, label, data_offset, self.layouts)
            arr = np.array(data, dtype=float)
            if self._limits is not None and layout is self.layouts[0]:
                over = [i for i, (v, lim) in enumerate(zip(data[1:], self._limits))
                        if abs(v) > lim]
                if over:
                    i = over[0]
                    field, value = layout.fields[i + 1], float(arr[i + 1])
                    raise InputRejected(
                        'magnitude', f'{self.topic}: {field} = {value!r} is beyond its '
                        f'limit {float(self.limits[i])!r} (finite but implausible)')
        except InputRejected as exc:
            self.counts[exc.reason] += 1
            raise
        self.accepted += 1
        return arr


# --------------------------------------------------------------------------- stamps

class StampGate:
    """Stamp order, forward-jump gate and re-synchronisation of one input stream.

    Parameters
    ----------
    max_gap : float
        A stamp may advance by at most ``max_gap`` plus the steady time elapsed since
        the last accepted message [s]; beyond that it is a ``jump`` (a driver's garbage
        stamp of 1e12). The elapsed-time allowance lets a stream that really paused (a
        stalled driver) continue; the controller and observer then reset by their
        :class:`IntervalRule`. A stream that answers another (the estimates, the
        states) may also reach the other's newest stamp plus ``max_gap``
        (:meth:`offer`'s ``ceiling``).
    resync_after : float
        Re-synchronise when, for this long [s] of steady time, nothing was accepted and
        every rejected stamp continued one consistent stream (each advancing by a
        plausible step from the one before). 0 disables re-synchronisation.
    max_skip : float
        Lost messages (a reader that was descheduled behind a writer that burst out a
        backlog) look like a forward jump. A jump of at most ``max_skip`` [s] is taken
        (verdict ``SKIP``) once ``min_chain`` consistent messages continue it and nothing
        else was accepted meanwhile; the messages dropped before are then counted as
        ``skip``, not ``jump``. A stray stream ahead of a live one never qualifies (the
        live one keeps being accepted). 0 disables it.
    min_chain : int
        A re-synchronising (or skipping) stream needs at least this many consistent
        messages, so a single wild message never becomes the reference.

    Notes
    -----
    Bound: once the old stream has stopped and a new consistent one runs (a driver
    restarted its clock at 0, a bag loops), its first message after ``resync_after``
    (and ``min_chain`` messages) is accepted with the verdict ``RESYNC``, so the change
    is followed within ``resync_after`` plus one period.
    """

    def __init__(self, max_gap: float, resync_after: float, max_skip: float = 0.0,
                 min_chain: int = 3):
        if not (max_gap > 0 and math.isfinite(max_gap)):
            raise ValueError('max_gap must be finite and > 0')
        if not (resync_after >= 0 and math.isfinite(resync_after)):
            raise ValueError('resync_after must be finite and >= 0')
        self.max_gap = float(max_gap)
        self.resync_after = float(resync_after)
        self.max_skip = float(max_skip)
        self.min_chain = int(min_chain)
        self.counts: Dict[str, int] = {OLD: 0, JUMP: 0, SKIP: 0}
        self.resyncs = 0
        self.skips = 0
        self.clear()

    def clear(self) -> None:
        """Forget the reference: the next stamp is accepted as the first one."""
        self.reference: Optional[float] = None
        self._ref_now: Optional[float] = None
        self._chain_last: Optional[float] = None
        self._chain_last_now = 0.0
        self._chain_since = 0.0
        self._chain_len = 0
        self._chain_first = 0.0
        self._chain_jumps = 0

    @property
    def reference_time(self) -> Optional[float]:
        """When the reference stamp was received (the ``now`` it was offered at)."""
        return self._ref_now

    def _plausible(self, prev: float, prev_now: float, t: float, now: float) -> bool:
        return prev < t <= prev + self.max_gap + max(0.0, now - prev_now)

    def offer(self, t: float, now: float, ceiling: Optional[float] = None) -> str:
        """Judge the stamp ``t`` arriving at steady time ``now``.

        ``ceiling``: the newest stamp of the stream this one answers (the controller's
        state reference for the estimates). A stamp not beyond it plus ``max_gap`` is
        plausible whatever the time elapsed: the reference may have been received late
        (an observer stopped for 2.5 s delivered its last estimate on waking and its
        next one 1.1 s later, 2.6 s of stamps on), and an estimate of a state the node
        has is no jump.

        Returns
        -------
        str
            ``FIRST`` (no reference yet), ``ACCEPT`` or ``SKIP`` (a confirmed skip over
            lost messages): use it, it is the reference now; ``RESYNC``: use it as the
            new reference after resetting the integrators;
            ``OLD`` (does not advance) or ``JUMP`` (implausible forward jump): drop it.
        """
        t, now = float(t), float(now)
        if not math.isfinite(t):
            self.counts[JUMP] += 1
            return JUMP
        if self.reference is None:
            self._take(t, now)
            return FIRST
        if (self._plausible(self.reference, self._ref_now, t, now)
                or (ceiling is not None and self.reference < t <= ceiling + self.max_gap)):
            self._take(t, now)
            return ACCEPT
        verdict = OLD if t <= self.reference else JUMP
        if (self._chain_last is not None
                and self._plausible(self._chain_last, self._chain_last_now, t, now)):
            self._chain_len += 1
        else:
            self._chain_len, self._chain_since = 1, now
            self._chain_first, self._chain_jumps = t, 0
        self._chain_last, self._chain_last_now = t, now
        if (verdict == JUMP and self.max_skip > 0 and self._chain_len >= self.min_chain
                and self._chain_first - self.reference <= self.max_skip
                and self._ref_now <= self._chain_since):
            self.counts[JUMP] -= self._chain_jumps
            self.counts[SKIP] += self._chain_jumps
            self.skips += 1
            self._take(t, now)
            return SKIP
        if verdict == JUMP:
            self._chain_jumps += 1
        if (self.resync_after > 0 and self._chain_len >= self.min_chain
                and now - self._chain_since >= self.resync_after
                and now - self._ref_now >= self.resync_after):
            self._take(t, now)
            self.resyncs += 1
            return RESYNC
        self.counts[verdict] += 1
        return verdict

    def _take(self, t: float, now: float) -> None:
        self.reference, self._ref_now = t, now
        self._chain_last, self._chain_len = None, 0


class IntervalRule:
    """The core never integrates over an interval longer than ``max_interval``.

    ``needs_reset(t_prev, t)`` is True when the interval since the last core step
    exceeds ``max_interval`` (a stalled driver, a long outage): the node then resets
    the integrators and starts again at t instead of one huge Euler step.
    ``joins_late(t_first)`` applies the same rule to the interval from t = 0 to a
    node's first step.
    """

    def __init__(self, max_interval: float):
        self.max_interval = float(max_interval)
        self.resets = 0
        self.joins = 0

    def needs_reset(self, t_prev: Optional[float], t: float) -> bool:
        """Tell whether ``t - t_prev > max_interval`` (counted); False for the first step."""
        if t_prev is None or not t - t_prev > self.max_interval + 1e-9:
            return False
        self.resets += 1
        return True

    def joins_late(self, t_first: float) -> bool:
        """Tell whether a node's first step at ``t_first`` joins a loop that ran without it.

        The stamps are the run's time (sigma of Eq. 10 takes t, and the paper's
        xhat(0) = xhat0 is the estimate of t = 0), so the interval before the first step
        counts from t = 0: a first stamp more than ``max_interval`` away from 0 (a
        respawned node, a driver started before the nodes, a re-synchronised clock that
        does not start at 0) means the node did not see the start, and it starts at
        the measurement like after any other long gap. Counted in ``joins``.
        """
        if not abs(float(t_first)) > self.max_interval + 1e-9:
            return False
        self.joins += 1
        return True


# ------------------------------------------------------------------------- matchers

class StatePairing:
    """The controller's pairing of the state and the estimate with the same stamp.

    ``add_state`` / ``add_estimate`` return ``(t, x, estimate_data)`` once both of a
    stamp are in; older unpaired entries are discarded then and counted in
    ``unmatched``, as are entries not newer than the last stamp used. At most
    ``max_pending`` entries per side are kept (the oldest go first), so a one-sided
    stream can not fill memory.
    """

    def __init__(self, max_pending: int = 100):
        self.max_pending = int(max_pending)
        self.unmatched = 0
        self.last_older = 0
        self.clear()

    def clear(self) -> None:
        """Forget pending entries and the last stamp used (after a re-synchronisation)."""
        self.states: Dict[float, np.ndarray] = {}
        self.estimates: Dict[float, np.ndarray] = {}
        self.last_t: Optional[float] = None
        self.spare: Optional[Tuple[float, np.ndarray]] = None

    def remember_estimate(self, t: float, data) -> None:
        """Keep the newest estimate while the law in force does not pair (dsmc_ltro).

        A switch to a law that needs the estimate is queued when the state stamped t
        arrives, which can be after the estimate stamped t: :meth:`add_state` then
        pairs the state with this spare instead of waiting for an estimate that has
        already come (in lockstep, that wait never ends). Not counted as unmatched.
        """
        self.spare = (float(t), np.array(data, dtype=float))

    def is_stale(self, t: float) -> bool:
        """Tell whether ``t`` is not newer than the last stamp used (counted)."""
        if self.last_t is not None and t <= self.last_t:
            self.unmatched += 1
            return True
        return False

    def add_state(self, t: float, x) -> Optional[Tuple[float, np.ndarray, np.ndarray]]:
        """Store the state stamped t; the pair if its estimate is in."""
        if self.is_stale(t):
            return None
        self.states[t] = np.array(x, dtype=float)
        if self.spare is not None:
            if self.spare[0] == t and t not in self.estimates:
                self.estimates[t] = self.spare[1]
            self.spare = None
        return self._match(t)

    def add_estimate(self, t: float, data) -> Optional[Tuple[float, np.ndarray, np.ndarray]]:
        """Store the estimate message stamped t; the pair if its state is in."""
        if self.is_stale(t):
            return None
        self.estimates[t] = np.array(data, dtype=float)
        return self._match(t)

    def consume(self, t: float) -> int:
        """Mark t used: drop every pending entry not newer. Returns how many went."""
        self.last_t = t if self.last_t is None else max(self.last_t, t)
        gone = 0
        for d in (self.states, self.estimates):
            for s in [s for s in d if s <= t]:
                del d[s]
                gone += 1
        self.unmatched += gone
        return gone

    def _match(self, t):
        if t in self.states and t in self.estimates:
            x = self.states.pop(t)
            est = self.estimates.pop(t)
            older = [s for s in self.states if s < t] + [s for s in self.estimates if s < t]
            for s in older:
                self.states.pop(s, None)
                self.estimates.pop(s, None)
            self.unmatched += len(older)
            self.last_older = len(older)
            return t, x, est
        for d in (self.states, self.estimates):
            while len(d) > self.max_pending:
                d.pop(min(d))
        return None


def assumed_input(sent: Sequence[Tuple[float, float]], tau: float, t0: float,
                  t1: float) -> Tuple[float, float]:
    """Return the input in force at t1 and its mean over [t0, t1], t0 < t1.

    Command j is taken to hold from t_j + tau on (a driver that does not say when it
    applied it: :class:`CommandPairing`'s ``no_echo_latency``); ``sent``: (t_j, v_j) in
    stamp order, the input 0 before the first one holds.
    """
    v, s, acc = 0.0, t0, 0.0
    for tj, vj in sent:
        a = tj + tau
        if a <= t0:
            v = vj
            continue
        if a >= t1:
            break
        acc += v * (a - s)
        s, v = a, vj
    acc += v * (t1 - s)
    return v, acc / (t1 - t0)


class CommandPairing:
    """The observer's pairing of the state stamped t_k with the command since t_{k-1}.

    Parameters
    ----------
    sync : {'lockstep', 'real_time'}
        lockstep: always wait for the command stamped t_{k-1}; real_time: or, when the
        next state is already waiting, step with the latest command (a late command).
    max_pending : int
        Bound of the pending states and of the stored commands. Over it, the command
        with the farthest-future stamp goes first (a junk stamp such as 1e12 is never
        used and must not push out the real ones), then the oldest.

    Commands may arrive before their state (another writer; a backlog of a replayed
    bag), so a command from the future is kept, not dropped: it is used once its state
    is in, and a stamp no state ever has is never used.

    The plant's word beats the stamp rule: ``add_applied(t, stamp)`` (plant_sim's
    /plant/timing) says which command the plant actually held from t (the one stamped
    ``stamp``; a negative stamp: none, v = 0). In real time the plant holds an older
    command when the one stamped t was late at its tick, and the observer must
    integrate with what the plant did, not with what the controller asked for: a
    2-step delay of the command lost every run offline when the observer took the
    computed command and none when it took the applied one (docs/nodes.md). Commands
    of the last ``keep_s`` seconds are kept for this. Without that word (a hardware
    driver, or it comes after the state) the stamp rule above applies. A driver that
    applies each command on its arrival also says when within the interval the named
    command began to hold (``applied_from``, s after t); before that the input of the
    previous interval held, and :attr:`v_mean` is the mean of that piecewise input over
    the interval (``NeuralObserver.step``'s ``v_mean``; None when it held throughout).

    A driver that does not echo (no word used for the last ``keep_s`` seconds of
    stamps) leaves the observer to assume when each command held: in real time, with
    ``no_echo_latency`` > 0, the command stamped s is taken to hold from
    s + ``no_echo_latency`` on (:func:`assumed_input`): the input in force at t is
    ``v_prev`` and the mean over the interval :attr:`v_mean`. Lockstep has no latency:
    the lockstep plant holds each command over the step after its stamp, so the stamp
    rule is exact there. While the plant echoes (plant_sim, a driver that echoes) an
    interval whose word is missing falls back to the stamp rule, as before; a stray
    word can hold that off for ``keep_s`` at most.

    Use: ``add_state``/``add_command``/``add_applied``, then ``pop_ready()`` until
    None; after a successful core step ``commit(t, v_prev)``.
    """

    keep_s = 1.0

    def __init__(self, sync: str = 'lockstep', max_pending: int = 10000,
                 no_echo_latency: float = 0.0):
        if sync not in ('lockstep', 'real_time'):
            raise ValueError(f'sync {sync!r}: expected lockstep or real_time')
        if not (math.isfinite(no_echo_latency) and 0.0 <= no_echo_latency < self.keep_s):
            raise ValueError(f'no_echo_latency {no_echo_latency!r}: expected a finite '
                             f'number of seconds in [0, {self.keep_s!r})')
        self.sync = sync
        self.max_pending = int(max_pending)
        self.no_echo_latency = float(no_echo_latency) if sync == 'real_time' else 0.0
        self.late_commands = 0
        self.out_of_order = 0
        self.overflow = 0
        self.commands_evicted = 0
        self.clear()

    def clear(self) -> None:
        """Forget pending states, commands and the previous stamp (a reset)."""
        self.pending: List[Tuple[float, np.ndarray]] = []
        self.commands: 'OrderedDict[float, float]' = OrderedDict()
        # the stamps of ``commands`` in ascending order: a step looks at the few newest
        # and drops the few oldest, in O(log n), of the keep_s s of commands it keeps
        # (1000 at 1 kHz)
        self._keys: List[float] = []
        self.applied: 'OrderedDict[float, float]' = OrderedDict()
        self.prev_t: Optional[float] = None
        self.last_v: Optional[float] = None
        self._newest: Optional[float] = None
        self.last_late = False
        self.v_mean: Optional[float] = None
        self._onset: 'OrderedDict[float, float]' = OrderedDict()
        self._word_used: Optional[float] = None   # the interval of the last word used

    def add_state(self, t: float, x) -> bool:
        """Queue the state stamped t; False (counted) if it is not newer / a duplicate."""
        if (self.prev_t is not None and t <= self.prev_t) or any(
                t == p for p, _x in self.pending):
            self.out_of_order += 1
            return False
        self.pending.append((t, np.array(x, dtype=float)))
        self.pending.sort(key=lambda p: p[0])
        self._newest = t if self._newest is None else max(self._newest, t)
        if len(self.pending) > self.max_pending:
            self.pending.pop(0)
            self.overflow += 1
        return True

    def add_command(self, t: float, v: float) -> bool:
        """Store the command stamped t; False if older than the last step by ``keep_s``."""
        if self.prev_t is not None and t < self.prev_t - self.keep_s:
            return False   # the input of an interval long integrated
        if t not in self.commands:
            bisect.insort(self._keys, t)
        self.commands[t] = float(v)
        while len(self.commands) > self.max_pending:
            far = self._keys[-1]
            if self._newest is not None and far > self._newest:
                del self.commands[far]
                self._keys.pop()
            else:
                first = self.commands.popitem(last=False)[0]
                del self._keys[bisect.bisect_left(self._keys, first)]
            self.commands_evicted += 1
        return True

    def add_applied(self, t: float, stamp: float, applied_from: float = 0.0) -> bool:
        """Record that the plant held the command stamped ``stamp`` from t (< 0: none).

        ``applied_from``: from t + applied_from on (a driver that applies on arrival);
        before it the input of the previous interval. False (ignored) for an interval
        already integrated.
        """
        if self.prev_t is not None and t < self.prev_t:
            return False
        self.applied[float(t)] = float(stamp)
        if applied_from > 0.0:
            self._onset[float(t)] = float(applied_from)
        else:
            self._onset.pop(float(t), None)
        while len(self.applied) > self.max_pending:
            self._onset.pop(self.applied.popitem(last=False)[0], None)
        return True

    def _input_for(self, prev_t: float, newer_state_waiting: bool) -> Optional[float]:
        held = self.applied.get(prev_t)
        if held is not None:
            self._word_used = prev_t
            if held < 0.0:
                return 0.0              # the plant held no command: v = 0
            v = self.commands.get(held)
            if v is not None:
                return v
        v = self.commands.get(prev_t)
        if v is not None:
            return v
        if self.sync == 'real_time' and newer_state_waiting:
            older = bisect.bisect_right(self._keys, prev_t)   # the stamps <= prev_t
            self.late_commands += 1
            self.last_late = True
            if older:
                return self.commands[self._keys[older - 1]]
            return 0.0 if self.last_v is None else self.last_v
        return None

    def pop_ready(self) -> Optional[Tuple[float, np.ndarray, Optional[float]]]:
        """Take the next ``(t, x, v_prev)`` to step (v_prev None at the first step), or None."""
        self.last_late = False
        self.v_mean = None
        if not self.pending:
            return None
        t, x = self.pending[0]
        if self.prev_t is None:
            v_prev = None
        else:
            v_prev = self._input_for(self.prev_t, len(self.pending) > 1)
            if v_prev is None:
                return None
            if self.no_echo_latency > 0.0 and not self.echoing:
                v_prev, self.v_mean = assumed_input(
                    self._held_between(self.prev_t, t), self.no_echo_latency,
                    self.prev_t, t)
                self.pending.pop(0)
                return t, x, v_prev
            onset = self._onset.get(self.prev_t)
            if onset is not None and self.last_v is not None:
                h = t - self.prev_t
                a = min(onset, h)        # finite nonsense (1e300) is the whole interval
                self.v_mean = (a * self.last_v + (h - a) * v_prev) / h
        self.pending.pop(0)
        return t, x, v_prev

    def _held_between(self, t0: float, t1: float) -> List[Tuple[float, float]]:
        """Return the commands (s, v) that :func:`assumed_input` needs for [t0, t1].

        In stamp order: those held from before t1 (s + tau < t1), from the last one
        held by t0 on (an earlier one is overridden by it before t0).
        """
        tau, keys = self.no_echo_latency, self._keys
        end = bisect.bisect_left(keys, True, key=lambda s: s + tau >= t1)
        start = max(bisect.bisect_left(keys, True, key=lambda s: s + tau > t0) - 1, 0)
        return [(s, self.commands[s]) for s in keys[start:end]]

    @property
    def echoing(self) -> bool:
        """Return True while the plant's words are used (one in the last ``keep_s`` s)."""
        return (self._word_used is not None and self.prev_t is not None
                and self.prev_t - self._word_used <= self.keep_s)

    def commit(self, t: float, v_prev: Optional[float]) -> None:
        """Record a successful step at t with v_prev; drop the commands before t."""
        self.prev_t = t
        if v_prev is not None:
            self.last_v = v_prev
        gone = bisect.bisect_left(self._keys, t - self.keep_s)   # the stamps < t - keep_s
        for s in self._keys[:gone]:
            del self.commands[s]
        del self._keys[:gone]
        for s in [s for s in self.applied if s < t]:
            del self.applied[s]
            self._onset.pop(s, None)


# ------------------------------------------------------------------------ watchdog

#: How long a late estimate holds the watchdog's safe command [periods] (Watchdog.late).
WATCHDOG_HOLD_PERIODS = 5


class Watchdog:
    """The controller's input watchdog.

    ``kick(now)`` after every core step; ``poll(now)`` on a steady timer returns True
    while the last step is older than ``timeout`` (the node publishes the safe command
    and leaves the controller states frozen). The first True of an outage counts a
    trip. The node reads ``tripped`` before its next step and re-initialises the
    controller bumplessly if set. Disarmed (never trips) until the first kick and for
    ``timeout`` 0.

    The return of an outage: the safe command answers the newest state, and its stamp
    is then used. When the estimate of that stamp comes after it (the observer is back),
    the timer would answer every next state too before its estimate came, at the same
    phase every period for as long as the two 100 Hz clocks stay locked (seen for 2 s).
    So the node tells ``late(t, now)`` of an input for a stamp the safe command already
    answered (``answered(t)``, at most ``timeout`` older than it): ``poll`` then says
    False for ``hold`` seconds, each such input holding again, and the next state
    meets its estimate. Counted in ``holds``. The plant keeps the last command, the
    safe one, meanwhile.
    """

    def __init__(self, timeout: float, hold: float = 0.0):
        self.timeout = float(timeout)
        self.hold = float(hold)
        self.trips = 0
        self.holds = 0
        self.tripped = False
        self._last: Optional[float] = None
        self._answered: Optional[float] = None
        self._hold_until: Optional[float] = None

    def kick(self, now: float) -> None:
        """Record a core step at steady time ``now``; ends a trip."""
        self._last = now
        self.tripped = False
        self._answered = self._hold_until = None

    def poll(self, now: float) -> bool:
        """Tell whether the inputs are stale (then publish the safe command)."""
        if self.timeout <= 0 or self._last is None:
            return False
        if now - self._last > self.timeout:
            if not self.tripped:
                self.trips += 1
                self.tripped = True
            return self._hold_until is None or now >= self._hold_until
        return False

    def answered(self, t: float) -> None:
        """Record that the safe command was published for the state stamped ``t``."""
        self._answered = t if self._answered is None else max(self._answered, t)

    def late(self, t: float, now: float) -> bool:
        """Judge an input stamped ``t`` that came after the safe command for its stamp.

        Returns True (and holds the safe command) when that tells the input is back:
        tripped, and ``t`` not older than ``timeout`` before the last stamp answered.
        """
        if (not self.tripped or self.hold <= 0 or self._answered is None
                or not self._answered - self.timeout <= t <= self._answered):
            return False
        self._hold_until = now + self.hold
        self.holds += 1
        return True


class PublisherWatch:
    """A second publisher on an input topic (two drivers, a stray replay).

    ``update(node_names)`` with the publishers' node names (from the graph) returns a
    warning text when more than one publisher is seen and the set changed since the
    last warning, else None. ``events`` counts those warnings, ``current`` holds the
    last list.
    """

    def __init__(self, topic: str):
        self.topic = topic
        self.events = 0
        self.current: Tuple[str, ...] = ()
        self._warned: Optional[Tuple[str, ...]] = None

    def update(self, node_names: Iterable[str]) -> Optional[str]:
        """Judge the current publishers of the topic."""
        names = tuple(sorted(node_names))
        self.current = names
        if len(names) <= 1:
            self._warned = None
            return None
        if names == self._warned:
            return None
        self._warned = names
        self.events += 1
        if len(set(names)) == 1:
            # What a respawn leaves: DDS keeps a SIGKILLed process's publisher until its
            # liveliness lease runs out.
            why = ('one node name twice: a restarted node whose killed instance DDS has '
                   'not yet dropped (it goes when its lease expires), or two drivers of '
                   'one name?')
        else:
            why = 'two drivers or a stray replay?'
        return (f'{len(names)} publishers on {self.topic}: {", ".join(names)}; '
                f'expected one ({why})')
