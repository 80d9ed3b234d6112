"""The nodes' executor: rclpy's EventsExecutor, driven in bounded steps.

rclpy 7.1.6 ships a C++ executor, ``rclpy.experimental.EventsExecutor``: the middleware
calls it back when an entity becomes ready, so it builds no wait set per wait (rclpy's
SingleThreadedExecutor builds one anew in Python for every wait, about half of a loop
node's CPU at 100 Hz). Measured in a three-process relay it costs 2-4x less CPU than the
stock executor (bench/bench_loop.py compares both on the real graph).

Its ``spin()`` ignores SIGINT and SIGTERM and keeps a core busy; its
``spin_once(timeout_sec)`` returns after one event or the timeout, so the nodes drive it
from their own stop-aware loop (:func:`spin_step`, ``node_support.spin_until_stopped``)
with the timeout :data:`STEP_TIMEOUT_S`. What the nodes use works on it: steady
timers, subscriptions (raw ones too, with extra takes from the callback), services
(parameters, lifecycle), clients, and futures polled by the loop. Two things do not:
guard conditions (``RuntimeError: Guard conditions not supported``; no node creates
one) and subscription callbacks that take the message info as a second argument
(``SystemError: null argument to internal routine`` at the first message): the nodes
subscribe through :func:`subscription_callback`, which passes ``info=None`` there, so
that the input gates time a message by when its callback runs rather than by when DDS
received it (``input_adapter.received_steady``).

``NDSMC_EXECUTOR=rclpy`` chooses rclpy's SingleThreadedExecutor instead (a way back, and
the comparison of bench/bench_loop.py); its waits are bounded by the node's steady poll
timer, as a timed wait would make a timer and a wait set of its own each time.
"""

from __future__ import annotations

import os

from rclpy.executors import SingleThreadedExecutor

__all__ = ['EXECUTORS', 'STEP_TIMEOUT_S', 'executor_choice', 'make_executor', 'spin_step',
           'subscription_callback']

#: ``NDSMC_EXECUTOR`` values: the default first.
EXECUTORS = ('events', 'rclpy')

#: Longest wait of one :func:`spin_step` [s]: a stop request is seen within it.
STEP_TIMEOUT_S = 0.1


def executor_choice(environ=None) -> str:
    """Return the executor named by ``NDSMC_EXECUTOR`` (default ``events``).

    Raises
    ------
    ValueError
        For any other value, naming the ones expected.
    """
    env = os.environ if environ is None else environ
    choice = env.get('NDSMC_EXECUTOR', EXECUTORS[0]).strip() or EXECUTORS[0]
    if choice not in EXECUTORS:
        raise ValueError(f'NDSMC_EXECUTOR={choice!r}: expected one of '
                         f'{", ".join(EXECUTORS)}')
    return choice


def make_executor(context=None):
    """Return the executor a node spins in: :func:`executor_choice`'s."""
    if executor_choice() == 'rclpy':
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def spin_step(executor) -> None:
    """Execute at most one callback, waiting at most :data:`STEP_TIMEOUT_S`.

    rclpy's SingleThreadedExecutor waits untimed: the caller's steady poll timer bounds
    the wait (a timed wait of that executor creates a timer and a wait set each time).
    """
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin_once()
    else:
        executor.spin_once(timeout_sec=STEP_TIMEOUT_S)


def subscription_callback(fn):
    """Return ``fn(msg, info)`` as a subscription callback for the executor in use.

    rclpy's SingleThreadedExecutor passes the message info (with DDS's receive time) to
    a two-argument callback; the EventsExecutor of rclpy 7.1.6 fails on one, so there
    the callback is ``fn(msg, None)``.
    """
    if executor_choice() == 'rclpy':
        return fn
    return lambda msg: fn(msg, None)
