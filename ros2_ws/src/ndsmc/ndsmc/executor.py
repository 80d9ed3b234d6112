"""The nodes' executor: rclpy's SingleThreadedExecutor, keeping its wait set between waits.

rclpy 7.1.6's executor builds its wait set anew for every wait, in Python: it enters
every handle (subscriptions, timers, the parameter and lifecycle services, guard
conditions, the QoS event handlers) into an ``ExitStack``, sums the entity counts
(``NumberOfEntities.__add__`` per event handler), makes a new ``_rclpy.WaitSet`` and
leaves every handle again. A loop node waits about 400 times a second at 100 Hz (its
three or four inputs per period, and the wake-up each executed callback gives itself),
and that rebuild is about half of its CPU.

:class:`LeanExecutor` does the same waits with the same entities, and the same order of
callbacks: only when the set of entities to wait on changes (an entity created or
destroyed, a callback group busy) does it build a wait set; otherwise it clears the one
it has and adds the same handles again, which is what rcl expects of a wait set reused
(``rcl_wait_set_clear``, ``rcl_wait_set_add_*``). The handles stay entered while their
wait set is kept, so none is destroyed under it: a destroyed entity leaves the node's
lists, the next wait builds a new set and the old handles are released then.

The generator below is rclpy 7.1.6's ``Executor._wait_for_ready_callbacks`` (Apache
License 2.0, Open Source Robotics Foundation) with the wait-set construction replaced by
:meth:`LeanExecutor._wait_set`. It is used only where the installed rclpy's method is
that very source (:func:`make_executor` compares a hash of it); any other rclpy gets its
own SingleThreadedExecutor.
"""

from __future__ import annotations

from contextlib import ExitStack
from typing import List, Optional, Tuple

from rclpy.exceptions import InvalidHandle
from rclpy.executors import (ConditionReachedException, ExternalShutdownException,
                             ShutdownException, SingleThreadedExecutor,
                             TimeoutException)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.timer import Timer
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

__all__ = ['LeanExecutor', 'RCLPY_VERSION', 'make_executor', 'follows_this_rclpy']

#: The rclpy whose executor internals :class:`LeanExecutor` follows, and the SHA-256
#: (first 16 hex digits) of the source of the ``Executor`` methods it replaces.
RCLPY_VERSION = '7.1.6'
_SOURCE_SHA = {'_wait_for_ready_callbacks': 'f4ad71c9cd367401'}


def follows_this_rclpy() -> bool:
    """Return True if the installed rclpy's executor is the one LeanExecutor copies."""
    import hashlib
    import inspect
    import rclpy.executors as ex
    for name, sha in _SOURCE_SHA.items():
        try:
            src = inspect.getsource(getattr(ex.Executor, name))
        except (OSError, TypeError, AttributeError):
            return False
        if hashlib.sha256(src.encode()).hexdigest()[:16] != sha:
            return False
    return True


def make_executor():
    """Return the executor a node spins in.

    :class:`LeanExecutor` where the installed rclpy's executor is the one it follows
    (:func:`follows_this_rclpy`); elsewhere (a system Jazzy of another patch release)
    rclpy's SingleThreadedExecutor, so that another rclpy can cost CPU but never
    correctness. ``NDSMC_EXECUTOR=rclpy`` in the environment chooses rclpy's own always
    (for a comparison: bench/bench_loop.py runs both).
    """
    import os
    if os.environ.get('NDSMC_EXECUTOR', 'lean') != 'rclpy' and follows_this_rclpy():
        return LeanExecutor()
    return SingleThreadedExecutor()


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor that builds its wait set only when its entities change."""

    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._kept_key: Optional[Tuple] = None
        self._kept_stack: Optional[ExitStack] = None
        self._kept: Optional[tuple] = None
        #: How many wait sets were built, and how many waits reused one (for tests).
        self.builds = 0
        self.reuses = 0

    # ------------------------------------------------------------------- the wait set
    def _release(self) -> None:
        if self._kept_stack is not None:
            self._kept_stack.close()
        self._kept_key = self._kept_stack = self._kept = None

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        self._release()
        return super().shutdown(timeout_sec)

    def _wait_set(self, subscriptions, guards, timers, clients, services, waitables):
        """Return the wait set of these entities, every handle added, ready to wait."""
        key = (tuple(map(id, subscriptions)), tuple(map(id, guards)),
               tuple(map(id, timers)), tuple(map(id, clients)),
               tuple(map(id, services)), tuple(map(id, waitables)))
        if key != self._kept_key or self._kept is None:
            self._release()
            self._kept = self._build(subscriptions, guards, timers, clients, services,
                                     waitables)
            self._kept_key = key
            self.builds += 1
        else:
            self.reuses += 1
        wait_set, sub_h, cli_h, srv_h, tmr_h, gc_h, wts = self._kept
        wait_set.clear_entities()
        for h in sub_h:
            wait_set.add_subscription(h)
        for h in cli_h:
            wait_set.add_client(h)
        for h in srv_h:
            wait_set.add_service(h)
        for h in tmr_h:
            wait_set.add_timer(h)
        for h in gc_h:
            wait_set.add_guard_condition(h)
        for waitable in wts:
            waitable.add_to_wait_set(wait_set)
        return wait_set, wts

    def _build(self, subscriptions, guards, timers, clients, services, waitables):
        entity_count = NumberOfEntities(
            len(subscriptions), len(guards), len(timers), len(clients), len(services))
        stack = ExitStack()
        try:
            handles: List[list] = []
            for entities, attr in ((subscriptions, 'num_subscriptions'),
                                   (clients, 'num_clients'), (services, 'num_services'),
                                   (timers, 'num_timers'), (guards, 'num_guard_conditions')):
                got = []
                for e in entities:
                    try:
                        stack.enter_context(e.handle)
                        got.append(e.handle)
                    except InvalidHandle:
                        setattr(entity_count, attr, getattr(entity_count, attr) - 1)
                handles.append(got)
            wts = []
            for waitable in waitables:
                try:
                    stack.enter_context(waitable)
                    entity_count += waitable.get_num_entities()
                    wts.append(waitable)
                except InvalidHandle:
                    pass
            stack.enter_context(self._context.handle)
            wait_set = _rclpy.WaitSet(
                entity_count.num_subscriptions, entity_count.num_guard_conditions,
                entity_count.num_timers, entity_count.num_clients,
                entity_count.num_services, entity_count.num_events, self._context.handle)
        except BaseException:
            stack.close()
            raise
        self._kept_stack = stack
        return (wait_set, *handles, wts)

    # ------------------------------------------------- rclpy 7.1.6, but the wait set
    def _wait_for_ready_callbacks(self, timeout_sec=None, nodes=None,
                                  condition=lambda: False):
        timeout_timer = None
        timeout_nsec = timeout_sec_to_nsec(
            timeout_sec.timeout if hasattr(timeout_sec, 'timeout') else timeout_sec)
        if timeout_nsec > 0:
            timeout_timer = Timer(None, None, timeout_nsec, self._clock, context=self._context)

        yielded_work = False
        try:
            while not yielded_work and not self._is_shutdown and not condition():
                nodes_to_use = nodes
                if nodes is None:
                    nodes_to_use = self.get_nodes()

                # Yield tasks in-progress before waiting for new work
                with self._tasks_lock:
                    tasks = list(self._tasks)
                if tasks:
                    for task, entity, node in reversed(tasks):
                        if (not task.executing() and not task.done() and
                                (node is None or node in nodes_to_use)):
                            yielded_work = True
                            yield task, entity, node
                    with self._tasks_lock:
                        self._tasks = [t for t in self._tasks
                                       if not t[0].done() and not t[0].cancelled()]

                subscriptions, guards, timers = [], [], []
                clients, services, waitables = [], [], []
                for node in nodes_to_use:
                    subscriptions.extend(filter(self.can_execute, node.subscriptions))
                    timers.extend(filter(self.can_execute, node.timers))
                    clients.extend(filter(self.can_execute, node.clients))
                    services.extend(filter(self.can_execute, node.services))
                    node_guards = filter(self.can_execute, node.guards)
                    waitables.extend(filter(self.can_execute, node.waitables))
                    for gc in node_guards:
                        if gc._executor_triggered:
                            gc.trigger()
                        guards.append(gc)
                if timeout_timer is not None:
                    timers.append(timeout_timer)
                guards.append(self._guard)
                guards.append(self._sigint_gc)

                wait_set, waited = self._wait_set(subscriptions, guards, timers, clients,
                                                  services, waitables)
                wait_set.wait(timeout_nsec)
                if self._is_shutdown:
                    raise ShutdownException()
                if not self._context.ok():
                    raise ExternalShutdownException()

                subs_ready = wait_set.get_ready_entities('subscription')
                guards_ready = wait_set.get_ready_entities('guard_condition')
                timers_ready = wait_set.get_ready_entities('timer')
                clients_ready = wait_set.get_ready_entities('client')
                services_ready = wait_set.get_ready_entities('service')

                for gc in guards:
                    if gc.handle.pointer in guards_ready:
                        gc._executor_triggered = True

                for node in nodes_to_use:
                    for wt in node.waitables:
                        if wt in waited and wt.is_ready(wait_set):
                            if wt.callback_group.can_execute(wt):
                                handler = self._make_handler(wt, node, self._take_waitable)
                                yielded_work = True
                                yield handler, wt, node

                for node in nodes_to_use:
                    for tmr in node.timers:
                        if tmr.handle.pointer in timers_ready:
                            if tmr.handle.is_timer_ready():
                                if tmr.callback_group.can_execute(tmr):
                                    handler = self._make_handler(tmr, node, self._take_timer)
                                    yielded_work = True
                                    yield handler, tmr, node

                    for sub in node.subscriptions:
                        if sub.handle.pointer in subs_ready:
                            if sub.callback_group.can_execute(sub):
                                handler = self._make_handler(
                                    sub, node, self._take_subscription)
                                yielded_work = True
                                yield handler, sub, node

                    for gc in node.guards:
                        if gc._executor_triggered:
                            if gc.callback_group.can_execute(gc):
                                handler = self._make_handler(
                                    gc, node, self._take_guard_condition)
                                yielded_work = True
                                yield handler, gc, node

                    for client in node.clients:
                        if client.handle.pointer in clients_ready:
                            if client.callback_group.can_execute(client):
                                handler = self._make_handler(client, node, self._take_client)
                                yielded_work = True
                                yield handler, client, node

                    for srv in node.services:
                        if srv.handle.pointer in services_ready:
                            if srv.callback_group.can_execute(srv):
                                handler = self._make_handler(srv, node, self._take_service)
                                yielded_work = True
                                yield handler, srv, node

                if (timeout_nsec == 0 or (timeout_timer is not None and
                                          timeout_timer.handle.pointer in timers_ready)):
                    raise TimeoutException()
        finally:
            if timeout_timer is not None:
                # A timed wait brings a timer of its own: the wait set that holds it (if
                # it is still the kept one) is of no use to the next wait.
                if self._kept_key is not None and id(timeout_timer) in self._kept_key[2]:
                    self._release()
                timeout_timer.destroy()
        if self._is_shutdown:
            raise ShutdownException()
        if condition():
            raise ConditionReachedException()
