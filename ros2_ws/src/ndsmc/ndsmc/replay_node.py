"""``replay``: publish a bag's messages raw with their recorded timing, like ``ros2 bag play``.

Usage::

    replay BAG [--rate R] [--loop] [--start-offset S] [--topics T ...] [--exclude REGEX]
               [--remap FROM:=TO ...] [--clock [HZ]] [--delay S]
               [--wait-for-subscribers [N]] [--start-paused] [--playback-duration S]
               [--disable-keyboard-controls] [--ros-args ...]

Messages are published in log-time order as the recorded serialized bytes (no
deserialization), message i at ``start + (log_time_i - first) / rate`` on the steady
clock. Each topic's publisher takes the reliability, durability and (keep-last) depth
of the first offered QoS profile in the bag, as keep-last with depth 1000 (DDS
discovery reports history 'unknown' and depth 0; a deep writer queue keeps the bursts
of a bag's log times from overwriting unacknowledged samples). With
``--clock`` it publishes ``/clock`` with the playback time (the log time of the bag,
which is sim time for a lockstep recording): once before every message whose log time
is newer than the last published clock, and at HZ (default 100) while it waits; a
recorded ``/clock`` topic is then not replayed. It exits when done, unless ``--loop``.

The controls of ``ros2 bag play``: std_srvs/Trigger services ``~/pause``, ``~/resume``,
``~/toggle_paused``, ``~/play_next`` (one message while paused) and ``~/is_paused``;
the live parameters ``rate`` and ``seek`` (set it to S: seek to S seconds after the bag
start); in a terminal the keys space (pause/resume), right arrow (play next) and up/down
arrows (rate x/÷ 1.1). The decisions are ``ndsmc_bag.playback``'s; this is the adapter.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re
import select
import signal
import sys
import time

from ndsmc_bag import playback
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

REPLAY_DEPTH = 1000
#: Longest wait between two looks at the controls (services, parameters, keys), s.
POLL_S = 0.05
_REL = {'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DUR = {'transient_local': DurabilityPolicy.TRANSIENT_LOCAL,
        'volatile': DurabilityPolicy.VOLATILE}


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='replay', description='Play back an ndsmc rosbag2 bag.')
    ap.add_argument('bag', type=Path, help='bag directory (metadata.yaml and .mcap parts)')
    ap.add_argument('--rate', type=float, default=1.0, help='playback rate factor (> 0)')
    ap.add_argument('--loop', action='store_true', help='play again from the start, forever')
    ap.add_argument('--start-offset', type=float, default=0.0,
                    help='skip the first S seconds of the bag')
    ap.add_argument('--topics', nargs='+', default=None, help='play only these topics')
    ap.add_argument('--exclude', default=None, help='do not play topics matching REGEX')
    ap.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                    help='publish topic FROM under the name TO')
    ap.add_argument('--clock', nargs='?', type=float, const=100.0, default=None, metavar='HZ',
                    help='publish /clock with the playback time (default 100 Hz while idle)')
    ap.add_argument('--delay', type=float, default=0.0,
                    help='wait S seconds after creating the publishers before playing')
    ap.add_argument('--wait-for-subscribers', nargs='?', type=int, const=1, default=0,
                    metavar='N', help='before playing, wait (up to 30 s) until every '
                    'publisher has N matched subscriptions')
    ap.add_argument('--start-paused', action='store_true',
                    help='start paused (resume with the service, the key or the parameter)')
    ap.add_argument('--playback-duration', type=float, default=None, metavar='S',
                    help='play at most S seconds of the bag (from --start-offset)')
    ap.add_argument('--disable-keyboard-controls', action='store_true',
                    help='do not read the keys of the terminal (space, arrows)')
    a = ap.parse_args(argv)
    try:
        playback.check_rate(a.rate)
    except ValueError as err:
        ap.error(f'--{err}')
    if a.playback_duration is not None and not (math.isfinite(a.playback_duration)
                                                and a.playback_duration >= 0):
        ap.error(f'--playback-duration must be finite and >= 0 s, got {a.playback_duration}')
    if a.start_offset < 0:
        ap.error(f'--start-offset must be >= 0, got {a.start_offset}')
    if a.clock is not None and a.clock <= 0:
        ap.error(f'--clock frequency must be > 0, got {a.clock}')
    remap = {}
    for item in a.remap:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            ap.error(f'--remap takes FROM:=TO, got {item!r}')
        remap[src] = dst
    a.remap = remap
    return a


def split_ros_args(argv):
    """(replay's own arguments, the ``--ros-args ... [--]`` sections) of a command line."""
    ours, ros, inside = [], [], False
    for arg in argv[1:]:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            ours.append(arg)
    return ours, ros


def publisher_qos(profiles) -> QoSProfile:
    """Return the QoS of a replay publisher from the bag's offered profiles (first one)."""
    if not profiles:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPLAY_DEPTH)
    q = profiles[0]
    rel = getattr(q.reliability, 'name', str(q.reliability)).lower()
    dur = getattr(q.durability, 'name', str(q.durability)).lower()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(REPLAY_DEPTH, int(q.depth or 0)),
                      reliability=_REL.get(rel, ReliabilityPolicy.RELIABLE),
                      durability=_DUR.get(dur, DurabilityPolicy.VOLATILE))


def _import(msgtype: str):
    pkg, sub, name = msgtype.split('/')
    return getattr(__import__(f'{pkg}.{sub}', fromlist=[name]), name)


class Keys:
    """The keys typed in the terminal replay runs in, read without blocking.

    The terminal is put in cbreak mode (keys arrive one by one, unechoed) and restored by
    :meth:`close`.
    """

    def __init__(self, fd: int):
        import termios
        import tty
        self.fd = fd
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)

    @classmethod
    def of_stdin(cls):
        """Return the keys of stdin if it is the terminal of a foreground process, else None.

        (A background job that changed its terminal's mode would be stopped by SIGTTOU.)
        """
        try:
            fd = sys.stdin.fileno()
            if not os.isatty(fd) or os.tcgetpgrp(fd) != os.getpgrp():
                return None
        except (AttributeError, ValueError, OSError):
            return None
        return cls(fd)

    def read(self) -> bytes:
        data = b''
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            data += chunk
        return data

    def close(self) -> None:
        import termios
        termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)


class Player:
    """Publishers of one bag and the playback loop."""

    def __init__(self, node, args, reader, keys=None):
        self.node = node
        self.args = args
        self.reader = reader
        exclude = re.compile(args.exclude) if args.exclude else None
        conns = [c for c in reader.connections
                 if (args.topics is None or c.topic in args.topics)
                 and not (exclude and exclude.search(c.topic))
                 and not (args.clock is not None and c.topic == '/clock')]
        if args.topics:
            missing = sorted(set(args.topics) - {c.topic for c in reader.connections})
            if missing:
                raise ValueError(f'replay: topics not in {args.bag}: {missing}')
        self.connections = conns
        self.pubs = {}
        for c in conns:
            if c.id in self.pubs:
                continue
            try:
                cls = _import(c.msgtype)
            except (ImportError, AttributeError, ValueError):
                node.get_logger().warn(f'skipping {c.topic}: type {c.msgtype} not importable')
                continue
            name = args.remap.get(c.topic, c.topic)
            self.pubs[c.id] = node.create_publisher(
                cls, name, publisher_qos(c.ext.offered_qos_profiles))
        self.clock_pub = None
        if args.clock is not None:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(
                Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.published = 0
        self.stop = False
        self.timeline = None
        self.last_clock = None       # the last /clock published (ns) and when (steady s)
        self.clock_wall = 0.0
        self.keys = keys
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self._controls()

    def wait_for_subscribers(self, n: int, timeout: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout
        pubs = list(self.pubs.values())
        while time.monotonic() < deadline and not self.stop:
            if all(p.get_subscription_count() >= n for p in pubs):
                return True
            time.sleep(0.05)
        return False

    def _publish_clock(self, ns: int) -> None:
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    # ---------------------------------------------------------------- controls

    def _controls(self) -> None:
        """Create the services and live parameters of ``ros2 bag play``'s controls."""
        from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
        from std_srvs.srv import Trigger
        node = self.node

        def trigger(name, act):
            def serve(_req, res):
                res.success, res.message = act(time.monotonic())
                return res
            node.create_service(Trigger, f'~/{name}', serve)

        # Served while playing only (the executor spins in _wait): self.timeline exists.
        trigger('pause', lambda now: (self.timeline.pause(now), 'paused'))
        trigger('resume', lambda now: (self.timeline.resume(now), 'playing'))
        trigger('toggle_paused', lambda now: (
            True, 'paused' if self.timeline.toggle_paused(now) else 'playing'))
        trigger('play_next', lambda now: (
            self.timeline.play_next(),
            'one more message' if self.timeline.paused else 'not paused'))
        trigger('is_paused', lambda now: (
            self.timeline.paused, 'paused' if self.timeline.paused else 'playing'))

        def on_set(params):
            try:
                changes = [(p.name, self._check(p.name, p.value)) for p in params]
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
            now = time.monotonic()
            for name, value in changes:
                if name == 'rate' and self.timeline is None:
                    self.args.rate = value
                elif name == 'rate':
                    self.timeline.set_rate(value, now)
                elif name == 'seek' and value is not None:
                    self.timeline.seek(value, now)
                    self.last_clock = None       # /clock jumps with the seek
            return SetParametersResult(successful=True)

        node.add_on_set_parameters_callback(on_set)
        node.declare_parameter('rate', float(self.args.rate), ParameterDescriptor(
            description='playback rate factor (> 0); set it to change the rate while playing'))
        node.declare_parameter('seek', -1.0, ParameterDescriptor(
            description='set it to S to seek to S seconds after the bag start '
            '(within the played part); -1 at start'))

    def _check(self, name, value):
        """Return the value a ``rate`` or ``seek`` change applies, or raise ValueError."""
        if name == 'rate':
            return playback.check_rate(value)
        if name != 'seek':
            return value
        if self.timeline is None:
            if value != -1.0:
                raise ValueError(f'seek: {value!r} at start; use --start-offset')
            return None
        try:
            return playback.seek_target(value, self.reader.start_time, self.timeline)
        except ValueError as err:
            raise ValueError(f'seek: {err}') from None

    def _key(self, now: float) -> None:
        for key in playback.split_keys(self.keys.read()):
            name = playback.KEYS.get(key)
            if name in ('faster', 'slower'):
                step = playback.RATE_STEP if name == 'faster' else 1 / playback.RATE_STEP
                self.node.set_parameters([Parameter('rate', value=self.timeline.rate * step)])
            elif name is not None:
                playback.apply_key(self.timeline, key, now)
            if name is not None:
                self.node.get_logger().info(
                    f'{name}: {"paused" if self.timeline.paused else "playing"}, '
                    f'rate {self.timeline.rate:.3g}')

    # ---------------------------------------------------------------- playing

    def _wait(self, left) -> None:
        """Serve the controls for at most ``left`` s (a poll while paused).

        With ``--clock``, /clock goes out at its rate meanwhile: the position, never past
        the message waited for (due ``left`` s from now) nor back (but after a seek).
        """
        start = time.monotonic()
        due = (None if left is None
               else self.timeline.position(start) + int(left * self.timeline.rate * 1e9))
        step = POLL_S if self.clock_pub is None else min(POLL_S, 1.0 / self.args.clock)
        self.executor.spin_once(timeout_sec=step if left is None else min(left, step))
        now = time.monotonic()
        if self.keys is not None:
            self._key(now)
        if self.clock_pub is not None and now - self.clock_wall >= 1.0 / self.args.clock:
            ns = self.timeline.position(now)
            ns = ns if due is None else min(ns, due)
            if self.last_clock is None or ns >= self.last_clock:
                self._publish_clock(ns)
                self.last_clock, self.clock_wall = ns, now

    def _publish(self, raw, log_ns: int) -> None:
        conn, data = raw
        if self.clock_pub is not None and (self.last_clock is None or log_ns > self.last_clock):
            self._publish_clock(log_ns)
            self.last_clock, self.clock_wall = log_ns, time.monotonic()
        self.pubs[conn.id].publish(bytes(data))
        self.published += 1

    def _messages(self, start_ns: int):
        for conn, log_ns, raw in self.reader.messages(connections=self.connections,
                                                      start=start_ns):
            if conn.id in self.pubs:
                yield log_ns, (conn, raw)

    def play_once(self) -> None:
        """Play the bag (from ``--start-offset``) once, under the controls."""
        first = self.reader.start_time + int(self.args.start_offset * 1e9)
        now = time.monotonic()
        paused = self.args.start_paused if self.timeline is None else self.timeline.paused
        rate = self.args.rate if self.timeline is None else self.timeline.rate
        self.timeline = playback.Timeline(
            first, max(first, self.reader.end_time), now, rate=rate, paused=paused,
            duration_s=self.args.playback_duration)
        self.last_clock = None
        playback.play(self._messages, self.timeline, time.monotonic, self._wait,
                      self._publish, lambda: self.stop)

    def finish(self, timeout: float = 5.0) -> None:
        """Wait until reliable subscribers acknowledged everything published."""
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=timeout))


def main(args=None):
    argv = list(args if args is not None else sys.argv)
    # Only the --ros-args part goes to rcl: it would take a bare FROM:=TO (our --remap
    # values) for a deprecated remap rule of the node and swallow it.
    ours, ros = split_ros_args(argv)
    rclpy.init(args=[argv[0], *ros], signal_handler_options=SignalHandlerOptions.NO)
    try:
        a = parse_args(ours)
    except SystemExit as exc:
        rclpy.try_shutdown()
        return exc.code
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    node = rclpy.create_node('replay')
    code = 0
    player = None
    keys = None
    try:
        with Reader(a.bag) as reader:
            if not a.disable_keyboard_controls:
                keys = Keys.of_stdin()
            player = Player(node, a, reader, keys)

            def on_signal(_signum, _frame):
                player.stop = True

            signal.signal(signal.SIGINT, on_signal)
            signal.signal(signal.SIGTERM, on_signal)
            if a.wait_for_subscribers and not player.wait_for_subscribers(
                    a.wait_for_subscribers):
                node.get_logger().warn('not every publisher has its subscribers; playing')
            if a.delay > 0:
                time.sleep(a.delay)
            node.get_logger().info(
                f'playing {a.bag} ({len(player.pubs)} topics, rate {a.rate:g}'
                f'{", loop" if a.loop else ""}{", paused" if a.start_paused else ""}'
                f'{", keys: space pause/resume, right next, up/down rate" if keys else ""})')
            while True:
                player.play_once()
                if not a.loop or player.stop:
                    break
            player.finish()
            print(f'replay: published {player.published} messages', flush=True)
    except (ReaderError, ValueError, FileNotFoundError) as err:
        print(f'replay: {err}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if keys is not None:
            keys.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
