"""The loop nodes' own code on a simulated graph: a discrete-event clock and an in-memory bus.

:class:`Bus` carries messages between the runners of :mod:`ndsmc_core.runners` (the
decisions of the neural observer and controller nodes) and a simulated plant: a
message published at time t is delivered to each subscriber at t plus that edge's
latency, in publication order for equal times, and the subscriber is called with the
delivery time as its receive time. Nothing here reads a wall clock, so a run is a pure
function of its inputs and seed.

:class:`Graph` is the loop of docs/design.md on it: the plant publishes ``/plant/state``
every dt, the neural observer and the controller answer as the nodes do, the plant
applies each command when it arrives and holds it (plant_sim's lockstep: step k+1
waits for the command stamped t_k). With zero latency this is the lockstep graph, and
it equals ``ndsmc-sim`` (``loop.ClosedLoop``) step for step. Messages may be injected
on any topic before a step (:meth:`Graph.run`'s ``inject``), as a bad publisher
would, to test what the nodes make of them.

:class:`RealTimeGraph` runs a scenario (``ndsmc_core.scenario``, docs/scenarios.md):
jittered samples, command latency and faults (a node killed and respawned or
descheduled, a driver that stalls or restarts its clock, junk, a second publisher);
:func:`run_scenario` and :func:`summarise` are what ``ndsmc-sim --scenario`` and
``scripts/scenario_study.py`` use.
"""

from __future__ import annotations

from collections import defaultdict
import dataclasses
import heapq
import math
import random
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import inputs, plant_stepping, runners, schedule as _schedule, topics
from .params import (CommonParams, ControllerParams, node_settings, ObserverParams,
                     PlantParams)
from .plant import PlantModel
from .scenario import Fault, JUNK_KINDS, Scenario

__all__ = ['Bus', 'Graph', 'RealTimeGraph']


class Bus:
    """In-memory topics on a discrete-event clock.

    ``subscribe(topic, fn, latency=0.0)``: ``fn(data, label)`` is called for every
    message on ``topic``, at its delivery time (:attr:`now` then).
    ``publish(topic, data, label)`` at the bus time :attr:`now` schedules the
    deliveries; :meth:`run_until` carries out every event up to a time, in time order
    (publication order for equal times). A stray publisher's messages (``stray=True``:
    junk, a second publisher) are delivered alike but recorded apart, in
    :attr:`strays`, so that :attr:`published` holds what the graph's own nodes sent.
    """

    def __init__(self):
        self.now = 0.0
        self._subs: Dict[str, List[Tuple[Callable, float]]] = defaultdict(list)
        self._queue: List[tuple] = []
        self._seq = 0
        #: topic -> every message the graph's nodes published on it, as (time, data).
        self.published: Dict[str, List[Tuple[float, list]]] = defaultdict(list)
        #: topic -> every message a stray publisher sent on it, as (time, data).
        self.strays: Dict[str, List[Tuple[float, list]]] = defaultdict(list)

    def subscribe(self, topic: str, fn: Callable, latency: float = 0.0) -> None:
        """Deliver ``topic`` to ``fn(data, label)`` ``latency`` s after each publication."""
        self._subs[topic].append((fn, float(latency)))

    def at(self, t: float, fn: Callable, *args) -> None:
        """Call ``fn(*args)`` at time ``t`` (not before the bus time)."""
        heapq.heappush(self._queue, (max(float(t), self.now), self._seq, fn, args))
        self._seq += 1

    def publish(self, topic: str, data, label: Optional[str] = None,
                stray: bool = False) -> None:
        """Publish at the bus time: one delivery per subscriber, after its latency."""
        data = [float(v) for v in data]
        (self.strays if stray else self.published)[topic].append((self.now, data))
        for fn, latency in self._subs[topic]:
            self.at(self.now + latency, _deliver, fn, data, label)

    def run_until(self, t_end: float) -> None:
        """Carry out every event due at or before ``t_end``; the bus time is then ``t_end``."""
        while self._queue and self._queue[0][0] <= t_end:
            t, _seq, fn, args = heapq.heappop(self._queue)
            self.now = t
            fn(*args)
        self.now = max(self.now, float(t_end))

    def idle(self) -> bool:
        """Tell whether no event is pending."""
        return not self._queue


def _deliver(fn, data, label):
    fn(data, label)


#: A repeated warning is logged at most once per this period [s] (per node and key), as
#: the nodes' ``messages.WarnThrottle`` does.
WARN_PERIOD_S = 2.0


class _RunnerNode:
    """A runner on the bus: feeds it its inputs and carries out its actions.

    ``make()`` builds a fresh runner (a new process after a kill). While the node is
    dead its deliveries are lost; while it is stalled (descheduled) they queue and are
    worked off in order when the stall ends, each with its own receive time.
    """

    def __init__(self, bus: Bus, name: str, make: Callable, inputs_: Mapping[str, str],
                 log: List):
        self.bus = bus
        self.name = name
        self.make = make
        self.log = log
        self.dead = False
        self.stalled_until = -math.inf
        self._backlog: List[tuple] = []
        self.warnings: Dict[str, int] = {}       # key -> every Warn, logged or not
        self._last_warn: Dict[str, float] = {}
        self.runner = make()
        self.runner.activate()
        for topic, method in inputs_.items():
            bus.subscribe(topic, self._input(method))

    def _input(self, method: str):
        def fn(data, label):
            if self.dead:
                return
            now = self.bus.now
            if now < self.stalled_until:
                self._backlog.append((method, data, label, now))
                return
            self.carry_out(getattr(self.runner, method)(data, label, 0, now, now))
        return fn

    def carry_out(self, actions) -> None:
        for a in actions:
            if isinstance(a, runners.Publish):
                self.bus.publish(a.layout.topic, a.data, a.layout.label)
            elif isinstance(a, runners.Warn):
                self._warn(a)
            elif isinstance(a, runners.Log):
                self.log.append((self.bus.now, self.name, a.text))

    def _warn(self, a) -> None:
        # As the nodes' WarnThrottle, on simulated time: once per key and period.
        self.warnings[a.key] = self.warnings.get(a.key, 0) + 1
        last = self._last_warn.get(a.key)
        if last is None or self.bus.now - last >= WARN_PERIOD_S:
            self._last_warn[a.key] = self.bus.now
            self.log.append((self.bus.now, self.name, a.text))

    def tick(self) -> None:
        """Fire the node's steady timer (the controller's watchdog)."""
        if not self.dead and self.bus.now >= self.stalled_until:
            self.carry_out(self.runner.on_tick(self.bus.now))

    def stall(self, until: float) -> None:
        self.stalled_until = until
        self.bus.at(until, self._drain)

    def _drain(self) -> None:
        backlog, self._backlog = self._backlog, []
        for method, data, label, received in backlog:
            if not self.dead:
                self.carry_out(getattr(self.runner, method)(data, label, 0, received,
                                                            self.bus.now))

    def kill(self, back_at: float) -> None:
        self.dead, self._backlog = True, []
        self.bus.at(back_at, self._respawn)

    def _respawn(self) -> None:
        self.runner = self.make()
        self.runner.activate()
        self.dead = False
        self.log.append((self.bus.now, self.name, 'respawned'))


def _sched(common, observer, controller):
    return _schedule.Schedule(common.schedule, '<schedule>', common, observer, controller)


def _settings(settings, node, dt):
    return node_settings(node, dict((settings or {}).get(node, {}), dt=dt))


class Graph:
    """Plant, neural observer and controller on a :class:`Bus`, lockstep (module docstring).

    Parameters
    ----------
    common, plant, observer, controller
        The parameters of the run (defaults: the paper's).
    settings : dict, optional
        Node name -> graph settings values (``params.node_settings``), e.g.
        ``{'controller': {'max_stamp_gap': 0.1}}``; the rest take their defaults.
    """

    def __init__(self, common: CommonParams = CommonParams(),
                 plant: PlantParams = PlantParams(),
                 observer: ObserverParams = ObserverParams(),
                 controller: ControllerParams = ControllerParams(),
                 settings: Optional[Mapping[str, Mapping]] = None):
        self.common = common
        self.plant = PlantModel(plant)
        self.bus = Bus()
        self.log: List[Tuple[float, str, str]] = []
        sched = _sched(common, observer, controller)
        dt = common.dt
        self.observer = _RunnerNode(self.bus, 'neural_observer', lambda: runners.ObserverRunner(
            observer, common, _settings(settings, 'neural_observer', dt), 'lockstep', sched),
            {topics.STATE.topic: 'on_state', topics.COMMAND.topic: 'on_command'}, self.log)
        self.controller = _RunnerNode(self.bus, 'controller', lambda: runners.ControllerRunner(
            controller, common, _settings(settings, 'controller', dt), sched, watchdog=False),
            {topics.STATE.topic: 'on_state', topics.ESTIMATE.topic: 'on_estimate'}, self.log)
        self._command: Optional[Tuple[float, float]] = None
        self.bus.subscribe(topics.COMMAND.topic, self._on_command)

    def _on_command(self, data, label):
        if len(data) == topics.COMMAND.size and all(map(math.isfinite, data)):
            self._command = (data[0], data[1])

    def run(self, steps: int,
            inject: Optional[Mapping[int, Sequence[Tuple[str, list, Optional[str]]]]] = None
            ) -> Dict[str, np.ndarray]:
        """Run ``steps`` periods from the plant's x0 (lockstep).

        ``inject``: step k -> messages ``(topic, data, label)`` published just before
        the state of step k (a second, bad publisher).

        Returns
        -------
        dict of str -> ndarray
            ``x`` rows (t, x1, x2) the plant published, ``v`` the command applied at each
            step (NaN when none came for it: the plant holds the last one),
            ``estimate`` and ``command`` every message the nodes published, as rows.
        """
        inject = inject or {}
        dt = self.common.dt
        x1, x2 = (float(v) for v in self.plant.params.x0)
        v, applied, states = 0.0, [], []
        for k in range(steps):
            t = k * dt
            self.bus.run_until(t)
            for topic, data, label in inject.get(k, ()):
                self.bus.publish(topic, data, label, stray=True)
            states.append((t, x1, x2))
            self.bus.publish(topics.STATE.topic, [t, x1, x2], topics.STATE.label)
            self.bus.run_until(t)
            got = self._command is not None and self._command[0] == t
            if got:
                v = self._command[1]
            applied.append(v if got else math.nan)
            x1, x2 = self.plant.step_floats(t, x1, x2, v, dt)
        pub = self.bus.published
        return {'x': np.array(states, dtype=float).reshape(-1, 3),
                'v': np.array(applied, dtype=float),
                'estimate': _rows(pub[topics.ESTIMATE.topic], topics.ESTIMATE.size),
                'command': _rows(pub[topics.COMMAND.topic], topics.COMMAND.size)}


#: The real-time plant's integration sub-step [s] (RK4; commands change the input
#: between sub-steps at their arrival).
SUBSTEP_S = 1e-3
#: Columns of :meth:`RealTimeGraph.run`'s ``samples``.
SAMPLE_COLUMNS = ('t', 'stamp', 'x1', 'x2', 'v', 'command_stamp', 'stale', 'published')


class RealTimeGraph:
    """The graph under real-time timing and faults, on simulated time (docs/scenarios.md).

    The plant is a hardware driver's: it runs in continuous time (RK4 sub-steps of
    :data:`SUBSTEP_S`), samples every dt with the scenario's jitter, stamps each state
    with its sampling time (its own clock: a ``clock_restart`` starts it at 0 again),
    applies each command when it arrives (the scenario's latency after the sample it
    answers, in order) and holds it; a command older than ``command_timeout_s`` is
    stale and ``stale_command`` applies (``plant_stepping.RealTimeCommands``, plant_sim's rule).
    With ``timing.echo`` it publishes /plant/timing with when each command began to
    hold. The neural observer (``sync: real_time``) and the controller (watchdog armed,
    its timer every dt) are the nodes' runners. Faults: ``kill`` (the node is gone,
    its messages lost, then a new one starts), ``stall`` (a descheduled node: its
    messages queue and are worked off when it wakes; a stalled plant publishes nothing
    while the plant runs on), ``clock_restart``, ``junk`` (bad messages from a second
    publisher) and ``second_publisher`` (a stray stream from stamp 0, every dt).

    Parameters
    ----------
    scenario : Scenario
        Its ``timing`` must be set.
    common, plant, observer, controller
        The parameters (defaults: the paper's); ``scenario.mode`` sets the controller's.
    settings : dict, optional
        Node name (``plant_sim`` too) -> graph settings values.
    substep_s : float
        The plant's integration sub-step (dt: one RK4 step per period, as ``ndsmc-sim``,
        when commands are applied at the samples).
    """

    def __init__(self, scenario: Scenario, common: CommonParams = CommonParams(),
                 plant: PlantParams = PlantParams(),
                 observer: ObserverParams = ObserverParams(),
                 controller: Optional[ControllerParams] = None,
                 settings: Optional[Mapping[str, Mapping]] = None,
                 substep_s: float = SUBSTEP_S):
        if scenario.timing is None:
            raise ValueError('RealTimeGraph needs a scenario with timing (else use Graph)')
        controller = dataclasses.replace(controller or ControllerParams(), mode=scenario.mode)
        self.scenario = scenario
        self.timing = scenario.timing
        self.common = common
        self.controller_params = controller
        self.plant = PlantModel(plant)
        self.substep = float(substep_s)
        self.bus = Bus()
        self.log: List[Tuple[float, str, str]] = []
        self.rng = random.Random(scenario.seed)
        dt = common.dt
        sched = _sched(common, observer, controller)
        self.observer = _RunnerNode(self.bus, 'neural_observer', lambda: runners.ObserverRunner(
            observer, common, _settings(settings, 'neural_observer', dt), 'real_time', sched),
            {topics.STATE.topic: 'on_state', topics.COMMAND.topic: 'on_command',
             topics.PLANT_TIMING.topic: 'on_timing'}, self.log)
        self.controller = _RunnerNode(self.bus, 'controller', lambda: runners.ControllerRunner(
            controller, common, _settings(settings, 'controller', dt), sched, watchdog=True),
            {topics.STATE.topic: 'on_state', topics.ESTIMATE.topic: 'on_estimate'}, self.log)
        self.nodes = {'neural_observer': self.observer, 'controller': self.controller}
        pst = _settings(settings, 'plant_sim', dt)
        self.commands = plant_stepping.RealTimeCommands(pst.command_timeout_s, pst.stale_command)
        self._check = inputs.MessageCheck(topics.COMMAND)
        self.bus.subscribe(topics.COMMAND.topic, self._on_command)
        # plant state
        self.x1, self.x2 = (float(v) for v in plant.x0)
        self.t_pl = 0.0
        self.held = 0.0
        self._sample_time: Dict[float, float] = {}
        self._last_arrival = -math.inf
        self._onset: Optional[float] = None      # arrival of the command held, if new
        self._offset = 0.0                        # the plant clock's origin
        self._restart_pending = False
        self._stalled_until = -math.inf
        self._prev: Optional[Tuple[float, float]] = None   # (sample time, stamp)
        self.rows: List[tuple] = []
        self.diverged = False

    # ----------------------------------------------------------------- the plant
    def _advance(self, t_end: float) -> None:
        while self.t_pl < t_end - 1e-12 and not self.diverged:
            h = min(self.substep, t_end - self.t_pl)
            self.x1, self.x2 = self.plant.step_floats(self.t_pl, self.x1, self.x2,
                                                      self.held, h)
            self.t_pl = t_end if h == t_end - self.t_pl else self.t_pl + h
            if not (abs(self.x1) < 1e6 and abs(self.x2) < 1e6):   # NaN too
                self.diverged = True

    def _on_command(self, data, label):
        try:
            arr = self._check.check(data, label)
        except inputs.InputRejected:
            return
        stamp, v = float(arr[0]), float(arr[1])
        ts = self._sample_time.get(stamp)
        if ts is None:
            return
        tm = self.timing
        lat = self.rng.uniform(*tm.command_latency_s)
        if tm.late_p and self.rng.random() < tm.late_p:
            lat += self.rng.uniform(*tm.late_extra_s)
        arrival = max(ts + lat, self._last_arrival, self.bus.now)
        self._last_arrival = arrival
        self.bus.at(arrival, self._apply, stamp, v)

    def _apply(self, stamp: float, v: float) -> None:
        self._advance(self.bus.now)
        if self.commands.command(stamp, v, self.bus.now):
            self.held = v
            self._onset = self.bus.now

    def _sample(self, k: int) -> None:
        dt = self.common.dt
        ts = self.bus.now
        self._advance(ts)
        if self._restart_pending:
            # A driver that restarted its clock answers to its new stamps: what it
            # holds is a command of the old clock (stale at once: held or zeroed).
            self._offset, self._restart_pending = ts, False
            self.commands = plant_stepping.RealTimeCommands(self.commands.timeout,
                                                            self.commands.stale_command)
            self.commands.held_v, self.commands.held_stamp = self.held, -math.inf
            self._sample_time.clear()
        stamp = ts - self._offset
        published = ts >= self._stalled_until and not self.diverged
        if self._prev is not None:
            v, stale = self.commands.for_step(self._prev[1])
            if stale and v != self.held:
                self.held = v               # stale_command: zero
        else:
            stale = False
        if published:
            if self.timing.echo and self._prev is not None:
                t0, s0 = self._prev
                onset = 0.0 if self._onset is None or self._onset <= t0 else self._onset - t0
                held_stamp = self.commands.held_stamp if self.commands.held_v is not None \
                    else -1.0
                self.bus.publish(topics.PLANT_TIMING.topic, [s0, 0.0, 0.0, held_stamp, onset],
                                 topics.PLANT_TIMING_ONSET.label)
            self.commands.published(stamp)
            self._sample_time[stamp] = ts
            if len(self._sample_time) > 1000:
                self._sample_time.pop(next(iter(self._sample_time)))
            self.bus.publish(topics.STATE.topic, [stamp, self.x1, self.x2], topics.STATE.label)
            self._prev = (ts, stamp)
            self._onset = None
        self.rows.append((ts, stamp, self.x1, self.x2, self.held,
                          self.commands.held_stamp if self.commands.held_v is not None
                          else math.nan, float(stale), float(published)))
        j = self.timing.sample_jitter_s
        nxt = (k + 1) * dt + self.rng.uniform(-j, j)
        if not self.diverged:
            self.bus.at(max(nxt, ts + 1e-6), self._sample, k + 1)

    # ----------------------------------------------------------------- faults
    def _fault(self, f: Fault) -> None:
        self.log.append((self.bus.now, f.target, f'fault {f.kind}'))
        if f.kind == 'kill':
            self.nodes[f.target].kill(f.end)
        elif f.kind == 'stall':
            if f.target == 'plant':
                self._stalled_until = f.end
            else:
                self.nodes[f.target].stall(f.end)
        elif f.kind == 'clock_restart':
            self._restart_pending = True
        elif f.kind == 'junk':
            layout = topics.LAYOUTS[f.target]
            newest = self.bus.published[f.target]
            t = newest[-1][1][0] if newest and newest[-1][1] else 0.0
            _reason, build = JUNK_KINDS[f.options['kind']]
            for _ in range(f.options['count']):
                data, label = build(t, layout.size - 1)
                self.bus.publish(f.target, data, label, stray=True)
        elif f.kind == 'second_publisher':
            self._stray(f, 0)

    def _stray(self, f: Fault, k: int) -> None:
        if self.bus.now >= f.end:
            return
        layout = topics.LAYOUTS[f.target]
        x0 = [float(v) for v in self.plant.params.x0]
        values = (x0 + [0.0] * layout.size)[:layout.size - 1]
        self.bus.publish(f.target, [k * self.common.dt] + values, layout.label, stray=True)
        self.bus.at(self.bus.now + self.common.dt, self._stray, f, k + 1)

    # -------------------------------------------------------------------- run
    def run(self) -> Dict[str, object]:
        """Run the scenario; return samples, messages, the log and the faults.

        Returns
        -------
        dict
            ``samples``: dict of :data:`SAMPLE_COLUMNS` -> array, one row per sample
            (every sample, published or not: a stalled driver's too); ``command`` and
            ``estimate``: every message the nodes published, as rows, with the bus
            time in front; ``log``: (time, node, text) of every warning and fault;
            ``faults``; ``diverged``.
        """
        sc, dt = self.scenario, self.common.dt
        for f in sc.faults:
            self.bus.at(f.at, self._fault, f)
        tick_phase = 0.5 * dt
        self.bus.at(0.0, self._sample, 0)

        def tick():
            self.controller.tick()
            if self.bus.now + dt <= sc.duration:
                self.bus.at(self.bus.now + dt, tick)
        self.bus.at(tick_phase, tick)
        self.bus.run_until(sc.duration - 0.5 * dt)
        pub = self.bus.published
        data = np.array(self.rows, dtype=float).reshape(-1, len(SAMPLE_COLUMNS))
        return {
            'samples': {c: data[:, i].copy() for i, c in enumerate(SAMPLE_COLUMNS)},
            'command': _timed_rows(pub[topics.COMMAND.topic], topics.COMMAND.size),
            'estimate': _timed_rows(pub[topics.ESTIMATE.topic], topics.ESTIMATE.size),
            'log': list(self.log), 'faults': sc.faults, 'diverged': self.diverged}


def _rows(messages, size: int) -> np.ndarray:
    good = [d for _t, d in messages if len(d) == size]
    return np.array(good, dtype=float).reshape(-1, size)


def _timed_rows(messages, size: int) -> np.ndarray:
    good = [[t] + d for t, d in messages if len(d) == size]
    return np.array(good, dtype=float).reshape(-1, size + 1)


# ----------------------------------------------------------------- scenarios

#: A run has converged when max |y| over its last :data:`TAIL_S` s is at most this, and a
#: fault is recovered from once |y| stays at most this (the latency study's criterion).
CONVERGED_Y = 0.02
#: The tail over which convergence is judged [s] (at most half the run).
TAIL_S = 5.0


def run_scenario(sc: Scenario, common: CommonParams = CommonParams(),
                 plant: PlantParams = PlantParams(),
                 observer: ObserverParams = ObserverParams(),
                 controller: ControllerParams = ControllerParams(),
                 settings: Optional[Mapping[str, Mapping]] = None) -> Dict[str, object]:
    """Run a scenario on the simulated graph.

    On :class:`RealTimeGraph`, or with no timing the lockstep :class:`Graph` (junk
    faults only). Returns as ``RealTimeGraph.run``.
    """
    if sc.timing is not None:
        return RealTimeGraph(sc, common, plant, observer, controller, settings).run()
    g = Graph(common, plant, observer, dataclasses.replace(controller, mode=sc.mode),
              settings)
    inject: Dict[int, list] = {}
    for f in sc.faults:
        layout = topics.LAYOUTS[f.target]
        k = int(math.ceil(f.at / common.dt - 1e-9))
        _reason, build = JUNK_KINDS[f.options['kind']]
        t = max(0.0, (k - 1) * common.dt)
        inject.setdefault(k, []).extend(
            (f.target, *build(t, layout.size - 1)) for _ in range(f.options['count']))
    out = g.run(int(round(sc.duration / common.dt)), inject)
    x, v = out['x'], out['v']
    held = np.copy(v)
    for i in range(len(held)):            # the plant holds the last command
        if math.isnan(held[i]):
            held[i] = held[i - 1] if i else 0.0
    got = ~np.isnan(v)
    stamp_held = np.where(got, x[:, 0], np.nan)
    cols = (x[:, 0], x[:, 0], x[:, 1], x[:, 2], held, stamp_held,
            (~got).astype(float), np.ones(len(v)))
    return {'samples': dict(zip(SAMPLE_COLUMNS, cols)),
            'command': np.column_stack([out['command'][:, :1], out['command']]),
            'estimate': np.column_stack([out['estimate'][:, :1], out['estimate']]),
            'log': list(g.log), 'faults': sc.faults, 'diverged': False}


def recovery_time(t: np.ndarray, y: np.ndarray, end: float,
                  stop: float = math.inf) -> Optional[float]:
    """Return the time from ``end`` until |y| stays within :data:`CONVERGED_Y` up to ``stop``.

    ``t``, ``y``: the samples and |x1| (or x1). 0.0 if it never leaves the band after
    ``end``; None if there is no sample in [end, stop) or |y| is outside the band at the
    last one.
    """
    t, y = np.asarray(t, dtype=float), np.abs(np.asarray(y, dtype=float))
    after = (t >= end) & (t < stop)
    bad = np.flatnonzero(after & (y > CONVERGED_Y))
    if not after.any():
        return None
    if bad.size == 0:
        return 0.0
    if bad[-1] + 1 < t.size and t[bad[-1] + 1] < stop:
        return float(t[bad[-1] + 1] - end)
    return None


def summarise(result: Mapping, sc: Scenario, v_max: float = math.inf) -> Dict[str, object]:
    """Return the scenario's figures: convergence, invariants and each fault's recovery.

    Returns
    -------
    dict
        ``y_tail_max`` (max |y| over the last :data:`TAIL_S` s), ``converged``,
        ``finite``, ``v_max_abs``, ``v_within_limit`` (|v| <= ``v_max``), ``diverged``,
        and per fault ``peak_y`` (max |y| from the fault to the next one or the end),
        ``outage_s`` (the longest time the plant went without a new command there),
        ``recovery_s`` (from the fault's end until |y| stays within
        :data:`CONVERGED_Y` up to the next fault or the end; None if it never does).
    """
    s = result['samples']
    t, y, v = s['t'], np.abs(s['x1']), s['v']
    tail = t >= sc.duration - min(TAIL_S, sc.duration / 2)
    finite = bool(np.all(np.isfinite(s['x1'])) and np.all(np.isfinite(v)))
    y_tail = float(y[tail].max()) if tail.any() and finite else math.inf
    out: Dict[str, object] = {
        'y_tail_max': y_tail, 'converged': bool(y_tail <= CONVERGED_Y and not
                                                result['diverged']),
        'finite': finite, 'v_max_abs': float(np.abs(v).max()) if v.size else 0.0,
        'diverged': bool(result['diverged']), 'samples': int(t.size)}
    out['v_within_limit'] = bool(out['v_max_abs'] <= v_max)
    faults = list(sc.faults)
    rows = []
    age = _command_age(s)
    for i, f in enumerate(faults):
        stop = faults[i + 1].at if i + 1 < len(faults) else math.inf
        win = (t >= f.at) & (t < stop)
        rec = recovery_time(t, y, f.end, stop)
        rows.append({'kind': f.kind, 'target': f.target, 'at': f.at, 'end': f.end,
                     'peak_y': float(y[win].max()) if win.any() else None,
                     'outage_s': float(age[win].max()) if win.any() else None,
                     'recovery_s': rec})
    out['faults'] = rows
    return out


def _command_age(s: Mapping) -> np.ndarray:
    """Per sample: the time since the plant last got a new command [s]."""
    t, cs = s['t'], s['command_stamp']
    age = np.zeros(t.size)
    last = 0.0
    for i in range(t.size):
        if i and cs[i] != cs[i - 1] and math.isfinite(cs[i]):
            last = t[i]
        age[i] = t[i] - last
    return age
