"""Plumbing shared by the loop nodes: QoS, the main() runner, loop statistics, /diagnostics.

Also the change log (:class:`EventLog`) and the lifecycle of the managed nodes
(:class:`ManagedNode`, :func:`autostart`). No control math here.
"""

from __future__ import annotations

from collections import deque
import faulthandler
import os
import signal
import sys
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ndsmc.executor import make_executor, spin_step
from ndsmc.params_ros import ConfigError
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

#: Exit status of a node whose parameters are invalid (before it publishes anything).
EXIT_BAD_PARAMETERS = 2
#: Exit status of a node that gave up at run time (e.g. the graph never became ready).
EXIT_RUNTIME_ERROR = 1

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}


def qos_profiles(publisher_depth: int, depth: int, reliability: str):
    """``(publisher_qos, subscription_qos)`` from settings validated by the core.

    The values are the ``qos_publisher_depth``, ``qos_depth`` and ``qos_reliability``
    parameters of ``ndsmc_core.params.SPECS``: reliable, keep last, volatile. With
    KEEP_LAST a reliable writer drops a sample that a slow reader has not acknowledged
    once its history is full, and a reader whose history is full loses the oldest sample
    it has not taken yet; so both keep more than a few periods. The publishers keep
    1000 (a recorder that stalls for 30 ms must not lose messages of a lockstep run
    going 5 times faster than real time), the subscriptions 100 (1 s at 100 Hz: a node
    descheduled for 0.1-0.3 s on a loaded machine works off the backlog instead of
    losing states, which would leave a hole and restart its integrators). A longer
    history costs memory only (about 0.2 MB per 1000 messages of a topic), never
    latency: a reader that keeps up sees the same stream. Best effort is offered for a
    hardware driver that publishes best effort (a reliable reader would not match it).
    """
    def profile(n):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(n),
                          reliability=_RELIABILITY[reliability],
                          durability=DurabilityPolicy.VOLATILE)
    return profile(publisher_depth), profile(depth)


#: How often the spin loop looks at a stop request at the latest [s] (a steady timer).
STOP_POLL_S = 0.1


class StopSignals:
    """SIGINT/SIGTERM as a stop request that the node's own spin loop polls.

    Why not rclpy's handlers (``rclpy.init`` installs them by default): they end a spin
    only through rclpy's deferred signal thread, which first wakes the executor and only
    then shuts the context down. The woken executor can find the context still valid,
    build a new wait set and wait again with no timeout; if the shutdown lands between
    the wait set and the wait, nothing wakes it again (a node that receives no messages
    and has no wall-clock timer, like the observer or controller at the end of a run,
    then sleeps forever), and if it lands just before, the wait set refuses the invalid
    context with an RCLError (exit 1). After ``rclpy.try_shutdown`` those handlers also
    leave SIGTERM without any effect at all, so a node slow in its teardown cannot be
    terminated, only killed. Measured with bench/bench_stop.py (docs/nodes.md).

    Here, once the node is built (:meth:`while_building` before), a signal only sets
    :attr:`signum` (plain Python handlers, run by the main thread after at most one
    bounded wait, see :func:`run_node`); the context is shut down by the main thread
    itself, once, after spinning. :meth:`arm_exit` is called when the
    stop begins: from then on SIGTERM (and, with ``second_sigint_kills``, SIGINT) has its
    default action, which ends the process without Python or the GIL, after
    faulthandler has dumped every thread's stack into the log.
    """

    def __init__(self):
        self.signum: Optional[int] = None

    @staticmethod
    def while_building() -> None:
        """Until the node is built, SIGINT and SIGTERM end the process at once.

        These are the default actions; nothing has been published yet, so nothing is lost.
        An exception raised into the middle of rclpy's C++ calls instead (Python's
        KeyboardInterrupt) was seen to abort the process (status -6), and rclpy's handlers
        shut the context down under the constructor (an RCLError, then a hang in the final
        garbage collection that no signal ended).
        """
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
        faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)

    def install(self) -> 'StopSignals':
        """SIGINT and SIGTERM only request the stop from now on."""
        faulthandler.unregister(signal.SIGTERM)
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        # SIGTERM and SIGUSR1 dump every thread's Python stack to stderr (the node's log)
        # from C, without the GIL, so that a node that hangs shows where.
        faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
        return self

    def _on_signal(self, signum, _frame) -> None:
        self.signum = signum

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def arm_exit(self, second_sigint_kills: bool = True) -> None:
        """From now on SIGTERM ends the process at once (stack dump first)."""
        faulthandler.unregister(signal.SIGTERM)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
        if second_sigint_kills:
            signal.signal(signal.SIGINT, signal.SIG_DFL)


def spin_until_stopped(executor, stopped: Callable[[], bool], finished=None,
                       each: Optional[Callable[[], None]] = None) -> None:
    """Execute callbacks one at a time until ``stopped()`` or ``finished`` is done.

    Not ``executor.spin_until_future_complete``: rclpy 7.1.6's SingleThreadedExecutor
    adds a new done-callback (``lambda x: self.wake()``) to the future on every
    ``spin_once_until_future_complete``, that is once per executed callback, and keeps
    them until the future completes. plant_sim (the one node that spins on a future)
    grew by about 3 MB a minute at 100 Hz that way (issue 10: 75 -> 103 MB in 9 min).
    Here the future is only polled. Each wait is bounded (``ndsmc.executor.spin_step``:
    the executor's timeout, or the caller's steady timer of :data:`STOP_POLL_S` for
    rclpy's own executor), so ``stopped`` is looked at within that time.
    """
    lost = 0
    while not stopped() and (finished is None or not finished.done()):
        try:
            spin_step(executor)
        except RuntimeError as exc:
            # rclpy's take glitch under heavy load: one message lost, the node is fine
            if _TAKE_GLITCH not in str(exc):
                raise
            lost += 1
            if lost in (1, 10, 100) or lost % 1000 == 0:
                rclpy.logging.get_logger('ndsmc').warning(
                    f'rclpy could not take a message ({exc}); it is lost, the node runs on '
                    f'[{lost} so far]')
        if each is not None:
            each()


def run_node(factory: Callable[[], 'rclpy.node.Node'], args=None) -> None:
    """Run the Jazzy main(): build the node, spin it until it is finished or stopped, exit.

    A ``ConfigError`` raised while the node is built (invalid parameters) is logged and
    ends the process with status 2 before anything was published. A node may expose
    ``finished`` (an rclpy Future) and ``exit_code``; spinning ends when the future is
    done or on SIGINT/SIGTERM (:class:`StopSignals`).

    Stopping is bounded by construction: the executor's waits are bounded by a steady
    timer of :data:`STOP_POLL_S` (so a stop request is seen within that time whatever
    the node's traffic), the context is shut down by this thread only, and the teardown
    (close, destroy, context shutdown and fini) runs under two exit watchdogs, a Python
    one that exits with the node's status and, should the GIL be held by a stuck C call,
    faulthandler's C thread (:data:`_HARD_EXIT_S`, stack dump, status 1). The process
    then ends with ``os._exit``: the interpreter's finalisation (module teardown, C++
    static destructors of the middleware) has nothing left to do for a node and is
    where no watchdog can reach.
    """
    run_nodes([factory], args)


def run_nodes(factories: Sequence[Callable[[], 'rclpy.node.Node']], args=None) -> None:
    """Run several nodes in one process and one executor (:func:`run_node` for each).

    A composed process, as a user composes nodes into a container: each node reads its
    own section of the parameter files and its node-qualified ``-p`` overrides, as it
    would alone. Any node's ``ConfigError`` ends the process with status 2 before
    anything spins. Spinning ends when a node's ``finished`` is done (the plant's) or
    on SIGINT/SIGTERM; the exit status is the largest of the nodes' ``exit_code``.
    The nodes are closed and destroyed in reverse order of building.
    """
    StopSignals.while_building()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopSignals()
    nodes: List = []
    code = 0
    for factory in factories:
        try:
            nodes.append(factory())
        except ConfigError as exc:
            rclpy.logging.get_logger(getattr(factory, 'node_name', 'ndsmc')).fatal(
                f'invalid parameters: {exc}')
            code = EXIT_BAD_PARAMETERS
            break
    if code == 0 and nodes:
        stop.install()
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        poll = nodes[0].create_timer(STOP_POLL_S, lambda: None,
                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
        finished = [f for f in (getattr(n, 'finished', None) for n in nodes)
                    if f is not None]
        memory = _MemoryTrace.from_env(nodes[0])
        try:
            spin_until_stopped(executor, lambda: stop.requested,
                               finished[0] if finished else None,
                               memory.tick if memory is not None else None)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            stop.arm_exit()
            if memory is not None:
                memory.report()
            code = max(int(getattr(n, 'exit_code', 0) or 0) for n in nodes)
            _arm_exit_watchdog(lambda: code)
            for node in reversed(nodes):
                closer = getattr(node, 'close', None)
                if closer is not None:
                    try:
                        closer()
                    except Exception as exc:  # a failing close must not hide the status
                        node.get_logger().error(f'while closing: {exc}')
            nodes[0].destroy_timer(poll)
            executor.shutdown(timeout_sec=1.0)
            for node in reversed(nodes):
                node.destroy_node()
    else:
        stop.arm_exit()
        _arm_exit_watchdog(lambda: code)
    _end_process(code)


class _MemoryTrace:
    """Opt-in (``NDSMC_TRACEMALLOC=SECONDS``): where Python memory grows while spinning.

    tracemalloc's snapshot SECONDS after the start is compared with the one at the stop;
    the top growths (file:line, size, count) go to the node's log. Used to find what
    accumulates in a long run (bench/bench_soak.py); off by default (it slows Python).
    """

    def __init__(self, node, after_s: float):
        import tracemalloc
        self._tm = tracemalloc
        self._node = node
        self._at = time.monotonic() + after_s
        self._base = None
        tracemalloc.start(8)

    @classmethod
    def from_env(cls, node) -> Optional['_MemoryTrace']:
        value = os.environ.get('NDSMC_TRACEMALLOC')
        return cls(node, float(value)) if value else None

    def tick(self) -> None:
        if self._base is None and time.monotonic() >= self._at:
            self._base = self._tm.take_snapshot()

    def report(self, top: int = 12) -> None:
        if self._base is None:
            return
        stats = self._tm.take_snapshot().compare_to(self._base, 'traceback')
        lines = [f'tracemalloc: Python memory {self._tm.get_traced_memory()[0] / 2**20:.1f} '
                 'MiB now; largest growths since the first snapshot:']
        for st in stats[:top]:
            frames = ' <- '.join(f'{f.filename.rsplit("/", 2)[-1]}:{f.lineno}'
                                 for f in st.traceback[:4])
            lines.append(f'  {st.size_diff / 1024:+.1f} KiB ({st.count_diff:+d} blocks) '
                         f'{frames}')
        sys.stderr.write('\n'.join(lines) + '\n')


def _end_process(code: int) -> None:
    """Shut the context down and fini it, then end the process with ``code``."""
    context = rclpy.get_default_context()
    rclpy.try_shutdown()
    try:
        context.destroy()  # rmw context fini: the DDS participant says goodbye
    except Exception:  # noqa: BLE001 - already destroyed, or in use: the exit follows anyway
        pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


#: rclpy fails now and then to convert a taken message under heavy load
#: (ros/joint_state_publisher#117: "Unable to convert call argument '0' to Python
#: object" from take_message); the message is lost, the node is fine.
_TAKE_GLITCH = 'Unable to convert call argument'


_EXIT_GRACE_S = 5.0
#: faulthandler's GIL-free exit (status 1, every thread's stack dumped) [s].
_HARD_EXIT_S = 8.0
_watchdog_armed = False


def _arm_exit_watchdog(code_of) -> None:
    """After _EXIT_GRACE_S, end the process with ``code_of()`` whatever it is doing.

    After _HARD_EXIT_S, end it from C even if the GIL is never released again.
    """
    global _watchdog_armed
    if _watchdog_armed:
        return
    _watchdog_armed = True
    faulthandler.dump_traceback_later(_HARD_EXIT_S, exit=True)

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

    def pause(self) -> None:
        """Forget the last tick: the next period measured starts at the next tick.

        A managed node that was inactive does not count the pause as an overrun.
        """
        self._last = None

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
    """Publishes one DiagnosticStatus of this node on /diagnostics.

    Like diagnostic_updater, which is not available as a wheel here.
    """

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
#: A runner's health level (``ndsmc_core.runners``) -> DiagnosticStatus level.
LEVELS = {'ok': OK, 'warn': WARN, 'error': ERROR}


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


#: Period of the autostart's look at the node's input publishers [s, steady clock].
INPUTS_POLL_S = 0.02


def autostart(node) -> None:
    """Configure, then activate once every input topic has a publisher the node sees.

    A failed configure raises ConfigError (exit status 2 before anything is published, as
    for an unmanaged node). ``node.input_topics`` (default none) are the topics the node
    needs: it activates once its own view of the graph shows a publisher on each, so
    that a node that is active has discovered its inputs. The plant starts the run only
    when the managed nodes are active; without this wait a controller whose DDS had not
    yet discovered the observer (an initial discovery announcement lost on a loaded
    machine is repeated only seconds later) answered nothing for the first 1.3 s of a
    run. Until then the node waits inactive and logs once a second what it waits for;
    an operator's transition meanwhile ends the wait.
    """
    from rclpy.lifecycle import TransitionCallbackReturn
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError(getattr(node, '_config_error', None) or 'configure failed')
    topics = tuple(getattr(node, 'input_topics', ()))

    def missing():
        return [t for t in topics if node.count_publishers(t) == 0]

    if not missing():
        node.trigger_activate()
        return
    began = time.monotonic()
    said = {'at': began}
    timer = None

    def check():
        if node.lifecycle_state != 'inactive':     # an operator acted, or shut it down
            timer.cancel()
            return
        lacking = missing()
        if not lacking:
            timer.cancel()
            node.trigger_activate()
        elif time.monotonic() - said['at'] >= 1.0:
            said['at'] = time.monotonic()
            node.get_logger().info(f'autostart: configured; activating once {lacking} '
                                   f'have a publisher ({said["at"] - began:.0f} s so far)')
    timer = node.create_timer(INPUTS_POLL_S, check,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))


class ManagedNode(LifecycleNode):
    """The lifecycle plumbing of the loop nodes (docs/nodes.md, "Lifecycle").

    A subclass declares its parameters in ``__init__`` and then calls
    :meth:`_start_lifecycle`; it implements ``_configure()`` (validate every parameter,
    raise ``ConfigError``, create everything through :meth:`_own`), and may override
    ``_activating()`` / ``_deactivating()`` (what the node does at those transitions),
    ``_released()`` (forget what teardown does not destroy) and ``_lifecycle_t()`` (the
    stamp of a transition event). This class keeps the state label for /diagnostics
    (``lifecycle_state``), writes every transition into the node's change log
    (``self._events``, an :class:`EventLog` the subclass owns) and releases every owned
    entity at cleanup, shutdown and a failed configure. ``self._active`` is True while
    the node is active: the subclass's callbacks look at it.
    """

    def _start_lifecycle(self, autostart_: bool) -> None:
        self._active = False
        self._entities = []
        self._config_error = None
        self._live = None
        self._events = None
        self._diag = None
        self.lifecycle_state = 'unconfigured'
        if autostart_:
            autostart(self)

    def _own(self, kind: str, entity):
        """Register an entity (``lpub``, ``pub``, ``sub``, ``timer``, ``client``) for release."""
        self._entities.append((kind, entity))
        return entity

    def _activating(self) -> None:
        """Subclass hook: the node is active (its publishers are)."""

    def _deactivating(self) -> None:
        """Subclass hook: the node is about to be inactive (publishers still active)."""

    def _released(self) -> None:
        """Subclass hook: everything owned was destroyed."""

    def _lifecycle_t(self):
        """Subclass hook: the stamp of a transition event (None outside the steps)."""
        return None

    def _publish_diagnostics(self) -> None:
        """Subclass hook: publish the node's /diagnostics status."""

    def on_configure(self, state):
        """Validate every parameter and create the (inactive) node.

        A bad parameter fails the transition with the core's message and nothing is
        created.
        """
        try:
            self._configure()
        except ConfigError as exc:
            self._config_error = str(exc)
            self.get_logger().error(f'configure failed: {exc}')
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        self._lifecycle('configure', 'inactive')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Activate the publishers, then the node's work (``_activating`` may publish)."""
        done = super().on_activate(state)
        self._active = True
        self._activating()
        self._lifecycle('activate', 'active')
        return done

    def on_deactivate(self, state):
        """Stop the node's work, then deactivate the publishers."""
        self._deactivating()
        self._active = False
        self._lifecycle('deactivate', 'inactive')
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Release publishers, subscriptions, timers and the core objects."""
        self._lifecycle('cleanup', 'unconfigured')
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Release everything (from any state); the node stays up, finalized."""
        if self._active:
            self._deactivating()
        self._active = False
        self._lifecycle('shutdown', 'finalized')
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _lifecycle(self, transition: str, reached: str) -> None:
        self.lifecycle_state = reached
        if self._events is not None:
            self._events.publish({'kind': 'lifecycle', 't': self._lifecycle_t(),
                                  'transition': transition, 'state': reached})
        if self._diag is not None:
            self._publish_diagnostics()

    def _teardown(self) -> None:
        self._active = False
        if self._live is not None:      # ndsmc.live_params.LiveParameters
            self._live.close()
            self._live = None
        destroy = {'lpub': self.destroy_lifecycle_publisher, 'pub': self.destroy_publisher,
                   'sub': self.destroy_subscription, 'timer': self.destroy_timer,
                   'client': self.destroy_client}
        for kind, ent in reversed(self._entities):
            try:
                destroy[kind](ent)
            except Exception as exc:  # cleanup must release the rest
                self.get_logger().warning(f'cleanup: {exc}')
        self._entities = []
        self._diag = None
        self._events = None
        self._released()
