"""``replay``: publish a bag's messages raw with their recorded timing, like ``ros2 bag play``.

Usage::

    replay BAG [--rate R] [--loop] [--start-offset S] [--topics T ...] [--exclude REGEX]
               [--remap FROM:=TO ...] [--clock [HZ]] [--delay S]
               [--wait-for-subscribers [N]] [--ros-args ...]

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
"""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

REPLAY_DEPTH = 1000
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
    a = ap.parse_args(argv)
    if a.rate <= 0:
        ap.error(f'--rate must be > 0, got {a.rate}')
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


class Player:
    """Publishers of one bag and the playback loop."""

    def __init__(self, node, args, reader):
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

    def _sleep_until(self, wall: float, bag_ns_at) -> None:
        """Sleep until steady time ``wall``, publishing /clock at its rate meanwhile."""
        while not self.stop:
            left = wall - time.monotonic()
            if left <= 0:
                return
            if self.clock_pub is not None:
                step = 1.0 / self.args.clock
                if left > step:
                    time.sleep(step)
                    self._publish_clock(bag_ns_at(time.monotonic()))
                    continue
            time.sleep(min(left, 0.05))

    def play_once(self) -> None:
        first = self.reader.start_time + int(self.args.start_offset * 1e9)
        rate = self.args.rate
        t0 = time.monotonic()
        last_clock = None

        def bag_ns_at(wall):
            return first + int((wall - t0) * rate * 1e9)

        for conn, log_ns, raw in self.reader.messages(connections=self.connections,
                                                      start=first):
            if self.stop:
                return
            pub = self.pubs.get(conn.id)
            if pub is None:
                continue
            self._sleep_until(t0 + (log_ns - first) / 1e9 / rate, bag_ns_at)
            if self.stop:
                return
            if self.clock_pub is not None and (last_clock is None or log_ns > last_clock):
                self._publish_clock(log_ns)
                last_clock = log_ns
            pub.publish(bytes(raw))
            self.published += 1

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
    try:
        with Reader(a.bag) as reader:
            player = Player(node, a, reader)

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
                f'{", loop" if a.loop else ""})')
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
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
