"""ROS-free runners of the loop nodes: every decision of the neural observer and the controller.

A runner owns its core object (``observer.NeuralObserver``,
``controllers.SwitchingController``) and the input pipeline of :mod:`ndsmc_core.inputs`
(message check, stamp gate, pairing, interval rule, watchdog), and combines them the way
the node does: one method per input (a message with its receive time, a timer tick, a
lifecycle transition) returning the actions to carry out, in order:

- :class:`Publish` (a topic layout and its values),
- :class:`Warn` (a warning that repeats: the adapter throttles it by ``key``),
- :class:`Log` (a log line, not throttled),
- :class:`Changed` (the core's change log grew: publish the new events).

The ROS nodes (``ndsmc.observer_node``, ``ndsmc.controller_node``) are adapters: they
unpack a message, call the runner and carry out what it returns. The offline loops
(``ndsmc_core.faults``, the tests) call the same methods with simulated times, so what
they measure is what the nodes do.

Times: ``received`` is when the message arrived and ``now`` when it is handled, both
steady seconds on one clock (a node converts DDS's receive stamp to it); they differ
when a descheduled node works off its queue. The stamp gates judge ``received``, the
watchdog ``now``.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import inputs, loop, observer, topics
from .controllers import SwitchingController
from .observer import NeuralObserver
from .params import ParameterError

__all__ = ['Publish', 'Warn', 'Log', 'Changed', 'Stream', 'ObserverRunner',
           'ControllerRunner']


@dataclass(frozen=True)
class Publish:
    """Publish ``data`` on ``layout.topic`` labelled with ``layout``."""

    layout: topics.Layout
    data: list


@dataclass(frozen=True)
class Warn:
    """A warning; repeated ones share ``key`` (the adapter throttles per key)."""

    key: str
    text: str


@dataclass(frozen=True)
class Log:
    """A log line at ``level`` (``info``, ``warning``, ``error``), never throttled."""

    level: str
    text: str


@dataclass(frozen=True)
class Changed:
    """The core applied a change: its change log has new events to publish."""


class Stream:
    """One input topic: message check, magnitude gate and stamp gate, with the warnings.

    Parameters
    ----------
    name : str
        Short name for messages and diagnostics keys (``state``, ``estimate``, ...).
    layouts : topics.Layout or sequence of them
    limits : sequence of float, optional
        Magnitude limit per field after t.
    max_gap, resync_after, max_skip : float, optional
        The stamp gate (``inputs.StampGate``); max_gap None: no stamp gate.
    """

    def __init__(self, name: str, layouts, limits: Optional[Sequence[float]] = None,
                 max_gap: Optional[float] = None, resync_after: float = 0.0,
                 max_skip: float = 0.0):
        self.name = name
        self.check = inputs.MessageCheck(layouts, limits)
        self.topic = self.check.topic
        self.stamps = (None if max_gap is None
                       else inputs.StampGate(max_gap, resync_after, max_skip))

    def accept(self, out: List, data, label: Optional[str], offset: int, received: float,
               ceiling: Optional[float] = None) -> Tuple[Optional[np.ndarray], str]:
        """Check one message; return ``(values, verdict)`` and append its warnings to ``out``.

        values is None if dropped; verdict is the stamp gate's (``inputs.FIRST``,
        ``ACCEPT``, ``SKIP``, ``RESYNC``) or ``'drop'``. ``ceiling``: the newest stamp of
        the stream this one answers (``StampGate.offer``).
        """
        try:
            arr = self.check.check(data, label, offset)
        except inputs.InputRejected as exc:
            out.append(Warn(f'drop {self.topic} {exc.reason}',
                            f'dropped a message on {self.topic}: {exc} '
                            f'[{self.dropped} dropped so far]'))
            return None, 'drop'
        if self.stamps is None:
            return arr, inputs.ACCEPT
        ref, ref_at = self.stamps.reference, self.stamps.reference_time
        verdict = self.stamps.offer(float(arr[0]), received, ceiling)
        if verdict in (inputs.OLD, inputs.JUMP):
            why = ('does not advance' if verdict == inputs.OLD
                   else f'jumps forward by more than max_stamp_gap {self.stamps.max_gap} s '
                        'plus the time elapsed')
            out.append(Warn(f'stamp {self.topic} {verdict}',
                            f'dropped a message on {self.topic}: stamp {float(arr[0])!r} '
                            f'{why} (reference {ref!r}, received '
                            f'{received - ref_at:.3f} s before) '
                            f'[{self.stamps.counts[verdict]} so far]'))
            return None, 'drop'
        if verdict == inputs.RESYNC:
            out.append(Log('warning', (
                f're-synchronised to {self.topic}: stamps rejected for more than '
                f'{self.stamps.resync_after} s formed one consistent stream; new reference '
                f'{float(arr[0])!r} (was {ref!r}); integrators reset '
                f'[{self.stamps.resyncs} re-synchronisations so far]')))
        return arr, verdict

    @property
    def dropped(self) -> int:
        """Every message dropped on this topic (layout, magnitude and stamp)."""
        extra = 0 if self.stamps is None else sum(self.stamps.counts.values())
        return self.check.dropped + extra

    @property
    def resyncs(self) -> int:
        return 0 if self.stamps is None else self.stamps.resyncs

    def counters(self) -> Dict[str, int]:
        """``<name>_<reason>`` -> count, for /diagnostics (every reason, zeros too)."""
        out = {f'{self.name}_{r}': n for r, n in self.check.counts.items()}
        if self.stamps is not None:
            for r, n in self.stamps.counts.items():
                out[f'{self.name}_{r}'] = n
        return out


def _timed(on_busy: Optional[Callable[[float], None]]):
    return time.monotonic if on_busy is not None else (lambda: 0.0)


class _Runner:
    """What both runners share: telling the adapter that the change log grew."""

    _events_told = 0

    def _tell_changes(self, out: List, events: list) -> None:
        if len(events) != self._events_told:
            self._events_told = len(events)
            out.append(Changed())


class ObserverRunner(_Runner):
    """The neural observer node's decisions (``ndsmc.observer_node``; docs/nodes.md).

    Parameters
    ----------
    observer_params, common
        The parameter dataclasses (``params.observer_params``, ``params.common_params``).
    settings
        ``params.node_settings('neural_observer', ...)``.
    sync : {'lockstep', 'real_time'}
        Resolved (not ``auto``).
    schedule_ : schedule.Schedule
    on_busy : callable, optional
        Called with the seconds each core step took (the node's execution statistics).
    max_pending : int
        Bound of ``inputs.CommandPairing``.
    """

    node = 'neural_observer'

    def __init__(self, observer_params, common, settings, sync: str, schedule_,
                 on_busy: Optional[Callable[[float], None]] = None,
                 max_pending: int = 10000):
        st = self.settings = settings
        self.observer = NeuralObserver(observer_params, common)
        self.cursor = schedule_.cursor(self.node)
        self.state_in = Stream('state', topics.STATE, st.state_limit, st.max_stamp_gap,
                               st.resync_after_s, st.max_stamp_skip)
        self.command_in = Stream('command', topics.COMMAND, [st.command_limit])
        self.timing_in = Stream('timing', (topics.PLANT_TIMING, topics.PLANT_TIMING_ONSET))
        self.pairing = inputs.CommandPairing(sync, max_pending, st.no_echo_latency_s)
        self.interval = inputs.IntervalRule(st.max_interval_s)
        self.max_pending = int(max_pending)
        self.estimate_limit = np.asarray(st.estimate_limit, dtype=float)
        self.on_busy = on_busy
        self._clock = _timed(on_busy)
        self.active = False
        self._failed = False          # the last step attempt raised (diverging)
        self._first = True            # no step attempted yet (joins_late applies)
        self._restart = False         # re-activated: restart at the first state
        self.steps = 0
        self.errors = 0
        self.reinits = 0
        self.divergence_resets = 0
        self._overflow_seen = 0

    @property
    def t(self) -> Optional[float]:
        """Stamp of the last step (None before the first)."""
        return self.pairing.prev_t

    # -------------------------------------------------------------- lifecycle
    def activate(self) -> List:
        """Start stepping; after a deactivation restart cleanly at the first state.

        The pending states and commands and the stamp reference belong to the time
        before; the learnt weights are kept (as after a long gap, ``max_interval_s``).
        """
        self.active = True
        if self.steps or self.pairing.pending:
            self.pairing.clear()
            if self.state_in.stamps is not None:
                self.state_in.stamps.clear()
            self._restart = True
        return []

    def deactivate(self) -> List:
        """Stop: inputs are ignored, nothing is published."""
        self.active = False
        return []

    # ------------------------------------------------------------------ inputs
    def on_state(self, data, label: Optional[str] = None, offset: int = 0,
                 received: float = 0.0, now: Optional[float] = None) -> List:
        """Handle a /plant/state message [t, x1, x2]."""
        out: List = []
        if not self.active:
            return out
        arr, verdict = self.state_in.accept(out, data, label, offset, received)
        if arr is None:
            return out
        if self._restart:
            self._restart = False
            self.observer.reinitialize(arr[1:3], keep_weights=not self._failed)
            self.reinits += 1
            out.append(Warn('activate', f'observer restarted at t={float(arr[0])!r} '
                            'after a re-activation'))
        elif verdict == inputs.RESYNC:
            # A new clock: what was pending belongs to the old one.
            self.pairing.clear()
            self.observer.reinitialize(arr[1:3])
            self.reinits += 1
        t = float(arr[0])
        if not self.pairing.add_state(t, arr[1:3]):
            out.append(Warn('order', f'dropped state stamped {t!r}: not newer than '
                            f'{self.pairing.prev_t!r} [{self.pairing.out_of_order} so far]'))
            return out
        if self.pairing.overflow != self._overflow_seen:
            self._overflow_seen = self.pairing.overflow
            out.append(Warn('pending', f'more than {self.max_pending} states waiting for '
                            'commands; dropping the oldest (is the controller running?)'))
        self._process(out)
        return out

    def on_command(self, data, label: Optional[str] = None, offset: int = 0,
                   received: float = 0.0, now: Optional[float] = None) -> List:
        """Handle a /controller/command message [t, v]."""
        out: List = []
        if not self.active:
            return out
        arr, _verdict = self.command_in.accept(out, data, label, offset, received)
        if arr is not None and self.pairing.add_command(float(arr[0]), float(arr[1])):
            self._process(out)
        return out

    def on_timing(self, data, label: Optional[str] = None, offset: int = 0,
                  received: float = 0.0, now: Optional[float] = None) -> List:
        """Handle /plant/timing: which command the plant held over a step (and from when)."""
        out: List = []
        if not self.active:
            return out
        arr, _verdict = self.timing_in.accept(out, data, label, offset, received)
        if arr is None:
            return out
        onset = float(arr[4]) if len(arr) > 4 else 0.0
        if self.pairing.add_applied(float(arr[0]), float(arr[3]), onset):
            self._process(out)
        return out

    # ------------------------------------------------------------------ stepping
    def _process(self, out: List) -> None:
        p = self.pairing
        while True:
            ready = p.pop_ready()
            if ready is None:
                return
            t, x, v_prev = ready
            v_mean = p.v_mean
            if p.last_late:
                out.append(Warn('late', f'command for t={p.prev_t!r} missing when the next '
                                f'state arrived; using the latest [{p.late_commands} so far]'))
            if self._first and self.interval.joins_late(t):
                # The loop ran without this observer (a respawn, a driver started
                # earlier): xhat0 is the estimate of t = 0, not of now.
                self.observer.reinitialize(x)
                out.append(Log('warning', (
                    f'joined a running loop at t={t!r} (> max_interval_s '
                    f'{self.interval.max_interval} after t = 0): the estimate starts at '
                    'the measured state, W = 0')))
            self._first = False
            if self.interval.needs_reset(p.prev_t, t):
                # A stalled stream: start again at the measurement, keep the learnt W
                # (unless the steps were failing: then W is what diverged).
                self.observer.reinitialize(x, keep_weights=not self._failed)
                self.reinits += 1
                out.append(Warn('gap', f'observer restarted at t={t!r}: '
                                f'{t - p.prev_t:.3f} s since the last step > max_interval_s '
                                f'{self.interval.max_interval}'))
                v_prev = v_mean = None
            due = self.cursor.due(t)
            if due:
                try:
                    loop.apply_due(due, {self.node: self.observer})
                except ParameterError as exc:
                    out.append(Log('error', f'schedule: {exc}'))
            began = self._clock()
            try:
                est = self.observer.step(t, x, v_prev, v_mean)
            except ValueError as exc:   # NonFiniteError: do not publish
                self.errors += 1
                self._failed = True
                out.append(Warn('step', f'observer step at t={t!r} failed, nothing '
                                f'published: {exc}'))
                continue
            self._failed = False
            if self.on_busy is not None:
                self.on_busy(self._clock() - began)
            p.commit(t, v_prev)
            data = est.to_message(t)
            over = np.abs(data[1:]) > self.estimate_limit
            if over.any():
                # Diverged (finite nonsense the controller would drop anyway): restart
                # cleanly at the measurement rather than publish it and stay there.
                i = int(np.flatnonzero(over)[0])
                self.observer.reinitialize(x)
                self.divergence_resets += 1
                out.append(Warn('diverged', (
                    f'observer estimate at t={t!r}: {topics.ESTIMATE.fields[i + 1]} = '
                    f'{data[i + 1]!r} beyond estimate_limit '
                    f'{float(self.estimate_limit[i])!r}, not published; observer restarted '
                    f'[{self.divergence_resets} so far]')))
                continue
            out.append(Publish(topics.ESTIMATE, data))
            out.append(Publish(topics.WEIGHTS, est.weights_message(t)))
            self.steps += 1
            self._tell_changes(out, self.observer.events)

    # ------------------------------------------------------------- diagnostics
    def counters(self) -> Dict[str, object]:
        """Return the node's counters for /diagnostics."""
        p = self.pairing
        s: Dict[str, object] = {
            'steps': self.steps, 'states_dropped': self.state_in.dropped,
            'commands_dropped': self.command_in.dropped, 'late_commands': p.late_commands,
            'out_of_order': p.out_of_order, 'step_errors': self.errors,
            'pending': len(p.pending)}
        s.update(self.state_in.counters())
        s.update(self.command_in.counters())
        s.update(self.timing_in.counters())
        s['commands_evicted'] = p.commands_evicted
        s.update(resyncs=self.state_in.resyncs, gap_resets=self.interval.resets,
                 late_joins=self.interval.joins, reinitialisations=self.reinits,
                 divergence_resets=self.divergence_resets)
        return s

    def health(self, second_publisher: bool = False) -> Tuple[str, str]:
        """``(level, text)`` for /diagnostics: level ``ok`` or ``warn``."""
        if second_publisher:
            return 'warn', 'second publisher on an input topic'
        if (self.state_in.dropped or self.command_in.dropped or self.errors
                or self.divergence_resets):
            return 'warn', 'invalid input dropped'
        return 'ok', 'ok'


class ControllerRunner(_Runner):
    """The controller node's decisions (``ndsmc.controller_node``; docs/nodes.md).

    Parameters
    ----------
    controller_params, common
        The parameter dataclasses.
    settings
        ``params.node_settings('controller', ...)``.
    schedule_ : schedule.Schedule
    watchdog : bool
        Arm the input watchdog (real time); off under sim time, where lockstep waits by
        design and the plant's lockstep timeout guards it.
    on_busy : callable, optional
        Called with the seconds each step took.
    max_pending : int
        Bound of ``inputs.StatePairing``.
    """

    node = 'controller'

    def __init__(self, controller_params, common, settings, schedule_,
                 watchdog: bool = True, on_busy: Optional[Callable[[float], None]] = None,
                 max_pending: int = 100):
        st = self.settings = settings
        self.controller = SwitchingController(controller_params, common)
        self.cursor = schedule_.cursor(self.node)
        self.state_in = Stream('state', topics.STATE, st.state_limit, st.max_stamp_gap,
                               st.resync_after_s, st.max_stamp_skip)
        self.estimate_in = Stream('estimate', topics.ESTIMATE, st.estimate_limit,
                                  st.max_stamp_gap, st.resync_after_s, st.max_stamp_skip)
        self.pairing = inputs.StatePairing(max_pending)
        self.interval = inputs.IntervalRule(st.max_interval_s)
        self.watchdog = inputs.Watchdog(
            st.input_timeout_s if watchdog else 0.0,
            hold=inputs.WATCHDOG_HOLD_PERIODS * float(common.dt))
        self.safe_command = float(st.safe_command)
        self.on_busy = on_busy
        self._clock = _timed(on_busy)
        self.active = False
        self.t: Optional[float] = None     # stamp of the last core step
        self.last_v: Optional[float] = None  # last command published (bumpless re-init)
        self._reinit = False               # a re-synchronisation asks for a clean restart
        self.steps = 0
        self.errors = 0
        self.reinits = 0
        self.safe_commands = 0

    @property
    def mode(self) -> str:
        """Return the law in force."""
        return self.controller.mode

    @property
    def uses_observer(self) -> bool:
        """Return True while the next step needs the neural observer's estimate."""
        return self.controller.needs_estimate()

    # -------------------------------------------------------------- lifecycle
    def activate(self) -> List:
        """Start; after a deactivation restart bumplessly from the last command (the safe one)."""
        self.active = True
        if self.steps:
            self._reinit = True
        return []

    def deactivate(self) -> List:
        """Publish the safe command once (stamped with the newest state), then stop."""
        out: List = []
        t = self.state_in.stamps.reference
        if t is None:
            t = self.t
        if t is not None:
            out.append(Publish(topics.COMMAND, [t, self.safe_command]))
            self.last_v = self.safe_command
            self.safe_commands += 1
        self.active = False
        return out

    # ------------------------------------------------------------------ inputs
    def _resync(self, what: str) -> None:
        """Follow a re-synchronised stamp gate.

        Forget the pairing and the other stream's reference; the controller restarts
        cleanly at the next step.
        """
        self.pairing.clear()
        other = self.estimate_in if what == 'state' else self.state_in
        other.stamps.clear()
        self._reinit = True

    def on_state(self, data, label: Optional[str] = None, offset: int = 0,
                 received: float = 0.0, now: Optional[float] = None) -> List:
        """Handle a /plant/state message [t, x1, x2]."""
        out: List = []
        if not self.active:
            return out
        now = received if now is None else now
        arr, verdict = self.state_in.accept(out, data, label, offset, received)
        if arr is None:
            return out
        if verdict == inputs.RESYNC:
            self._resync('state')
        t = float(arr[0])
        due = self.cursor.due(t)
        if due:
            try:
                loop.apply_due(due, {self.node: self.controller})
            except ParameterError as exc:   # validated at start-up; say so if not
                out.append(Log('error', f'schedule: {exc}'))
        if not self.uses_observer:
            if not self.pairing.is_stale(t):
                self._step(out, t, arr[1:3], None, now)
            return out
        pair = self.pairing.add_state(t, arr[1:3])
        self._report_unmatched(out, t)
        if pair is not None:
            self._step(out, *pair, now)
        return out

    def on_estimate(self, data, label: Optional[str] = None, offset: int = 0,
                    received: float = 0.0, now: Optional[float] = None) -> List:
        """Handle an /observer/estimate message."""
        out: List = []
        if not self.active:
            return out
        now = received if now is None else now
        # an estimate of a state already here is never a jump (StampGate.offer)
        arr, verdict = self.estimate_in.accept(out, data, label, offset, received,
                                               ceiling=self.state_in.stamps.reference)
        if arr is None:
            return out
        if verdict == inputs.RESYNC:
            self._resync('estimate')
        t = float(arr[0])
        if not self.uses_observer:
            # dsmc_ltro: its own LTRO is the observer; the newest estimate is kept for a
            # switch to a law that needs it, queued when the state of this stamp comes.
            self.pairing.remember_estimate(t, arr)
            return out
        pair = self.pairing.add_estimate(t, arr)
        self._report_unmatched(out, t)
        if pair is not None:
            self._step(out, *pair, now)
        elif self.watchdog.tripped:
            # After its state got the safe command: the next state waits for its own.
            self.watchdog.late(t, now)
        return out

    def _report_unmatched(self, out: List, t: float) -> None:
        if self.pairing.last_older:
            out.append(Warn('unmatched', f'{self.pairing.last_older} state/estimate '
                            f'messages older than t={t!r} never found their pair'))
            self.pairing.last_older = 0

    # ------------------------------------------------------------------ stepping
    def _step(self, out: List, t: float, x, est_data, now: float) -> None:
        began = self._clock()
        x = np.asarray(x, dtype=float)
        why = ('watchdog' if self.watchdog.tripped else 're-synchronisation' if self._reinit
               else 'gap' if self.interval.needs_reset(self.t, t) else None)
        if why is not None:
            # Bumpless: the integrated u starts where the last published command was.
            self.controller.reinitialize(self.last_v, x)
            self._reinit = False
            self.reinits += 1
            out.append(Warn(f'reinit {why}', f'controller re-initialised at t={t!r} after '
                            f'a {why} [{self.reinits} so far]'))
        est = None if est_data is None else observer.Estimate.from_message(est_data)
        try:
            res = self.controller.step(t, x, est)
        except ValueError as exc:   # NonFiniteError: publish nothing
            self.errors += 1
            out.append(Warn('step', f'controller step at t={t!r} failed, no command '
                            f'published: {exc}'))
            return
        self.pairing.consume(t)
        self.t = t
        self.watchdog.kick(now)
        self.last_v = res.v
        out.append(Publish(topics.COMMAND, res.command_message(t)))
        out.append(Publish(topics.internals_layout(res.mode), res.internals_message(t)))
        if self.on_busy is not None:
            self.on_busy(self._clock() - began)
        self.steps += 1
        self._tell_changes(out, self.controller.events)

    def on_tick(self, now: float) -> List:
        """Handle the steady timer at dt (watchdog): the safe command while inputs are stale."""
        out: List = []
        if not self.active:
            return out
        was = self.watchdog.tripped
        if not self.watchdog.poll(now):
            return out
        t = self.state_in.stamps.reference
        if t is None:
            return out
        if not was:
            out.append(Log('warning', (
                f'watchdog: no usable state/estimate for more than {self.watchdog.timeout} '
                f's (last step t={self.t!r}); publishing the safe command '
                f'v = {self.safe_command}, controller frozen [{self.watchdog.trips} trips]')))
        # The state stamped t gets the safe command; its late estimate is not used.
        self.pairing.consume(t)
        self.last_v = self.safe_command
        out.append(Publish(topics.COMMAND, [t, self.safe_command]))
        self.watchdog.answered(t)
        self.safe_commands += 1
        return out

    # ------------------------------------------------------------- diagnostics
    def counters(self) -> Dict[str, object]:
        """Return the node's counters for /diagnostics."""
        s: Dict[str, object] = {
            'mode': self.mode, 'steps': self.steps, 'states_dropped': self.state_in.dropped,
            'estimates_dropped': self.estimate_in.dropped,
            'unmatched': self.pairing.unmatched, 'step_errors': self.errors}
        s.update(self.state_in.counters())
        s.update(self.estimate_in.counters())
        w = self.watchdog
        s.update(resyncs=self.state_in.resyncs + self.estimate_in.resyncs,
                 gap_resets=self.interval.resets, reinitialisations=self.reinits,
                 watchdog_trips=w.trips, watchdog_active=w.tripped,
                 safe_commands=self.safe_commands, watchdog_holds=w.holds)
        return s

    def health(self, second_publisher: bool = False) -> Tuple[str, str]:
        """``(level, text)`` for /diagnostics: level ``ok`` or ``warn``."""
        if self.watchdog.tripped:
            return 'warn', 'watchdog: inputs stale, safe command'
        if second_publisher:
            return 'warn', 'second publisher on an input topic'
        if self.state_in.dropped or self.estimate_in.dropped or self.errors:
            return 'warn', 'invalid input dropped'
        return 'ok', 'ok'
