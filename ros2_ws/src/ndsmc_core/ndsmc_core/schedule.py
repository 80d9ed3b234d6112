"""The ``schedule`` parameter: timed live changes of a run, parsed and validated here.

An entry is ``'T: name=value[, name=value ...]'``::

    '5.0: mode=dsmc_ltro'
    '12.0: h1=3.0, dsmc.k=[10.0, 2.0, 0.1]'
    '8.0: eta=1.5'                      # a neural_observer parameter

T is the time in seconds of the run (the step stamp), values are read as YAML like a
ROS ``-p name:=value`` (``3.0``, ``[1.0, 0.1]``, ``sat``). Each name is a live
parameter of the controller or of the neural observer (the names are disjoint, so the
owner is unambiguous). Entries are in non-decreasing T; entries with equal T apply
together in order.

A change at T is applied at the first step whose stamp t_k reaches T (t_k >= T - 1e-9 s,
so that T = 5.0 is step 500 at dt = 0.01 even if k dt rounds below), before that step's
observer and controller calls: the same in ``loop.ClosedLoop`` (``ndsmc-sim``) and in
the graph nodes, which each take the entries of their own parameters. Every point of the
schedule is validated at start-up with the rules of a live change (cross-field ones
included), so a schedule that would break a rule at 12 s is refused before step 0.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Any, Dict, List, Optional, Sequence, Tuple

import yaml

from . import params

__all__ = ['Change', 'Schedule', 'Cursor', 'parse', 'REACH_TOL', 'NODES', 'merged',
           'from_params', 'describe']

#: A stamp t reaches the time T of an entry when t >= T - REACH_TOL [s].
REACH_TOL = 1e-9
#: Nodes whose live parameters a schedule may change.
NODES = ('controller', 'neural_observer')


class _Loader(yaml.SafeLoader):
    """YAML as ROS reads a value: ``1e9`` is a float (PyYAML's YAML 1.1 wants ``1.0e9``)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
               |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
               |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
               |[-+]?\.(?:inf|Inf|INF)
               |\.(?:nan|NaN|NAN))$""", re.X),
    list('-+0123456789.'))


def read_value(text: str):
    """Return a value as written after ``name=`` (YAML, with ``1e9`` a float as in ROS)."""
    return yaml.load(text, Loader=_Loader)


@dataclass(frozen=True)
class Change:
    """One entry of a schedule.

    Attributes
    ----------
    t : float
        Time of the change [s].
    node : str
        ``controller`` or ``neural_observer``.
    values : tuple of (name, value)
        ROS names and canonical values (validated by their spec).
    text : str
        The entry as written (for logs, events and figure labels).
    index : int
        Position in the schedule.
    """

    t: float
    node: str
    values: Tuple[Tuple[str, Any], ...]
    text: str
    index: int

    def as_dict(self) -> Dict[str, Any]:
        """Return name -> value (lists for arrays, as ROS and JSON want them)."""
        return {n: (list(v) if isinstance(v, tuple) else v) for n, v in self.values}

    @property
    def label(self) -> str:
        """Short label for a figure marker: ``mode=smc``, ``h1=3``."""
        return ', '.join(f'{n}={_fmt(v)}' for n, v in self.values)


def _fmt(v) -> str:
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_fmt(x) for x in v) + ']'
    if isinstance(v, float):
        return f'{v:g}'
    return str(v)


def _split_assignments(text: str) -> List[str]:
    """Split ``a=1, b=[1, 2]`` at the commas outside brackets."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in '[(':
            depth += 1
        elif ch in '])':
            depth -= 1
        if ch == ',' and depth == 0:
            parts.append(''.join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append(''.join(cur))
    return [p.strip() for p in parts]


def _live_specs() -> Dict[str, Tuple[str, params.ParamSpec]]:
    out = {}
    for node in NODES:
        for spec in params.SPECS[node]:
            if spec not in params.COMMON_SPECS:
                out[spec.name] = (node, spec)
    return out


def parse(entries: Sequence[str], source: str = '<schedule>') -> Tuple[Change, ...]:
    """Parse and validate the entries (each on its own) into changes.

    Raises
    ------
    params.ParameterError
        Naming the entry, what is wrong and the expected form.
    """
    if isinstance(entries, str):
        entries = [entries]
    specs = _live_specs()
    out: List[Change] = []
    last_t = -math.inf
    form = "expected 'T: name=value[, name=value ...]', e.g. '5.0: mode=dsmc_ltro'"
    for i, entry in enumerate(entries):
        where = f"{source}: parameter 'schedule' entry {i} {entry!r} is refused"
        if not isinstance(entry, str):
            raise params.ParameterError(f'{where}: not a string ({form})')
        head, sep, rest = entry.partition(':')
        if not sep:
            raise params.ParameterError(f"{where}: no ':' after the time ({form})")
        try:
            t = float(head.strip())
        except ValueError:
            raise params.ParameterError(
                f'{where}: time {head.strip()!r} is not a number ({form})') from None
        if not (math.isfinite(t) and t >= 0.0):
            raise params.ParameterError(f'{where}: time {t!r} must be finite and >= 0')
        if t < last_t:
            raise params.ParameterError(
                f'{where}: time {t!r} is before the previous entry ({last_t!r}); entries '
                'must be in non-decreasing time')
        last_t = t
        values: List[Tuple[str, Any]] = []
        node: Optional[str] = None
        for part in _split_assignments(rest):
            name, eq, raw = part.partition('=')
            name = name.strip()
            if not eq or not name:
                raise params.ParameterError(f'{where}: {part!r} is not name=value ({form})')
            if name not in specs:
                ro = [s for n in params.SPECS.values() for s in n if s.name == name]
                why = f'read-only, {ro[0].reason}' if ro else 'unknown parameter'
                live = sorted(n for n, (_o, s) in specs.items() if s.live)
                raise params.ParameterError(
                    f"{where}: '{name}' cannot be scheduled: {why} (expected a live "
                    f"parameter: {', '.join(live)})")
            owner, spec = specs[name]
            if spec.read_only:
                raise params.ParameterError(
                    f"{where}: '{name}' cannot be scheduled: read-only, {spec.reason}")
            if node is not None and owner != node:
                raise params.ParameterError(
                    f'{where}: mixes parameters of {node} and {owner}; write one entry '
                    'per node')
            node = owner
            try:
                value = read_value(raw.strip())
            except yaml.YAMLError:
                raise params.ParameterError(f'{where}: value {raw.strip()!r} of '
                                            f"'{name}' is not valid YAML") from None
            values.append((name, spec.validate(value, where)))
        out.append(Change(t, node, tuple(values), entry.strip(), i))
    return tuple(out)


class Schedule:
    """A parsed schedule, validated against the parameters a run starts with.

    Parameters
    ----------
    entries : sequence of str
        The ``schedule`` parameter.
    source : str
        For messages.
    common, observer_params, controller_params : params dataclasses, optional
        The start-up parameters: each point of the schedule is checked by applying the
        changes in order with :func:`params.apply_changes` (cross-field rules
        included). Without them, only the entries on their own are checked.

    Raises
    ------
    params.ParameterError
    """

    def __init__(self, entries: Sequence[str] = (), source: str = '<schedule>',
                 common: Optional[params.CommonParams] = None,
                 observer_params: Optional[params.ObserverParams] = None,
                 controller_params: Optional[params.ControllerParams] = None):
        self.entries = tuple(entries)
        self.changes = parse(self.entries, source)
        current = {'neural_observer': observer_params, 'controller': controller_params}
        for ch in self.changes:
            p = current[ch.node]
            if p is None:
                continue
            current[ch.node] = params.apply_changes(
                p, ch.as_dict(), f"{source}: parameter 'schedule' entry {ch.index} "
                f'{ch.text!r}', common)

    def __len__(self) -> int:
        return len(self.changes)

    def __bool__(self) -> bool:
        return bool(self.changes)

    def for_node(self, node: str) -> Tuple[Change, ...]:
        """Return the changes of one node's parameters, in order."""
        return tuple(c for c in self.changes if c.node == node)

    def cursor(self, node: Optional[str] = None) -> 'Cursor':
        """Return a cursor over the changes (of ``node`` only, if given)."""
        return Cursor(self.changes if node is None else self.for_node(node))

    def modes(self) -> Tuple[str, ...]:
        """Return the controller modes the schedule switches to, in order."""
        return tuple(v for c in self.for_node('controller') for n, v in c.values
                     if n == 'mode')


class Cursor:
    """Hands out the changes due at each step, each exactly once, in order."""

    def __init__(self, changes: Sequence[Change]):
        self._changes = tuple(changes)
        self._next = 0

    def due(self, t: float) -> List[Change]:
        """Return the not yet applied changes whose time the stamp ``t`` reaches."""
        out = []
        while self._next < len(self._changes) and \
                t >= self._changes[self._next].t - REACH_TOL:
            out.append(self._changes[self._next])
            self._next += 1
        return out

    @property
    def done(self) -> bool:
        return self._next >= len(self._changes)

    def reset(self) -> None:
        self._next = 0


def merged(changes: Sequence[Change]) -> Dict[str, Any]:
    """Return name -> value of several changes of one node (later ones win)."""
    out: Dict[str, Any] = {}
    for c in changes:
        out.update(c.as_dict())
    return out


def from_params(common: params.CommonParams, observer_params=None, controller_params=None,
                source: str = '<schedule>') -> Schedule:
    """Return the Schedule of ``common.schedule``, checked against the start-up parameters."""
    return Schedule(common.schedule, source, common, observer_params, controller_params)


def describe(changes: Sequence[Change]) -> str:
    """One line for a log: ``t=5: mode=dsmc_ltro; ...``."""
    return '; '.join(f't={c.t:g}: {c.label}' for c in changes)
