"""Offline fault emulation: the closed loop with driver stalls and node outages.

:func:`run` is the nodes' own decision code (``ndsmc_core.runners``) on the simulated
graph (``ndsmc_core.simgraph.RealTimeGraph``, samples on the dt grid, commands applied
at once, one RK4 step per period), with the faults the graph meets next to hardware:

- a **stall** ``(t, duration)``: the driver publishes no state for ``duration`` s from
  t, while the plant goes on under the held command (a DAC holds its value);
- an **outage** ``(node, t, duration)``: the controller or the neural observer is dead
  for ``duration`` s from t and then comes back as a new process (its states as at
  start-up). While the controller is dead the plant holds its last command
  (plant_sim's ``stale_command: hold``); while the observer is dead the controller's
  watchdog publishes ``safe_command`` after ``input_timeout_s`` and re-initialises
  bumplessly when estimates return.

``recover=False`` sets ``max_interval_s`` out of reach, which leaves the recovery rules
of ``inputs.IntervalRule`` out (one long Euler step over a gap, a restarted observer
from xhat0), to measure what they buy. For any other fault, timing and output, use a
scenario (``ndsmc_core.scenario``, ``ndsmc-sim --scenario``, docs/scenarios.md).

Used by ``scripts/recovery_study.py`` (its figures: docs/notes/recovery-2026-12.md) and
tests/test_core_faults.py.

:func:`jittered` is the other case of hardware: a driver whose sampling instants jitter
and whose commands arrive late. The plant runs in continuous time (RK4 sub-steps of at
most 1 ms), the state is sampled every dt +- a uniform jitter and stamped with its
sampling time, and each command reaches the plant a random latency after the sample it
answers; the plant holds the input from each command's arrival, as a DAC does (the model
of tests/hardware_standin.py). The observer and the controller cores step on the
stamps, called directly (no input pipeline: a study of the method under timing, fast;
a scenario with ``timing`` runs the same model through the nodes' runners).
"""

from __future__ import annotations

import math
import random
from typing import Dict, Sequence, Tuple

import numpy as np

from . import inputs, scenario as _scenario, simgraph
from .controllers import SwitchingController
from .errors import NonFiniteError
from .observer import NeuralObserver
from .params import CommonParams, ControllerParams, ObserverParams, PlantParams
from .plant import PlantModel

NODES = ('controller', 'neural_observer')


def run(duration: float, stalls: Sequence[Tuple[float, float]] = (),
        outages: Sequence[Tuple[str, float, float]] = (), *,
        common: CommonParams = CommonParams(), plant: PlantParams = PlantParams(),
        observer: ObserverParams = ObserverParams(),
        controller: ControllerParams = ControllerParams(),
        max_interval_s: float = 0.05, input_timeout_s: float = 0.5,
        safe_command: float = 0.0, recover: bool = True) -> Dict[str, np.ndarray]:
    """Run the loop for ``duration`` s with the given faults.

    Parameters
    ----------
    duration : float
        Seconds of plant time.
    stalls : sequence of (t, duration)
        Intervals without states (the plant goes on).
    outages : sequence of (node, t, duration)
        ``node`` is 'controller' or 'neural_observer'.
    common, plant, observer, controller
        The parameters of the run (defaults: the paper's).
    max_interval_s, input_timeout_s, safe_command : float
        The nodes' settings of the same names.
    recover : bool
        Apply the ``max_interval_s`` rules (True, as the nodes do).

    Returns
    -------
    dict of str -> ndarray
        ``t``, ``x1``, ``x2``, ``v`` (the applied command) per dt; ``diverged``: a
        1-element array, 1.0 when a component raised ``NonFiniteError`` or |x| passed
        1e6 (the run then stops; the arrays are cut there).

    Raises
    ------
    ValueError
        An unknown node, or a negative duration.
    """
    for node, _t, d in outages:
        if node not in NODES:
            raise ValueError(f'outage of {node!r}: expected one of {", ".join(NODES)}')
        if not d >= 0:
            raise ValueError(f'outage of {node!r} for {d!r} s: expected a duration >= 0')
    for _t, d in stalls:
        if not d >= 0:
            raise ValueError(f'stall of {d!r} s: expected a duration >= 0')
    entries = [{'at': t0, 'stall': 'plant', 'for_s': d} for t0, d in stalls
               if d > 0 and t0 < duration]
    entries += [{'at': t0, 'kill': node, 'restart_after_s': d, 'startup_s': 0.0}
                for node, t0, d in outages if d > 0 and t0 < duration]
    sc = _scenario.parse({'mode': controller.mode, 'duration': duration, 'seed': 0,
                          'timing': {}, 'faults': entries}, '<faults.run>', common.dt)
    mi = max_interval_s if recover else 1e6
    # the plant applies each command at its sample: nothing to assume without the echo
    settings = {'neural_observer': {'max_interval_s': mi, 'no_echo_latency_s': 0.0},
                'controller': {'max_interval_s': mi, 'input_timeout_s': input_timeout_s,
                               'safe_command': safe_command}}
    g = simgraph.RealTimeGraph(sc, common, plant, observer, controller, settings,
                               substep_s=common.dt)
    res = g.run()
    s = res['samples']
    # v of a row: the command applied from that sample on (held at the next one)
    v = list(s['v'][1:]) + [g.held]
    rows = list(zip(s['t'], s['x1'], s['x2'], v))
    return _result(rows, bool(res['diverged']))


def _result(rows, diverged: bool) -> Dict[str, np.ndarray]:
    """Return the rows (t, x1, x2, v) as arrays and ``diverged`` as a 1-element array."""
    data = np.array(rows, dtype=float).reshape(-1, 4)
    out = {c: data[:, i].copy() for i, c in enumerate(('t', 'x1', 'x2', 'v'))}
    out['diverged'] = np.array([1.0 if diverged else 0.0])
    return out


def tail_max(result: Dict[str, np.ndarray], t_from: float, duration: float) -> float:
    """Max |y| = |x1| over t >= t_from; inf when the run diverged or stopped before it.

    ``duration`` is the run's length (a diverged run's arrays end early).
    """
    t, y = result['t'], result['x1']
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if result['diverged'][0] or t.size == 0 or t[-1] < duration - 1.5 * step:
        return math.inf
    m = t >= t_from - 1e-9
    return float(np.abs(y[m]).max()) if m.any() else math.inf


def jittered(duration: float, seed: int, *, jitter_s: float = 0.003,
             latency_s: Tuple[float, float] = (0.0005, 0.003), late_p: float = 0.02,
             late_s: Tuple[float, float] = (0.005, 0.025), echo: str = 'off',
             assumed_latency_s: float = 0.0, common: CommonParams = CommonParams(),
             plant: PlantParams = PlantParams(), observer: ObserverParams = ObserverParams(),
             controller: ControllerParams = ControllerParams()) -> Dict[str, np.ndarray]:
    """Run the loop for ``duration`` s with jittered samples and late commands.

    Parameters
    ----------
    duration : float
        Seconds of plant time.
    seed : int
        Seed of the jitter and latency draws (one seed, one run).
    jitter_s : float
        Each sampling instant is k dt + U(-jitter_s, jitter_s), jitter_s < dt / 2.
    latency_s : (float, float)
        A command reaches the plant U(*latency_s) s after the sample it answers ...
    late_p, late_s : float, (float, float)
        ... and with probability ``late_p`` another U(*late_s) s later (a descheduled
        process). Commands arrive in order (one reliable stream): a late one delays
        those behind it.
    echo : {'off', 'held', 'piecewise'}
        What the observer integrates each interval with. ``off``: the command computed
        at the previous sample (a driver that publishes no /plant/timing). With a
        driver's echo of what it applied: ``held``, the input in force at the sample
        over the whole interval; ``piecewise``, the mean of the piecewise input the
        plant held over the interval (``NeuralObserver.step``'s ``v_mean``; x' and v'
        from the input in force at the sample). ``assumed``: no echo, the observer
        integrates with the input that every command arriving ``assumed_latency_s``
        after its own sample would give (the mean over the interval, and the one in
        force at the sample), what a configured latency lets it assume.
    assumed_latency_s : float
        The latency ``echo='assumed'`` assumes [s], finite and >= 0; unused otherwise.
    common, plant, observer, controller
        The parameters of the run (defaults: the paper's).

    Returns
    -------
    dict of str -> ndarray
        As :func:`run`: ``t`` (the sampling stamps), ``x1``, ``x2``, ``v`` (the command
        computed at each sample) and ``diverged``.

    Raises
    ------
    ValueError
        A jitter outside [0, dt / 2), a negative or inverted latency band, a
        probability outside [0, 1], another ``echo`` or a negative assumed latency.
    """
    dt = common.dt
    if echo not in ('off', 'held', 'piecewise', 'assumed'):
        raise ValueError(f"echo = {echo!r}: expected 'off', 'held', 'piecewise' or "
                         "'assumed'")
    if not (0.0 <= assumed_latency_s and math.isfinite(assumed_latency_s)):
        raise ValueError(f'assumed_latency_s = {assumed_latency_s!r}: expected a finite '
                         'latency >= 0')
    if not 0.0 <= jitter_s < dt / 2:
        raise ValueError(f'jitter_s = {jitter_s!r}: expected 0 <= jitter_s < dt / 2 = '
                         f'{dt / 2!r} (samples in order)')
    for name, (lo, hi) in (('latency_s', latency_s), ('late_s', late_s)):
        if not (0.0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f'{name} = ({lo!r}, {hi!r}): expected finite 0 <= low <= high')
    if not 0.0 <= late_p <= 1.0:
        raise ValueError(f'late_p = {late_p!r}: expected a probability in [0, 1]')
    rng = random.Random(seed)
    pl = PlantModel(plant)
    obs = NeuralObserver(observer, common)
    ctrl = SwitchingController(controller, common)
    t_pl = 0.0
    x1, x2 = (float(v) for v in plant.x0)
    held = 0.0                 # the input the plant holds
    arriving = []              # (arrival time, command), in arrival order
    v_prev = None
    rows = []
    held_integral = 0.0        # integral of the held input since the previous sample
    t_sample = None
    sent = []                  # (stamp, command) for echo = 'assumed'

    def advance(t_end):
        nonlocal t_pl, x1, x2, held_integral
        while t_pl < t_end - 1e-12:
            h = min(1e-3, t_end - t_pl)
            x1, x2 = pl.step_floats(t_pl, x1, x2, held, h)
            held_integral += held * h
            t_pl += h

    diverged = False
    try:
        for k in range(int(round(duration / dt))):
            due = max(k * dt + rng.uniform(-jitter_s, jitter_s), t_pl)
            while arriving and arriving[0][0] <= due:
                t_arr, v_arr = arriving.pop(0)
                advance(t_arr)
                held = v_arr
            advance(due)
            t, x = t_pl, (x1, x2)
            if echo == 'off' or t_sample is None:
                est = obs.step(t, x, v_prev)
            elif echo == 'assumed':
                est = obs.step(t, x, *inputs.assumed_input(sent, assumed_latency_s, t_sample, t))
            else:
                est = obs.step(t, x, held, held_integral / (t - t_sample)
                               if echo == 'piecewise' else None)
            t_sample, held_integral = t, 0.0
            v = ctrl.step(t, x, est).v
            v_prev = v
            if echo == 'assumed':   # keep the command in force at t and those after it
                i = 0
                while i + 1 < len(sent) and sent[i + 1][0] + assumed_latency_s <= t:
                    i += 1
                sent = sent[i:] + [(t, v)]
            lat = rng.uniform(*latency_s)
            if rng.random() < late_p:
                lat += rng.uniform(*late_s)
            arriving.append((max(t + lat, arriving[-1][0] if arriving else 0.0), v))
            rows.append((t, x1, x2, v))
            if max(abs(x1), abs(x2)) > 1e6:
                diverged = True
                break
    except NonFiniteError:
        diverged = True
    return _result(rows, diverged)
