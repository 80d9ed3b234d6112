"""Live parameter changes of a node: which are refused and why, and what is queued.

ROS-free; ``ndsmc.live_params`` serves it through a node's parameter services. A change
(parameter name -> value, what one ``set_parameters`` call carries) is taken in three
steps, each with its own method here:

1. :meth:`LiveChanges.refusal_ahead`: each parameter of the node's specs on its own,
   its ROS type, read-only flag, range and rule. These are the checks a ROS descriptor
   makes before any callback of the node; made here first, a refusal carries the core's
   message (parameter, value, rule) instead of the middleware's.
2. :meth:`LiveChanges.refusal`: the whole change, on top of what is already queued:
   live parameters of this node only, then the start-up rules, cross-field ones
   included (the target's ``validate_change``). Nothing is queued.
3. :meth:`LiveChanges.accept`: the accepted change is queued on the target (its
   ``change``) for the next sample boundary. Changes accepted before that boundary are
   applied there together, in the order they came, as one event of the target's
   ``events`` (``ndsmc_core.events``).

The target is a ``NeuralObserver`` or a ``SwitchingController``.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple

from .loop import SCHEDULE_SOURCE
from .params import check_change, ParameterError

__all__ = ['LiveChanges', 'SOURCE', 'relevant', 'scheduled', 'type_name']

#: The ``source`` of a change that came through the parameter services.
SOURCE = 'parameter service'
#: Parameters every ROS node has that a live change leaves to ROS.
IGNORED = ('use_sim_time',)


def relevant(changes: Mapping[str, Any]) -> Dict[str, Any]:
    """Return ``changes`` without the parameters left to ROS (:data:`IGNORED`)."""
    return {n: v for n, v in changes.items() if n not in IGNORED}


def type_name(ros_type: str) -> str:
    """Return a ROS parameter type's name in messages (``PARAMETER_BOOL_ARRAY``: bool array)."""
    return ros_type.replace('PARAMETER_', '', 1).lower().replace('_', ' ')


def scheduled(events: Iterable[dict]) -> List[dict]:
    """Return the events of changes that the ``schedule`` parameter queued."""
    return [ev for ev in events if str(ev.get('source', '')).startswith(SCHEDULE_SOURCE)]


def _check_type(spec, value, ros_type: str, source: str) -> None:
    """Refuse a value of another ROS type than the spec's (a descriptor would)."""
    if ros_type in ('PARAMETER_NOT_SET', spec.ros_type):
        return
    want = type_name(spec.ros_type)
    hint = ' (write numbers with a decimal point, e.g. 2.0)' if want.startswith('double') \
        else ''
    raise ParameterError(f"{source}: parameter '{spec.name}' = {value!r} is refused: "
                         f'not a {want}{hint}')


class LiveChanges:
    """The live changes of one node's parameters to one core target (module docstring).

    Parameters
    ----------
    node_name : str
        For the messages.
    specs : iterable of ParamSpec
        The node's (``ndsmc_core.params.SPECS[node_name]``).
    target : NeuralObserver or SwitchingController
        Anything with ``validate_change(changes, source)``, ``change(changes, source)``
        and ``events``.
    source : str
        The ``source`` of the changes in messages and events.
    """

    def __init__(self, node_name: str, specs: Iterable, target, source: str = SOURCE):
        self.node_name = node_name
        self.specs = tuple(specs)
        self.target = target
        self.source = source
        self._by_name = {s.name: s for s in self.specs}
        self.live = tuple(s.name for s in self.specs if s.live)
        if not self.live:
            raise ValueError(f'{node_name}: no live parameter among its specs')

    def ours(self, name: str) -> bool:
        """Return True if ``name`` is one of the node's specs (live or read-only)."""
        return name in self._by_name

    def refusal_ahead(self, typed: Mapping[str, Tuple[Any, str]]) -> Optional[str]:
        """Return why the change is refused parameter by parameter, or None.

        ``typed``: name -> (value, ROS type of the value, e.g. ``PARAMETER_DOUBLE``).
        Only the node's own parameters are looked at: type first, then read-only, range
        and rule (:func:`ndsmc_core.params.check_change`); the first refusal found.
        """
        ours = {n: vt for n, vt in typed.items() if n in self._by_name}
        try:
            for name, (value, ros_type) in ours.items():
                _check_type(self._by_name[name], value, ros_type, self.source)
            check_change(self.specs, {n: v for n, (v, _t) in ours.items()}, self.source)
        except ParameterError as exc:
            return str(exc)
        return None

    def refusal(self, changes: Mapping[str, Any], check_target: bool = True) -> Optional[str]:
        """Return why the whole change is refused, or None; nothing is queued.

        A name that is not a live parameter of the node is refused; then, with
        ``check_target``, the target validates the change on top of what it has queued.
        """
        other = sorted(n for n in changes if n not in self.live)
        if other:
            return (f'{self.node_name}: {", ".join(other)} cannot change while the node '
                    f'runs (read-only or not a parameter of this node)')
        if check_target:
            try:
                self.target.validate_change(dict(changes), self.source)
            except ParameterError as exc:
                return str(exc)
        return None

    def accept(self, changes: Mapping[str, Any]) -> None:
        """Queue an accepted change on the target for its next sample boundary.

        Raises
        ------
        ParameterError
            Only if the change was not accepted by :meth:`refusal` just before.
        """
        self.target.change(dict(changes), self.source)

    def refused_event(self, changes: Mapping[str, Any], reason: str, t) -> dict:
        """Return the change log's ``refused`` event (``ndsmc_core.events``)."""
        return {'kind': 'refused', 't': t, 'changes': dict(changes), 'source': self.source,
                'reason': reason}
