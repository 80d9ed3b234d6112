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

from typing import Any, Dict, List, Optional, Sequence, Tuple

from . import params
from .params import parse_schedule as parse
from .params.schedule_entries import Change, NODES

__all__ = ['Change', 'Schedule', 'Cursor', 'parse', 'REACH_TOL', 'NODES', 'merged',
           'from_params', 'describe']

#: A stamp t reaches the time T of an entry when t >= T - REACH_TOL [s].
REACH_TOL = 1e-9
# parse(entries, source): the entries each on their own (ndsmc_core.params.parse_schedule);
# Change and NODES: ndsmc_core.params.schedule_entries.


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
