"""Live parameter changes of a loop node through its parameter services, and their events.

One component for the neural observer and the controller: what ``ros2 param set``,
rqt_reconfigure or a ``SetParameters`` client asks is validated, queued for the node's
next step (a sample boundary) and logged. The decisions are ``ndsmc_core.live``'s; this
module connects them to rclpy's three parameter hooks, as
demo_nodes_py ``parameters/set_parameters_callback.py`` does:

- pre-set callback: the parameter-by-parameter checks a descriptor would make (type,
  read-only, range), made first so that a refusal has the core's message
  (:meth:`LiveParameters._hand_refusal_to_on_set` says how it gets past rclpy);
- on-set callback: validation only, no side effect. A refusal is
  ``SetParametersResult(successful=False, reason=...)`` with the core's message (the
  parameter, the value and the rule) and a ``refused`` event in the change log;
- post-set callback (after rclpy has set the values): the accepted change is queued on
  the core target, which applies it at its next step.

After each step the node calls :meth:`LiveParameters.after_step`: the target's new
events (``retune``, ``switch``) go to the change log, and the changes the ``schedule``
parameter made are set as the parameters' values, so that ``ros2 param get`` shows what
is in force; those sets are not queued a second time.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, List

from ndsmc_core import live
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

__all__ = ['LiveParameters']


def _plain(value):
    """Return a parameter value as the core validators take it (lists for arrays)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


def _ros_value(value):
    """Return a core value as a ROS parameter value (floats in a list: a double array)."""
    return [float(x) for x in value] if isinstance(value, list) else value


class LiveParameters:
    """Serve a node's live parameters to a core target until :meth:`close`.

    Register it once every parameter is declared (a declaration runs the on-set and
    post-set callbacks).

    Parameters
    ----------
    node : rclpy.node.Node
    specs : iterable of ParamSpec
        The node's (``ndsmc_core.params.SPECS[name]``), declared on ``node``.
    target : NeuralObserver or SwitchingController
        Validates (``validate_change``), queues (``change``) and lists what it applied
        (``events``).
    events : ndsmc.node_support.EventLog
        The node's change log.
    t_of : callable
        The stamp of a ``refused`` event (the runner's latest t).
    """

    def __init__(self, node, specs: Iterable, target, events, t_of: Callable[[], Any]):
        self._node = node
        self._core = live.LiveChanges(node.get_name(), specs, target)
        self._target = target
        self._events = events
        self._t_of = t_of
        self._seen = 0
        self._echoing = False
        self._held = None
        self._hooks = ((node.add_pre_set_parameters_callback,
                        node.remove_pre_set_parameters_callback, self._pre_set),
                       (node.add_on_set_parameters_callback,
                        node.remove_on_set_parameters_callback, self._on_set),
                       (node.add_post_set_parameters_callback,
                        node.remove_post_set_parameters_callback, self._post_set))
        for add, _remove, callback in self._hooks:
            add(callback)

    def close(self) -> None:
        """Stop serving: from now on rclpy alone answers sets (nothing is queued)."""
        for _add, remove, callback in self._hooks:
            remove(callback)
        self._hooks = ()

    def after_step(self) -> None:
        """Log the target's new events; show scheduled changes as the parameters' values."""
        applied = self._target.events
        new = applied[self._seen:]
        self._seen = self._events.publish_new(applied, self._seen)
        for ev in live.scheduled(new):
            self._echoing = True
            try:
                self._node.set_parameters([Parameter(n, value=_ros_value(v))
                                           for n, v in ev['changes'].items()])
            finally:
                self._echoing = False

    # ------------------------------------------------------------ rclpy's hooks
    def _pre_set(self, parameters: List[Parameter]) -> List[Parameter]:
        self._held = None
        typed = {p.name: (_plain(p.value), f'PARAMETER_{p.type_.name}')
                 for p in parameters if self._core.ours(p.name)}
        reason = self._core.refusal_ahead(typed) if typed else None
        if reason is None:
            return parameters
        return self._hand_refusal_to_on_set({n: v for n, (v, _t) in typed.items()}, reason)

    def _hand_refusal_to_on_set(self, changes, reason) -> List[Parameter]:
        """Return the list that carries a refusal past rclpy's descriptor checks.

        Why: rclpy checks each value against its descriptor (read-only, type, range)
        after the pre-set callbacks and before any on-set callback, and refuses with its
        own message, unseen by the node (no ``refused`` event). A pre-set callback cannot
        refuse, but what it returns is what rclpy goes on to check and set. So the
        refused list is replaced by one live parameter at its current value, which
        passes every descriptor check (and, were it ever set, would change nothing);
        :meth:`_on_set` knows it by identity and refuses with the core's reason.
        tests/test_live_params.py checks this order of rclpy's hooks on the pinned rclpy.
        """
        stand_in = self._node.get_parameter(self._core.live[0])
        self._held = (stand_in, changes, reason)
        return [stand_in]

    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        held, self._held = self._held, None
        if held is not None and len(parameters) == 1 and parameters[0] is held[0]:
            return self._refuse(held[1], held[2])
        changes = live.relevant({p.name: _plain(p.value) for p in parameters})
        if not changes:
            return SetParametersResult(successful=True)
        # an echo of a scheduled change is in force already: nothing to validate on top
        reason = self._core.refusal(changes, check_target=not self._echoing)
        if reason is not None:
            return self._refuse(changes, reason)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: List[Parameter]) -> None:
        changes = live.relevant({p.name: _plain(p.value) for p in parameters})
        if changes and not self._echoing:
            self._core.accept(changes)

    def _refuse(self, changes, reason: str) -> SetParametersResult:
        self._events.publish(self._core.refused_event(changes, reason, self._t_of()))
        return SetParametersResult(successful=False, reason=reason)
