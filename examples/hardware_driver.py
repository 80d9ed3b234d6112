#!/usr/bin/env python3
"""A minimal hardware driver for the ndsmc graph: copy it, fill in your device.

The driver owns the plant's side of the topic contract (docs/hardware.md):

- it takes its first sample once the graph is up (:class:`StartRule`: the observer and
  the controller active, the recorder matched with every publisher,
  ``wait_for_subscribers`` on ``/plant/state``), so the loop is closed and recorded from
  t = 0;
- it samples the rig on its own steady-clock timer (``rate_hz``, default 100 Hz) and
  publishes ``/plant/state`` = [t, x1, x2], label ``t,x1,x2``, t = its own sampling time
  in seconds since the driver started;
- it takes ``/controller/command`` = [t, v], the input for the state it stamped t, and
  writes v to the actuator after the gate below;
- a watchdog writes ``safe_output`` when no valid command has arrived for
  ``command_timeout_s``, and at start-up and shutdown;
- optionally (this one does) it echoes on ``/plant/timing`` what the actuator held over
  each interval (:class:`AppliedEcho`), so that the observer integrates the input the
  rig really had.

Your hardware I/O is a class with three methods, named by the ``device`` parameter as
``module:Class`` (importable from PYTHONPATH) and built without arguments::

    class MyRig:
        def read(self) -> tuple:          # (x1, x2) now, in the plant's units
        def write(self, v: float) -> None  # apply the plant input v now, hold it
        def close(self) -> None

Run it next to the graph (the simulator off)::

    bash scripts/run_loop.sh --no-sim --duration 0 &
    python3 examples/hardware_driver.py --ros-args -p device:=my_rig:MyRig

The start rule, the command gate, the watchdog and the echo are plain classes
(:class:`StartRule`, :class:`CommandGate`, :class:`Watchdog`, :class:`AppliedEcho`),
tested without ROS in tests/test_graph_driver_template.py, which also closes the real
loop with this node on a simulated rig.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from typing import Optional, Sequence, Tuple

from lifecycle_msgs.srv import GetState
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

STATE_LABEL = 't,x1,x2'      # ndsmc_core.topics: the /plant/state layout
COMMAND_LABEL = 't,v'        # ndsmc_core.topics: the /controller/command layout
TIMING_LABEL = 't,state_pub_wall,command_arrival_wall,command_stamp,applied_from'


def _array(label: str, data: Sequence[float]) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg.data = [float(x) for x in data]
    return msg


class CommandGate:
    """Decide whether a command may reach the actuator.

    A command [t, v] passes when it has two finite values, |v| <= ``v_limit`` (if
    ``v_limit`` > 0), its stamp t is one this driver published (not in the future) and
    is newer than the last command that passed, and it is not older than
    ``max_age_s`` against the newest sample. Anything else is refused with a reason;
    one bad message never changes what the actuator holds.

    Parameters
    ----------
    v_limit : float
        Largest |v| let through [plant input units]; 0 lets any finite v through.
    max_age_s : float
        Oldest stamp accepted, relative to the newest published sample [s].
    """

    def __init__(self, v_limit: float, max_age_s: float):
        self.v_limit = float(v_limit)
        self.max_age_s = float(max_age_s)
        self.last_sample_t: Optional[float] = None
        self.last_passed_t: Optional[float] = None

    def sampled(self, t: float) -> None:
        """Record that a state stamped ``t`` was published."""
        self.last_sample_t = t

    def check(self, data: Sequence[float]) -> Tuple[Optional[float], str]:
        """Return ``(v, '')`` for a command that passes, else ``(None, reason)``."""
        if len(data) != 2:
            return None, f'expected [t, v] (2 values), got {len(data)}'
        t, v = float(data[0]), float(data[1])
        if not (math.isfinite(t) and math.isfinite(v)):
            return None, f'non-finite value in [t, v] = [{t!r}, {v!r}]'
        if self.last_sample_t is None:
            return None, 'no state published yet'
        if t > self.last_sample_t:
            return None, (f'stamp {t!r} is later than the newest sample '
                          f'{self.last_sample_t!r}')
        if self.last_passed_t is not None and t <= self.last_passed_t:
            return None, f'stamp {t!r} is not newer than the last command {self.last_passed_t!r}'
        if self.last_sample_t - t > self.max_age_s:
            return None, f'stamp {t!r} is older than {self.max_age_s:g} s'
        if self.v_limit > 0.0 and abs(v) > self.v_limit:
            return None, f'|v| = {abs(v):g} exceeds v_limit = {self.v_limit:g}'
        self.last_passed_t = t
        return v, ''


class Watchdog:
    """Say when the command in force is older than ``timeout_s`` (or there is none yet).

    Parameters
    ----------
    timeout_s : float
        Longest time a command is held [s, steady clock].
    """

    def __init__(self, timeout_s: float):
        self.timeout_s = float(timeout_s)
        self.last_arrival: Optional[float] = None

    def fed(self, now: float) -> None:
        """Record the arrival of a command that passed the gate at steady time ``now``."""
        self.last_arrival = now

    def expired(self, now: float) -> bool:
        """Return True when the actuator must fall back to the safe output."""
        return self.last_arrival is None or now - self.last_arrival > self.timeout_s


class StartRule:
    """Decide when the driver may take its first sample.

    The run starts once ``/plant/state`` has at least ``subscribers`` subscribers,
    every managed node named in ``active`` reports the lifecycle state ``active``
    (``/<name>/get_state``), the ``recorder`` (if one is named) answers its
    ``~/is_ready`` with success (it is DDS-matched with every publisher it knows) and
    subscribes every topic the driver sees published, and all of it has held for
    ``settle_s``. A node's subscription exists from its configure on, so a
    count alone lets the rig start while the observer and the controller are still
    waiting for each other (the plant then runs unforced until they join), or before
    the recorder has matched their publishers (their first messages are not recorded).

    Parameters
    ----------
    subscribers : int
        Subscribers ``/plant/state`` must have (3: observer, controller, recorder).
    active : sequence of str
        Managed nodes that must be active (``neural_observer``, ``controller``).
    settle_s : float
        How long the conditions must hold [s].
    recorder : str
        A recorder node whose ``~/is_ready`` must succeed ('' none).
    """

    def __init__(self, subscribers: int, active: Sequence[str], settle_s: float,
                 recorder: str = ''):
        self.subscribers = int(subscribers)
        self.active = [str(n) for n in active]
        self.settle_s = float(settle_s)
        self.recorder = str(recorder)
        self._ready_at: Optional[float] = None

    def missing(self, subscription_count: int, states: dict,
                recorder_says: Optional[Tuple[bool, str]] = None,
                unrecorded: Sequence[str] = ()) -> list:
        """What the run still waits for (empty: nothing).

        ``states``: node -> lifecycle label; ``recorder_says``: the recorder's last
        ``~/is_ready`` answer (success, message), None before the first;
        ``unrecorded``: published topics the recorder does not subscribe yet (its
        ``~/is_ready`` speaks only of the topics it has discovered).
        """
        out = []
        if subscription_count < self.subscribers:
            out.append(f'{self.subscribers} subscribers on /plant/state '
                       f'(have {subscription_count})')
        out += [f'{name} ({states.get(name, "no answer yet")})' for name in self.active
                if states.get(name) != 'active']
        if self.recorder and not (recorder_says and recorder_says[0]):
            why = recorder_says[1] if recorder_says else 'no answer yet'
            out.append(f'{self.recorder} ({why})')
        if self.recorder and unrecorded:
            out.append(f'{self.recorder} on {", ".join(sorted(unrecorded))}')
        return out

    def ready(self, now: float, subscription_count: int, states: dict,
              recorder_says: Optional[Tuple[bool, str]] = None,
              unrecorded: Sequence[str] = ()) -> bool:
        """True once nothing is missing and has not been for ``settle_s`` (steady ``now``)."""
        if self.missing(subscription_count, states, recorder_says, unrecorded):
            self._ready_at = None
            return False
        if self._ready_at is None:
            self._ready_at = now + self.settle_s
        return now >= self._ready_at


def parse_node_list(text: str) -> list:
    """``'neural_observer,controller'`` -> the names; ``''`` or ``'none'`` -> []."""
    names = [n.strip() for n in str(text).split(',') if n.strip()]
    return [] if names == ['none'] else names


class AppliedEcho:
    """What the actuator held over each sampling interval: the ``/plant/timing`` echo.

    For the interval [t_k, t_k+1] it gives, at sample k+1, ``[t_k, state_pub_wall,
    command_arrival_wall, command_stamp, applied_from]``
    (``ndsmc_core.topics.PLANT_TIMING_ONSET``): the arrival (epoch s) of the command
    stamped t_k if it reached the actuator within the interval, else -1; the stamp of
    the command in force at the end of the interval (-1: none was held and the output
    was 0); and when, in s after the sample, that command began to hold (0: before the
    interval; the publication of the state stands for the sample instant). Before it
    the command named for the previous interval held, so the neural observer integrates
    each interval with the piecewise input the rig really had; a driver without the
    echo leaves the observer its stamp rule. An interval in which the safe output was
    written names no command, so it has no echo unless the safe output is 0.

    Parameters
    ----------
    safe_output : float
        The watchdog's output [plant input units].
    """

    def __init__(self, safe_output: float):
        self.safe_output = float(safe_output)
        self._step: Optional[list] = None   # [t_k, pub_wall, arrival or None]
        self._held: Optional[float] = None  # stamp of the command in force, None: safe
        self._held_since = 0.0              # wall time it began to hold
        self._safe_in_step = True

    def command(self, stamp: float, wall: float) -> None:
        """Record that the command stamped ``stamp`` reached the actuator at ``wall``."""
        self._held, self._held_since = stamp, wall
        if self._step is not None and stamp == self._step[0] and self._step[2] is None:
            self._step[2] = wall

    def safe(self) -> None:
        """Record that the safe output was written (the watchdog)."""
        self._held = None
        self._safe_in_step = True

    def sampled(self, t: float, wall: float) -> Optional[list]:
        """Close the interval ending at the sample ``t`` (published at ``wall``).

        Returns its echo, or None (the first sample; an interval under the safe output
        with a safe output other than 0).
        """
        out = None
        if self._step is not None:
            t_k, pub_wall, arrival = self._step
            onset = max(0.0, self._held_since - pub_wall)
            if arrival is not None and self._held == t_k:
                out = [t_k, pub_wall, arrival, t_k, onset]
            elif self._held is not None and not self._safe_in_step:
                out = [t_k, pub_wall, -1.0 if arrival is None else arrival, self._held,
                       onset]
            elif self.safe_output == 0.0:
                out = [t_k, pub_wall, -1.0 if arrival is None else arrival, -1.0, 0.0]
        self._step = [t, wall, None]
        self._safe_in_step = self._held is None
        return out


def _answer(entry: list, srv_type) -> Tuple[bool, object]:
    """One service call at a time, without blocking: ``entry`` is ``[client, future]``.

    Sends the request when the service is there and none is out; returns ``(True,
    response or None)`` once it has come back, else ``(False, None)``.
    """
    cli, fut = entry
    if fut is None:
        if cli.service_is_ready():
            entry[1] = cli.call_async(srv_type.Request())
        return False, None
    if not fut.done():
        return False, None
    entry[1] = None
    return True, fut.result()


def load_device(spec: str):
    """Build the device named ``module:Class``; ValueError names what is wrong."""
    if ':' not in spec:
        raise ValueError(f'parameter device must be "module:Class" of your hardware I/O, '
                         f'got {spec!r} (docs/hardware.md)')
    mod_name, cls_name = spec.split(':', 1)
    try:
        cls = getattr(importlib.import_module(mod_name), cls_name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'parameter device={spec!r}: cannot load it ({exc})') from exc
    dev = cls()
    for name in ('read', 'write', 'close'):
        if not callable(getattr(dev, name, None)):
            raise ValueError(f'parameter device={spec!r}: the device has no {name}()')
    return dev


class HardwareDriver(Node):
    """The plant side of the graph: sample, publish, gate, actuate, watch."""

    def __init__(self):
        super().__init__('hardware_driver')
        p = self.declare_parameter
        self.rate_hz = float(p('rate_hz', 100.0).value)
        spec = str(p('device', '').value)
        v_limit = float(p('v_limit', 0.0).value)
        timeout = float(p('command_timeout_s', 0.05).value)
        self.safe_output = float(p('safe_output', 0.0).value)
        self.duration_s = float(p('duration_s', 0.0).value)
        self.wait_for_subscribers = int(p('wait_for_subscribers', 0).value)
        self.settle_s = float(p('settle_s', 1.0).value)
        active = parse_node_list(p('wait_for_active', 'neural_observer,controller').value)
        recorder = parse_node_list(p('wait_for_recorder', 'recorder').value)
        if len(recorder) > 1:
            raise ValueError(f'parameter wait_for_recorder names one node or none, got '
                             f'{recorder!r}')
        reliability = str(p('qos_reliability', 'reliable').value)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f'parameter rate_hz must be > 0 [Hz], got {self.rate_hz!r}')
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'parameter command_timeout_s must be > 0 [s], got {timeout!r}')
        if not (math.isfinite(v_limit) and v_limit >= 0.0):
            raise ValueError(f'parameter v_limit must be >= 0 (0: off), got {v_limit!r}')
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0.0):
            raise ValueError(f'parameter settle_s must be >= 0 [s], got {self.settle_s!r}')
        if not math.isfinite(self.safe_output):
            raise ValueError(f'parameter safe_output must be finite, got {self.safe_output!r}')
        if reliability not in ('reliable', 'best_effort'):
            raise ValueError("parameter qos_reliability must be 'reliable' or 'best_effort', "
                             f'got {reliability!r}')
        if not spec:
            raise ValueError('parameter device is empty: set -p device:=module:Class, the '
                             'class reading and writing your rig (docs/hardware.md)')
        self.device = load_device(spec)
        self.start = StartRule(self.wait_for_subscribers, active, self.settle_s,
                               recorder[0] if recorder else '')
        self._states = {}       # node -> lifecycle label, from /<node>/get_state
        self._state_clients = {name: [self.create_client(GetState, f'/{name}/get_state'),
                                      None] for name in active}
        self._recorder_says: Optional[Tuple[bool, str]] = None
        self._next_poll = 0.0
        self._unrecorded: list = []
        self._recorder_client = ([self.create_client(Trigger, f'/{recorder[0]}/is_ready'),
                                  None] if recorder else None)
        self.gate = CommandGate(v_limit, max_age_s=timeout)
        self.watchdog = Watchdog(timeout)
        self.stats = {'samples': 0, 'skipped': 0, 'commands': 0, 'refused': 0, 'safe_ticks': 0}
        self._safe = True
        self.device.write(self.safe_output)

        # the graph's data QoS (docs/nodes.md, Parameters): volatile, keep last 1000 for
        # the writer (a descheduled recorder must not lose states) and 100 for the reader
        def qos(depth):
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                              durability=DurabilityPolicy.VOLATILE,
                              reliability=(ReliabilityPolicy.RELIABLE
                                           if reliability == 'reliable'
                                           else ReliabilityPolicy.BEST_EFFORT))
        self.pub = self.create_publisher(Float64MultiArray, '/plant/state', qos(1000))
        self.echo = AppliedEcho(self.safe_output)
        self.pub_timing = self.create_publisher(Float64MultiArray, '/plant/timing', qos(1000))
        self.create_subscription(Float64MultiArray, '/controller/command', self._on_command,
                                 qos(100))
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.t0: Optional[float] = None
        self._last_t: Optional[float] = None
        self.done = False
        # the sampling timer on the steady clock: wall-clock jumps do not move it
        self.create_timer(1.0 / self.rate_hz, self._sample, clock=self.steady)

    def _now(self) -> float:
        return time.monotonic()

    def _poll_states(self) -> None:
        """Ask the nodes of ``wait_for_active`` their lifecycle state and the recorder
        whether it is ready, without blocking (an answer is taken at a later tick)."""
        for name, entry in self._state_clients.items():
            done, res = _answer(entry, GetState)
            if done:
                self._states[name] = res.current_state.label if res is not None else 'no answer'
        if self._recorder_client is not None:
            done, res = _answer(self._recorder_client, Trigger)
            if done:
                self._recorder_says = ((bool(res.success), res.message) if res is not None
                                       else (False, 'no answer'))
            self._unrecorded = [
                topic for topic, _types in self.get_topic_names_and_types()
                if topic not in ('/rosout', '/parameter_events')
                and self.get_publishers_info_by_topic(topic)
                and self.start.recorder not in {i.node_name for i in
                                                self.get_subscriptions_info_by_topic(topic)}]

    def _sample(self) -> None:
        now = self._now()
        if self.t0 is None:
            # start once the graph listens and its nodes are active (StartRule), then
            # settle_s more: DDS matching between the other nodes can lag what we see
            if now >= self._next_poll:      # ask the graph ten times a second
                self._next_poll = now + 0.1
                self._poll_states()
            count = self.pub.get_subscription_count()
            said = (count, self._states, self._recorder_says, self._unrecorded)
            if not self.start.ready(now, *said):
                missing = self.start.missing(*said)
                if missing:
                    self.get_logger().info(f'waiting for {", ".join(missing)}',
                                           throttle_duration_sec=2.0)
                return
            for cli, _fut in list(self._state_clients.values()) + (
                    [self._recorder_client] if self._recorder_client else []):
                self.destroy_client(cli)
            self._state_clients, self._recorder_client = {}, None
            self.t0 = now
            self.get_logger().info(f'sampling at {self.rate_hz:g} Hz')
        t = now - self.t0
        # a late timer fires the missed tick right before the next one: two samples a
        # millisecond apart make the observer's difference quotients noisy, so a tick
        # within half a period of the last sample is skipped
        if self._last_t is not None and t - self._last_t < 0.5 / self.rate_hz:
            self.stats['skipped'] += 1
            return
        if self.duration_s > 0.0 and t >= self.duration_s:
            self.done = True
            return
        if self.watchdog.expired(now) and self.stats['commands'] > 0:
            if not self._safe:
                self.get_logger().warning(
                    f'no valid command for {self.watchdog.timeout_s:g} s: '
                    f'writing safe_output = {self.safe_output:g}')
            self.device.write(self.safe_output)
            self.echo.safe()
            self._safe = True
            self.stats['safe_ticks'] += 1
        x1, x2 = self.device.read()
        if not (math.isfinite(x1) and math.isfinite(x2)):
            # a node never publishes NaN: skip the sample, say so
            self.get_logger().error(f'device read non-finite state ({x1!r}, {x2!r}); '
                                    'sample not published',
                                    throttle_duration_sec=1.0)
            return
        wall = time.time()
        echo = self.echo.sampled(t, wall)
        if echo is not None:     # the interval that ends here, before its next state
            self.pub_timing.publish(_array(TIMING_LABEL, echo))
        self.gate.sampled(t)
        self._last_t = t
        self.pub.publish(_array(STATE_LABEL, [t, float(x1), float(x2)]))
        self.stats['samples'] += 1

    def _on_command(self, msg: Float64MultiArray) -> None:
        v, why = self.gate.check(msg.data)
        if v is None:
            self.stats['refused'] += 1
            self.get_logger().warning(f'command refused: {why}', throttle_duration_sec=1.0)
            return
        self.device.write(v)
        self.echo.command(float(msg.data[0]), time.time())
        self.watchdog.fed(self._now())
        self._safe = False
        self.stats['commands'] += 1

    def shutdown(self) -> None:
        """Leave the actuator on the safe output and close the device."""
        try:
            self.device.write(self.safe_output)
        finally:
            self.device.close()


def main(argv=None) -> int:
    """Run the driver until Ctrl-C, SIGTERM or ``duration_s``."""
    rclpy.init(args=argv)
    try:
        node = HardwareDriver()
    except ValueError as exc:
        print(f'hardware_driver: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
        # let the last command come back and be recorded
        end = time.monotonic() + 0.3
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        print(f'hardware_driver: {node.stats}', file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
