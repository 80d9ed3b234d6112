"""Plumbing shared by the loop nodes: QoS, the main() runner, loop statistics and
/diagnostics. No control math here.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
from collections import deque
from typing import Callable, Dict, Optional

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor, IntegerRange

from ndsmc.params_ros import ConfigError

#: Exit status of a node whose parameters are invalid (before it publishes anything).
EXIT_BAD_PARAMETERS = 2
#: Exit status of a node that gave up at run time (e.g. the graph never became ready).
EXIT_RUNTIME_ERROR = 1

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}


def declare_qos_parameters(node):
    """Declare the QoS parameters and return ``(publisher_qos, subscription_qos)``.

    design.md: reliable, keep last 10, volatile; ``qos_depth`` is that 10, the history
    of every subscription. Publishers keep a longer history (``qos_publisher_depth``,
    default 1000): with KEEP_LAST a reliable writer drops a sample that a slow reader
    has not acknowledged once its history is full, so depth 10 lets a recorder that
    stalls for 30 ms lose messages of a lockstep run going 5 times faster than real
    time. The longer writer history costs memory only (about 0.2 MB per topic), never
    latency: a reader that keeps up sees the same stream. Best effort is offered for a
    hardware driver that publishes best effort (a reliable reader would not match it).
    """
    depth = node.declare_parameter(
        'qos_depth', 10, ParameterDescriptor(
            description='History depth (keep last N) of the data topic subscriptions.',
            read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)])).value
    pub_depth = node.declare_parameter(
        'qos_publisher_depth', 1000, ParameterDescriptor(
            description='History depth (keep last N) of the data topic publishers: how many '
                        'unacknowledged messages a reliable writer keeps for a slow reader.',
            read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)])).value
    rel = node.declare_parameter(
        'qos_reliability', 'reliable', ParameterDescriptor(
            description='Reliability of the data topics: reliable | best_effort.',
            read_only=True)).value
    if rel not in _RELIABILITY:
        from ndsmc.params_ros import origins
        where = origins(node.get_name()).get('qos_reliability', 'defaults')
        raise ConfigError(
            f"{where}: parameter 'qos_reliability' = {rel!r} is refused: unknown value "
            f"(rule: one of {', '.join(sorted(_RELIABILITY))})")

    def profile(n):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(n),
                          reliability=_RELIABILITY[rel], durability=DurabilityPolicy.VOLATILE)
    return profile(pub_depth), profile(depth)


def qos_profiles(publisher_depth: int, depth: int, reliability: str):
    """``(publisher_qos, subscription_qos)`` from settings validated by the core.

    The values are the ``qos_publisher_depth``, ``qos_depth`` and ``qos_reliability``
    parameters of ``ndsmc_core.params.SPECS`` (see :func:`declare_qos_parameters` for
    why the publisher history is longer).
    """
    def profile(n):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(n),
                          reliability=_RELIABILITY[reliability],
                          durability=DurabilityPolicy.VOLATILE)
    return profile(publisher_depth), profile(depth)


def run_node(factory: Callable[[], 'rclpy.node.Node'], args=None) -> None:
    """The Jazzy main(): build the node, spin it until it is finished or stopped.

    A ``ConfigError`` raised while the node is built (invalid parameters) is logged and
    ends the process with status 2 before anything was published. A node may expose
    ``finished`` (an rclpy Future) and ``exit_code``; spinning ends when the future is
    done, on SIGINT/SIGTERM or on an external shutdown.
    """
    rclpy.init(args=args)
    # SIGTERM and SIGUSR1 first dump every thread's Python stack to stderr (the node's
    # log), from C and without the GIL, so a node that hangs shows where; SIGTERM then
    # goes on to rclpy's handler.
    faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
    faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)
    # A stop request (SIGINT/SIGTERM, or the node finishing) must end the process even if
    # rclpy or DDS hangs while tearing down (seen once in ~100 graph runs: a controller
    # that neither left spin nor died on SIGTERM). The watchdog is armed when the context
    # shuts down and when spinning ends.
    holder = {'node': None}
    rclpy.get_default_context().on_shutdown(
        lambda: _arm_exit_watchdog(lambda: getattr(holder['node'], 'exit_code', 0)))
    node = None
    try:
        node = factory()
    except ConfigError as exc:
        rclpy.logging.get_logger(getattr(factory, 'node_name', 'ndsmc')).fatal(
            f'invalid parameters: {exc}')
        rclpy.try_shutdown()
        sys.exit(EXIT_BAD_PARAMETERS)
    except (KeyboardInterrupt, ExternalShutdownException):
        rclpy.try_shutdown()
        return
    holder['node'] = node
    code = 0
    try:
        _spin(node, getattr(node, 'finished', None))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        code = getattr(node, 'exit_code', 0)
        _arm_exit_watchdog(lambda: code)
        closer = getattr(node, 'close', None)
        if closer is not None:
            try:
                closer()
            except Exception as exc:  # a failing close must not hide the exit status
                node.get_logger().error(f'while closing: {exc}')
        node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


#: rclpy fails now and then to convert a taken message under heavy load
#: (ros/joint_state_publisher#117: "Unable to convert call argument '0' to Python
#: object" from take_message); the message is lost, the node is fine.
_TAKE_GLITCH = 'Unable to convert call argument'


def _spin(node, finished=None) -> None:
    """Spin like rclpy.spin / spin_until_future_complete (the global single-threaded
    executor), but survive rclpy's take glitch: one lost message is logged (throttled)
    instead of ending the node."""
    executor = rclpy.get_global_executor()
    executor.add_node(node)
    lost = 0
    try:
        while rclpy.ok() and (finished is None or not finished.done()):
            try:
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError as exc:
                if _TAKE_GLITCH not in str(exc):
                    raise
                lost += 1
                if lost in (1, 10, 100) or lost % 1000 == 0:
                    node.get_logger().warning(
                        f'rclpy could not take a message ({exc}); it is lost, the node runs '
                        f'on [{lost} so far]')
    finally:
        executor.remove_node(node)


_EXIT_GRACE_S = 5.0
_watchdog_armed = False


def _arm_exit_watchdog(code_of) -> None:
    """After _EXIT_GRACE_S, end the process with ``code_of()`` whatever it is doing."""
    global _watchdog_armed
    if _watchdog_armed:
        return
    _watchdog_armed = True

    def fire():
        code = code_of()
        sys.stderr.write(f'ndsmc: shutdown did not finish within {_EXIT_GRACE_S:g} s; '
                         f'exiting with status {code} anyway\n')
        sys.stderr.flush()
        os._exit(code)
    timer = threading.Timer(_EXIT_GRACE_S, fire)
    timer.daemon = True
    timer.start()


class PeriodStats:
    """Wall-clock statistics of a periodic activity: period, jitter, overruns.

    ``tick(now)`` at the start of each period; ``busy(seconds)`` for the execution
    time of the period's work. An overrun is a period longer than
    ``overrun_factor * nominal`` or work longer than the nominal period.
    """

    def __init__(self, nominal_s: float, window: int = 1000, overrun_factor: float = 1.5):
        self.nominal = float(nominal_s)
        self.factor = overrun_factor
        self.periods = deque(maxlen=window)
        self.busy_times = deque(maxlen=window)
        self.count = 0
        self.overruns = 0
        self._last: Optional[float] = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            period = now - self._last
            self.periods.append(period)
            if period > self.factor * self.nominal:
                self.overruns += 1
        self._last = now
        self.count += 1

    def busy(self, seconds: float) -> None:
        self.busy_times.append(seconds)
        if seconds > self.nominal:
            self.overruns += 1

    def summary(self) -> Dict[str, float]:
        p = np.asarray(self.periods, dtype=float)
        b = np.asarray(self.busy_times, dtype=float)
        out = {'steps': self.count, 'overruns': self.overruns}
        if p.size:
            jit = np.abs(p - self.nominal)
            out.update(period_ms_mean=1e3 * p.mean(), period_ms_max=1e3 * p.max(),
                       jitter_ms_p99=1e3 * float(np.percentile(jit, 99)))
        if b.size:
            out.update(exec_ms_mean=1e3 * b.mean(), exec_ms_max=1e3 * b.max())
        return out


class Diagnostics:
    """Publishes one DiagnosticStatus of this node on /diagnostics (like
    diagnostic_updater, which is not available as a wheel here)."""

    def __init__(self, node, hardware_id: str = 'ndsmc'):
        self._node = node
        self._hw = hardware_id
        self._pub = node.create_publisher(
            DiagnosticArray, '/diagnostics',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def publish(self, level: bytes, message: str, values: Dict[str, object]) -> None:
        st = DiagnosticStatus(
            level=level, name=f'{self._node.get_name()}: loop',
            message=message, hardware_id=self._hw,
            values=[KeyValue(key=k, value=_fmt(v)) for k, v in values.items()])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(arr)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)


OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


def wall_now() -> float:
    """Seconds since the epoch (what /plant/timing carries)."""
    return time.time()


class EventLog:
    """The node's change log: ``/<node>/events`` (std_msgs/String, one JSON event each).

    Reliable and transient-local (the last 1000 kept), so that a recorder or a tool that
    subscribes late still gets every change. Events are ``ndsmc_core.events`` dicts;
    each is also logged as one line.
    """

    def __init__(self, node):
        from std_msgs.msg import String
        from ndsmc_core import events
        self._events = events
        self._String = String
        self._node = node
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.topic = events.topic_of(node.get_name())
        self._pub = node.create_publisher(String, self.topic, qos)
        self.published = 0

    def publish(self, event) -> None:
        ev = dict(event)
        ev.setdefault('node', self._node.get_name())
        ev.setdefault('wall', time.time())
        self._pub.publish(self._String(data=self._events.encode(ev)))
        self.published += 1
        self._node.get_logger().info(f'{ev["kind"]} at t={ev.get("t")!r}: '
                                     f'{self._events.label(ev)}'
                                     + (f' (jump {ev["jump"]:+.4g}, bound '
                                        f'{ev["jump_bound"]:.4g})' if 'jump' in ev else '')
                                     + (f': {ev["reason"]}' if 'reason' in ev else ''))

    def publish_new(self, events, seen: int) -> int:
        """Publish ``events[seen:]``; returns the new count seen."""
        for ev in events[seen:]:
            self.publish(ev)
        return len(events)


def declare_autostart(node) -> bool:
    """The ``autostart`` parameter of a managed node (read-only)."""
    return bool(node.declare_parameter('autostart', True, ParameterDescriptor(
        description='Managed node: configure and activate at start (true), or stay '
                    'unconfigured for an operator or a lifecycle manager (false; '
                    'run_loop.sh --manual-lifecycle). Read-only: it acts at start-up.',
        read_only=True)).value)


def autostart(node) -> None:
    """configure, then activate; a failed configure raises ConfigError (exit status 2
    before anything is published, as for an unmanaged node)."""
    from rclpy.lifecycle import TransitionCallbackReturn
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError(getattr(node, '_config_error', None) or 'configure failed')
    node.trigger_activate()
