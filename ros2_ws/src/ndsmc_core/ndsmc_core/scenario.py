"""Scenario files of the simulated graph: the run, its timing and its faults (docs/scenarios.md).

A scenario is a YAML mapping::

    mode: dsmc
    duration: 20.0
    seed: 1
    timing:
      sample_jitter_s: 0.003
      command_latency_s: [0.002, 0.008]
      late: {p: 0.05, extra_s: [0.02, 0.06]}
      echo: false
    faults:
      - {at: 9.0, kill: controller, restart_after_s: 1.0, startup_s: 1.5}
      - {at: 5.0, stall: neural_observer, for_s: 1.2}
      - {at: 12.0, clock_restart: plant}
      - {at: 3.0, junk: /plant/state, kind: stamp_far_future}
      - {at: 7.0, second_publisher: /plant/state, for_s: 1.0}

:func:`load` / :func:`parse` check every key and value and raise
``params.ParameterError`` naming the file, the key, the value and what was expected.
:data:`JUNK_KINDS` is the one list of the bad-input classes (the DDS test's stray
publisher uses it too); :func:`fault_classes` the one fault space of the recovery study
and of the search for a scenario that breaks an invariant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import pathlib
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import yaml

from .params import MODES, ParameterError

__all__ = ['JUNK_KINDS', 'NODES', 'Timing', 'Fault', 'Scenario', 'parse', 'load',
           'fault_classes']

#: Bad-input class -> (the reason it is dropped for, builder(t, n) -> (data, label or
#: None)); t is the newest real stamp, n the number of fields after t. Every message
#: except the wrong-label one carries no label (as ``ros2 topic pub`` sends it).
JUNK_KINDS: Dict[str, Tuple[str, Callable]] = {
    'empty': ('size', lambda t, n: ([], None)),
    'short': ('size', lambda t, n: ([t, 1.0], None)),
    'too_long': ('size', lambda t, n: ([t] + [1.0] * (n + 1), None)),
    'wrong_label': ('label', lambda t, n: ([t] + [0.0] * n,
                                           ','.join(['t'] + [f'f{i}' for i in range(n)]))),
    'nan': ('non_finite', lambda t, n: ([t, math.nan] + [0.0] * (n - 1), None)),
    'inf': ('non_finite', lambda t, n: ([t] + [0.0] * (n - 1) + [math.inf], None)),
    'absurd': ('magnitude', lambda t, n: ([1.0, 1e300] + [-1e300] * (n - 1), None)),
    'stamp_backwards': ('old', lambda t, n: ([t - 1.0] + [0.0] * n, None)),
    'stamp_far_future': ('jump', lambda t, n: ([1e12] + [0.0] * n, None)),
}

#: The simulated graph's nodes (a fault names one).
NODES = ('plant', 'neural_observer', 'controller')
_JUNK_TOPICS = ('/plant/state', '/observer/estimate', '/controller/command')


def fault_classes(at: float) -> Dict[str, Tuple[str, Callable[[Any], Dict[str, Any]]]]:
    """Return the fault space: class -> (what, draw), each fault at ``at`` seconds.

    ``draw(r)`` is the class's fault entry with its parameters drawn by ``r``, anything
    with ``random.Random``'s ``uniform``, ``choice`` and ``randint`` (the recovery study
    passes a seeded ``random.Random``, the property search hypothesis's draws).
    """
    return {
        'none (baseline)': ('one empty message on /plant/state, dropped: changes nothing',
                            lambda r: {'at': at, 'junk': '/plant/state', 'kind': 'empty'}),
        'kill controller': ('respawn after 0.5-2 s, start-up 0-1.5 s', lambda r: {
            'at': at, 'kill': 'controller', 'restart_after_s': r.uniform(0.5, 2.0),
            'startup_s': r.uniform(0.0, 1.5)}),
        'kill neural_observer': ('respawn after 0.5-2 s, start-up 0-1.5 s', lambda r: {
            'at': at, 'kill': 'neural_observer', 'restart_after_s': r.uniform(0.5, 2.0),
            'startup_s': r.uniform(0.0, 1.5)}),
        'stall neural_observer': ('descheduled 0.1-1.5 s', lambda r: {
            'at': at, 'stall': 'neural_observer', 'for_s': r.uniform(0.1, 1.5)}),
        'stall controller': ('descheduled 0.1-1.5 s', lambda r: {
            'at': at, 'stall': 'controller', 'for_s': r.uniform(0.1, 1.5)}),
        'stall plant': ('driver publishes nothing 0.1-1.5 s', lambda r: {
            'at': at, 'stall': 'plant', 'for_s': r.uniform(0.1, 1.5)}),
        'clock_restart plant': ('driver clock back to 0', lambda r: {
            'at': at, 'clock_restart': 'plant'}),
        'junk': ('1-20 bad messages of one class on one topic', lambda r: {
            'at': at, 'junk': r.choice(list(_JUNK_TOPICS)),
            'kind': r.choice(sorted(JUNK_KINDS)), 'count': r.randint(1, 20)}),
        'second_publisher': ('a stray /plant/state stream from stamp 0, 0.1-2 s', lambda r: {
            'at': at, 'second_publisher': '/plant/state', 'for_s': r.uniform(0.1, 2.0)}),
    }


_FAULT_KEYS = {
    'kill': {'restart_after_s': 1.0, 'startup_s': 0.0},
    'stall': {'for_s': None},
    'clock_restart': {},
    'junk': {'kind': None, 'count': 1},
    'second_publisher': {'for_s': None},
}


@dataclass(frozen=True)
class Timing:
    """Real-time sampling and command delivery (absent: the lockstep graph).

    ``sample_jitter_s``: sample k at k dt + U(-j, j); ``command_latency_s``: a command
    is applied U(lo, hi) s after the sample it answers, and with probability
    ``late_p`` another U(*late_extra_s) s later, in order; ``echo``: the plant (a
    driver) publishes /plant/timing with when each command began to hold.
    """

    sample_jitter_s: float = 0.0
    command_latency_s: Tuple[float, float] = (0.0, 0.0)
    late_p: float = 0.0
    late_extra_s: Tuple[float, float] = (0.0, 0.0)
    echo: bool = False


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` (a key of the fault entry) of ``target`` at ``at`` [s]."""

    kind: str
    target: str
    at: float
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def end(self) -> float:
        """When the fault is over (the node serves again, the stall ends) [s]."""
        o = self.options
        if self.kind == 'kill':
            return self.at + o['restart_after_s'] + o['startup_s']
        if self.kind in ('stall', 'second_publisher'):
            return self.at + o['for_s']
        return self.at


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario (see the module docstring)."""

    mode: str = 'dsmc'
    duration: float = 10.0
    seed: int = 0
    timing: Optional[Timing] = None
    faults: Tuple[Fault, ...] = ()
    source: str = '<scenario>'


def _fail(source, key, value, expected) -> ParameterError:
    return ParameterError(f'{source}: {key} = {value!r} is refused: expected {expected}')


def _number(source, key, value, lo=0.0, hi=math.inf, strict=False) -> float:
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value) and (value > lo if strict else value >= lo) and value <= hi)
    if not ok:
        rel = '>' if strict else '>='
        raise _fail(source, key, value, f'a finite number {rel} {lo!r}'
                    + (f' and <= {hi!r}' if math.isfinite(hi) else ''))
    return float(value)


def _band(source, key, value) -> Tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise _fail(source, key, value, '[low, high] in seconds')
    lo = _number(source, f'{key}[0]', value[0])
    hi = _number(source, f'{key}[1]', value[1])
    if hi < lo:
        raise _fail(source, key, list(value), 'low <= high')
    return lo, hi


def _keys(source, where, mapping, allowed) -> None:
    if not isinstance(mapping, Mapping):
        raise _fail(source, where, mapping, 'a mapping')
    extra = sorted(set(mapping) - set(allowed))
    if extra:
        raise ParameterError(f'{source}: unknown key {extra[0]!r} in {where}; expected one '
                             f'of {", ".join(sorted(allowed))}')


def _timing(source, raw, dt) -> Timing:
    _keys(source, 'timing', raw, ('sample_jitter_s', 'command_latency_s', 'late', 'echo'))
    jitter = _number(source, 'timing.sample_jitter_s', raw.get('sample_jitter_s', 0.0))
    if not jitter < dt / 2:
        raise _fail(source, 'timing.sample_jitter_s', jitter,
                    f'less than dt / 2 = {dt / 2!r} (samples in order)')
    lat = _band(source, 'timing.command_latency_s', raw.get('command_latency_s', [0.0, 0.0]))
    late = raw.get('late', {}) or {}
    _keys(source, 'timing.late', late, ('p', 'extra_s'))
    p = _number(source, 'timing.late.p', late.get('p', 0.0), hi=1.0)
    extra = _band(source, 'timing.late.extra_s', late.get('extra_s', [0.0, 0.0]))
    echo = raw.get('echo', False)
    if not isinstance(echo, bool):
        raise _fail(source, 'timing.echo', echo, 'true or false')
    return Timing(jitter, lat, p, extra, echo)


def _fault(source, i, raw, duration) -> Fault:
    where = f'faults[{i}]'
    if not isinstance(raw, Mapping):
        raise _fail(source, where, raw, 'a mapping such as {at: 5.0, stall: controller, '
                    'for_s: 1.0}')
    kinds = [k for k in _FAULT_KEYS if k in raw]
    if len(kinds) != 1:
        raise ParameterError(f'{source}: {where} names {len(kinds)} fault kinds '
                             f'({", ".join(kinds) or "none"}); expected exactly one of '
                             f'{", ".join(_FAULT_KEYS)}')
    kind = kinds[0]
    _keys(source, where, raw, ('at', kind) + tuple(_FAULT_KEYS[kind]))
    if 'at' not in raw:
        raise ParameterError(f'{source}: {where} has no at (the time of the fault [s])')
    at = _number(source, f'{where}.at', raw['at'])
    if at > duration:
        raise _fail(source, f'{where}.at', at, f'at most the duration {duration!r}')
    target = raw[kind]
    if kind == 'junk' or kind == 'second_publisher':
        if target not in _JUNK_TOPICS:
            raise _fail(source, f'{where}.{kind}', target, 'one of ' + ', '.join(_JUNK_TOPICS))
    elif kind == 'clock_restart':
        if target != 'plant':
            raise _fail(source, f'{where}.clock_restart', target, 'plant (its clock)')
    elif target not in NODES or (kind == 'kill' and target == 'plant'):
        allowed = NODES[1:] if kind == 'kill' else NODES
        raise _fail(source, f'{where}.{kind}', target, 'one of ' + ', '.join(allowed))
    opts: Dict[str, Any] = {}
    for key, default in _FAULT_KEYS[kind].items():
        if key not in raw and default is None:
            raise ParameterError(f'{source}: {where} ({kind}) needs {key}')
        value = raw.get(key, default)
        if key == 'kind':
            if value not in JUNK_KINDS:
                raise _fail(source, f'{where}.kind', value, 'one of ' + ', '.join(JUNK_KINDS))
        elif key == 'count':
            if not (isinstance(value, int) and not isinstance(value, bool)
                    and 1 <= value <= 10000):
                raise _fail(source, f'{where}.count', value, 'an integer in [1, 10000]')
        else:
            value = _number(source, f'{where}.{key}', value,
                            strict=key in ('for_s',))
        opts[key] = value
    return Fault(kind, target, at, opts)


def parse(raw: Mapping, source: str = '<scenario>', dt: float = 0.01) -> Scenario:
    """Return the Scenario of a mapping (a loaded YAML file).

    Raises
    ------
    ParameterError
        Naming the source, the key, the value and what was expected.
    """
    _keys(source, 'the scenario', raw, ('mode', 'duration', 'seed', 'timing', 'faults'))
    mode = raw.get('mode', 'dsmc')
    if mode not in MODES:
        raise _fail(source, 'mode', mode, 'one of ' + ', '.join(MODES))
    duration = _number(source, 'duration', raw.get('duration', 10.0), strict=True,
                       hi=86400.0)
    seed = raw.get('seed', 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise _fail(source, 'seed', seed, 'an integer >= 0')
    timing = None if raw.get('timing') is None else _timing(source, raw['timing'], dt)
    faults = raw.get('faults') or []
    if not isinstance(faults, Sequence) or isinstance(faults, str):
        raise _fail(source, 'faults', faults, 'a list of fault entries')
    parsed = tuple(sorted((_fault(source, i, f, duration) for i, f in enumerate(faults)),
                          key=lambda f: f.at))
    if timing is None and any(f.kind in ('kill', 'stall') for f in parsed):
        raise ParameterError(f'{source}: kill and stall faults need a timing section (the '
                             'lockstep graph waits for every message by design)')
    return Scenario(mode, duration, seed, timing, parsed, source)


def load(path, seed: Optional[int] = None, dt: float = 0.01) -> Scenario:
    """Read and parse a scenario file; ``seed`` overrides the file's.

    Raises
    ------
    ParameterError
        An unreadable file, bad YAML or a bad entry (naming the file).
    """
    p = pathlib.Path(path)
    try:
        raw = yaml.safe_load(p.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f'{p}: cannot read the scenario: {exc}') from None
    sc = parse(raw or {}, str(p), dt)
    if seed is not None:
        if seed < 0:
            raise _fail(str(p), '--seed', seed, 'an integer >= 0')
        sc = Scenario(sc.mode, sc.duration, seed, sc.timing, sc.faults, sc.source)
    return sc


def seeds(sc: Scenario, n: int) -> List[Scenario]:
    """Return the scenario with ``n`` consecutive seeds from its own (a sweep)."""
    return [Scenario(sc.mode, sc.duration, sc.seed + i, sc.timing, sc.faults, sc.source)
            for i in range(n)]
