"""``recorder``: record the graph into a split rosbag2 MCAP bag, like ``ros2 bag record -a``.

Raw (serialized CDR) subscriptions, no deserialization. Bag layout, rotation, timestamps
and the per-topic count/gap report are described in docs/bags.md; the file writing is
``ndsmc_bag.bagmeta`` (no ROS there).

Parameters: ``ndsmc_core.params.RECORDER_SPECS`` (output, topics, regex, exclude,
include_hidden, custom_data, params_files, rotate_s, discovery_s, period_s, depth,
start_paused), declared read-only with descriptors generated from the specs and
validated by the core (``params.node_settings('recorder', ...)``); the table of
docs/nodes.md lists them with their rules. A bad value, an unknown name meant for the
recorder or a ``qos_overrides.*`` parameter is refused with a message naming the
parameter, the value and the rule, and the recorder exits 2 before creating the bag.

Services (std_srvs/srv/Trigger, as rosbag2's recorder): ``~/pause``, ``~/resume``,
``~/is_paused`` (success = paused), ``~/split_bagfile`` (finish the open part now), and
``~/is_ready``: success once every publisher in the graph of every selected topic is
matched by the recorder's subscription (DDS matching, not just the graph), so a plant
can wait for it before its first step.
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import time
from typing import Dict, Optional

from ndsmc import params_ros
from ndsmc.executor import make_executor, spin_step
from ndsmc_bag import bagmeta
from ndsmc_core import __version__ as NDSMC_VERSION
from ndsmc_core import params
from ndsmc_core import topics as topic_contract
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_srvs.srv import Trigger


NODE_NAME = params.RECORDER


def _duration_dict(d) -> dict:
    ns = int(d.nanoseconds)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_dict(q) -> dict:
    """Return an rclpy QoSProfile as a rosbag2 v9 offered_qos_profiles entry."""
    return {
        'history': q.history.name.lower(),
        'depth': int(q.depth),
        'reliability': q.reliability.name.lower(),
        'durability': q.durability.name.lower(),
        'deadline': _duration_dict(q.deadline),
        'lifespan': _duration_dict(q.lifespan),
        'liveliness': q.liveliness.name.lower(),
        'liveliness_lease_duration': _duration_dict(q.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions),
    }


def git_sha(paths) -> Optional[str]:
    """Return HEAD of the git checkout holding the first of ``paths``, '+dirty' if so.

    Outside a checkout (a container image): ``$NDSMC_GIT_SHA``, else None.
    """
    for p in paths:
        p = Path(p)
        d = p if p.is_dir() else p.parent
        if not d.exists():
            continue
        try:
            sha = subprocess.run(['git', '-C', str(d), 'rev-parse', 'HEAD'], capture_output=True,
                                 text=True, timeout=5, check=True).stdout.strip()
            dirty = subprocess.run(['git', '-C', str(d), 'status', '--porcelain', '-uno'],
                                   capture_output=True, text=True, timeout=5).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            continue
        return sha + ('+dirty' if dirty else '')
    # an image has no checkout: docker/build.sh bakes the commit in as NDSMC_GIT_SHA
    return os.environ.get('NDSMC_GIT_SHA') or None


class _Topic:
    """A recorded topic: its subscription, bag entry and gap tracker."""

    def __init__(self, name, msgtype, msgdef, digest, tracker):
        self.name = name
        self.msgtype = msgtype
        self.msgdef = msgdef
        self.entry = bagmeta.TopicEntry(name, msgtype, digest, [])
        self.tracker = tracker
        self.sub = None
        self.qos_frozen = False
        self.matched = 0
        self.reliability = None
        self.durability = None


class Recorder(Node):
    """Records the selected topics raw into a split MCAP bag (see module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        # The settings are specs (ndsmc_core.params.RECORDER_SPECS): declared read-only
        # with their rules, validated by the core; a bad one is refused by name.
        st, origin = params_ros.declare_settings(self, NODE_NAME)
        self.settings = st
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y_%m_%d-%H_%M_%S')
        self.output = Path(st.output or f'bags/rosbag2_{stamp}')
        self.topic_list = list(st.topics)
        self.regex = re.compile(st.regex) if st.regex else None
        self.exclude = re.compile(st.exclude) if st.exclude else None
        self.include_hidden = st.include_hidden
        self.rotate_s = st.rotate_s
        self.discovery_s = st.discovery_s
        self.period_s = st.period_s
        self.depth = st.depth
        self.paused = st.start_paused
        self.skipped_paused = 0
        if self.output.exists():
            raise params_ros.ConfigError(
                f"{origin('output')}: parameter 'output' = "
                f"'{self.output}' is refused: it exists already, not overwriting "
                '(rule: a path that does not exist yet, or empty)')
        self.custom_data = self._custom_data(list(st.custom_data), list(st.params_files))

        from rosbags.typesys import Stores, get_typestore
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.topics: Dict[str, _Topic] = {}
        self.warned: set = set()
        self.finished: list = []
        self.part: Optional[bagmeta.PartWriter] = None
        self.part_index = 0
        self.output.mkdir(parents=True)
        self.bag_name = self.output.name
        self._open_part()
        self.received = 0

        # The contract's topics first, before discovery, so their first messages are kept.
        for name in topic_contract.LAYOUTS:
            if self._selected(name):
                self._subscribe(name, bagmeta.FLOAT64_MULTIARRAY)
        self.discover()
        self.create_service(Trigger, '~/pause', self._srv_pause)
        self.create_service(Trigger, '~/resume', self._srv_resume)
        self.create_service(Trigger, '~/is_paused', self._srv_is_paused)
        self.create_service(Trigger, '~/split_bagfile', self._srv_split)
        self.create_service(Trigger, '~/is_ready', self._srv_is_ready)
        clock = 'sim' if self.get_parameter('use_sim_time').value else 'system'
        self.get_logger().info(
            f'{"paused, " if self.paused else ""}recording into {self.output} '
            f'(rotate every {self.rotate_s:g} s, {clock} time)')

    # ------------------------------------------------------------------ set-up
    def _custom_data(self, pairs, params_files) -> Dict[str, str]:
        data: Dict[str, str] = {}
        for item in pairs:     # validated by the spec: key=value with a key
            key, _sep, value = item.partition('=')
            data[key.strip()] = value.strip()
        names = bagmeta.stored_file_names(params_files)   # never absolute paths
        for pf, name in zip(params_files, names):   # validated by the spec: readable files
            data[f'params:{name}'] = Path(pf).read_text(encoding='utf8')
        data['params_files'] = json.dumps(names)
        data['ndsmc_version'] = NDSMC_VERSION
        sha = git_sha([*params_files, os.getcwd(), Path(__file__).resolve().parent])
        if sha:
            data['git_sha'] = sha
        data['recorder.start_utc'] = datetime.datetime.now(datetime.timezone.utc).isoformat()
        data['recorder.host'] = socket.gethostname()
        data['recorder.ros_domain_id'] = os.environ.get('ROS_DOMAIN_ID', '0')
        data['recorder.use_sim_time'] = str(bool(self.get_parameter('use_sim_time').value))
        data['recorder.rotate_s'] = repr(self.rotate_s)
        data['recorder.log_time'] = ('node clock at receipt (sim time from /clock)'
                                     if self.get_parameter('use_sim_time').value
                                     else 'node clock at receipt (system time)')
        return data

    def _selected(self, name: str) -> bool:
        if not self.include_hidden and any(p.startswith('_') for p in name.split('/') if p):
            return False
        if self.exclude and self.exclude.search(name):
            return False
        if not self.topic_list and self.regex is None:
            return True
        return name in self.topic_list or bool(self.regex and self.regex.search(name))

    def _msgdef(self, msgtype: str):
        """(msgdef, RIHS01 hash) of a type, from rosbags' Jazzy type store or its .msg file."""
        if msgtype not in self.typestore.fielddefs:
            pkg, _, name = msgtype.split('/')
            for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
                msg = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.msg'
                if msg.is_file():
                    from rosbags.typesys import get_types_from_msg
                    try:
                        self.typestore.register(get_types_from_msg(msg.read_text(), msgtype))
                    except Exception as err:  # noqa: BLE001 - any parse failure: say so below
                        self.get_logger().warn(f'cannot parse {msg}: {err}')
                    break
        try:
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            return msgdef, self.typestore.hash_rihs01(msgtype)
        except Exception:  # noqa: BLE001 - unknown type: recorded without a definition
            return '', ''

    def _import_type(self, msgtype: str):
        pkg, sub, name = msgtype.split('/')
        mod = __import__(f'{pkg}.{sub}', fromlist=[name])
        return getattr(mod, name)

    def _publisher_qos(self, name):
        try:
            return [i.qos_profile for i in self.get_publishers_info_by_topic(name)]
        except Exception:  # noqa: BLE001 - topic vanished between calls
            return []

    def _wanted_qos(self, pubs):
        """rosbag2's adaptation: best effort if any publisher is; transient local if all are."""
        rel = ReliabilityPolicy.RELIABLE
        dur = DurabilityPolicy.VOLATILE
        if pubs:
            if any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in pubs):
                rel = ReliabilityPolicy.BEST_EFFORT
            if all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in pubs):
                dur = DurabilityPolicy.TRANSIENT_LOCAL
        return rel, dur

    def _subscribe(self, name: str, msgtype: str) -> None:
        topic = self.topics.get(name)
        if topic is None:
            try:
                cls = self._import_type(msgtype)
            except (ImportError, AttributeError, ValueError):
                if name not in self.warned:
                    self.warned.add(name)
                    self.get_logger().warn(f'not recording {name}: type {msgtype} not importable')
                return
            msgdef, digest = self._msgdef(msgtype)
            has_stamp = (name in topic_contract.LAYOUTS
                         or msgtype in (bagmeta.FLOAT64_MULTIARRAY, bagmeta.CLOCK))
            tracker = bagmeta.GapTracker(self.period_s, 'stamp' if has_stamp else 'receive')
            topic = _Topic(name, msgtype, msgdef, digest, tracker)
            topic.cls = cls
            self.topics[name] = topic
        pubs = self._publisher_qos(name)
        if pubs and not topic.qos_frozen:
            topic.entry.offered_qos_profiles = [qos_dict(q) for q in pubs]
        rel, dur = self._wanted_qos(pubs)
        if topic.sub is not None and (rel, dur) == (topic.reliability, topic.durability):
            return
        if topic.sub is not None:
            self.get_logger().info(f'{name}: re-subscribing as {rel.name}/{dur.name}')
            self.destroy_subscription(topic.sub)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                         reliability=rel, durability=dur)
        topic.reliability, topic.durability = rel, dur
        topic.sub = self.create_subscription(
            topic.cls, name, self._make_callback(topic), qos, raw=True)

    def _make_callback(self, topic: _Topic):
        clock = self.get_clock()
        stamp_of = bagmeta.stamp_of
        msgtype = topic.msgtype
        use_stamp = topic.tracker.source == 'stamp'

        def write(data) -> None:
            if self.paused:
                self.skipped_paused += 1
                return
            # Log time: the node clock when the recorder takes the message (system time,
            # or sim time under use_sim_time), as rosbag2. Not the DDS reception stamp:
            # with reliable retransmissions that is not monotonic in delivery order.
            now = clock.now().nanoseconds
            part = self.part
            if not part.has_topic(topic.name):
                if not topic.qos_frozen:
                    # Frozen at the first message: every part's channel record and
                    # metadata.yaml must carry the same profiles (readers match on them).
                    pubs = self._publisher_qos(topic.name)
                    if pubs:
                        topic.entry.offered_qos_profiles = [qos_dict(q) for q in pubs]
                    topic.qos_frozen = True
                part.add_topic(topic.entry, topic.msgdef)
            part.write(topic.name, now, data)
            topic.entry.message_count += 1
            self.received += 1
            t = stamp_of(msgtype, data) if use_stamp else None
            topic.tracker.update(t if t is not None else now * 1e-9)

        def on_message(data: bytes) -> None:
            write(data)
            # Take what else is queued on this subscription now: one executor wake-up
            # per burst instead of per message (the executor is the recorder's cost).
            sub = topic.sub
            for _ in range(self.depth):
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                write(taken[0])

        return on_message

    # ------------------------------------------------------------------ services
    def _srv_pause(self, _req, res):
        res.success, res.message = not self.paused, 'paused' if not self.paused else \
            'already paused'
        self.paused = True
        self.get_logger().info('paused')
        return res

    def _srv_resume(self, _req, res):
        res.success, res.message = self.paused, 'resumed' if self.paused else 'not paused'
        if self.paused:
            for t in self.topics.values():
                t.tracker.restart()
        self.paused = False
        self.get_logger().info('resumed')
        return res

    def _srv_is_paused(self, _req, res):
        res.success, res.message = self.paused, 'paused' if self.paused else 'recording'
        return res

    def unmatched(self) -> list:
        """Return the selected topics whose publishers in the graph are not all matched yet."""
        out = []
        for name, types in self.get_topic_names_and_types():
            if not self._selected(name) or len(types) != 1:
                continue
            topic = self.topics.get(name)
            try:
                n_pub = len(self.get_publishers_info_by_topic(name))
            except Exception:  # noqa: BLE001 - topic vanished between calls
                continue
            if n_pub and (topic is None or topic.sub is None
                          or topic.sub.get_publisher_count() < n_pub):
                out.append(name)
        return sorted(out)

    def _srv_is_ready(self, _req, res):
        self.discover()
        missing = self.unmatched()
        res.success = not missing
        res.message = 'every publisher matched' if not missing else (
            'not matched yet: ' + ', '.join(missing))
        return res

    def _srv_split(self, _req, res):
        before = self.part_index
        self.rotate()
        res.success = self.part_index != before
        res.message = (f'finished {bagmeta.part_name(self.bag_name, before)}' if res.success
                       else 'open part is empty; nothing to split')
        return res

    # ------------------------------------------------------------------ running
    def discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if not self._selected(name):
                continue
            if len(types) != 1:
                if name not in self.warned:
                    self.warned.add(name)
                    self.get_logger().warn(f'not recording {name}: several types {types}')
                continue
            self._subscribe(name, types[0])
        for name, topic in self.topics.items():
            count = topic.sub.get_publisher_count() if topic.sub is not None else 0
            if count != topic.matched:
                topic.matched = count
                self.get_logger().info(f'matched {name}: {count} publisher(s)')

    def _open_part(self) -> None:
        self.part = bagmeta.PartWriter(
            self.output, bagmeta.part_name(self.bag_name, self.part_index))
        self.part_opened = time.monotonic()

    def report(self) -> dict:
        return {name: t.tracker.report() for name, t in sorted(self.topics.items())}

    def _entries(self):
        return [t.entry for _, t in sorted(self.topics.items())]

    def _custom_with_report(self):
        custom = dict(self.custom_data)
        custom[bagmeta.REPORT_KEY] = json.dumps(self.report(), sort_keys=True)
        return custom

    def _write_metadata(self) -> None:
        custom = self._custom_with_report()
        report = json.loads(custom[bagmeta.REPORT_KEY])
        info = bagmeta.metadata_dict(self.finished, self._entries(), custom)
        # Counts of the finished parts only, so that metadata and files always agree.
        done = {}
        for name, t in self.topics.items():
            done[name] = t.entry.message_count - (self.part.counts.get(name, 0)
                                                  if self.part is not None else 0)
        for item in info['topics_with_message_count']:
            item['message_count'] = done[item['topic_metadata']['name']]
        bagmeta.write_metadata(self.output, info)
        tmp = self.output / (bagmeta.REPORT_FILE + '.tmp')
        tmp.write_text(json.dumps(report, indent=1, sort_keys=True))
        os.replace(tmp, self.output / bagmeta.REPORT_FILE)

    def rotate(self, final: bool = False) -> None:
        """Finish the open part, list it in metadata.yaml, and open the next (unless final)."""
        part = self.part
        if final and not part.message_count and self.finished:
            # Stopped right after a rotation: no empty trailing part.
            part.abort()
            part.path.unlink()
            self.part = None
            self._write_metadata()
            return
        if part.message_count or final or not self.finished:
            self.finished.append(part.close(self._entries(), self._custom_with_report()))
            self.part = None
            # List the finished part before the next one exists: a SIGKILL at any point
            # leaves at most one part (the open or the closing one) out of metadata.yaml.
            self._write_metadata()
            if not final:
                self.part_index += 1
                self._open_part()
        else:
            # Nothing arrived in this interval: keep the part open rather than make empty files.
            self.part_opened = time.monotonic()

    def tick(self) -> None:
        now = time.monotonic()
        if now >= self._next_discovery:
            self._next_discovery = now + self.discovery_s
            self.discover()
        if self.rotate_s > 0 and now - self.part_opened >= self.rotate_s:
            self.rotate()

    def close(self) -> None:
        self.rotate(final=True)

    def summary_lines(self):
        rep = self.report()
        yield f'recorded {sum(r["count"] for r in rep.values())} messages in {self.output}' + (
            f' ({self.skipped_paused} not written while paused)' if self.skipped_paused else '')
        for name, r in rep.items():
            gaps = '-' if r['missing'] is None else f'{r["gaps"]} gaps, {r["missing"]} missing'
            if r['late']:
                gaps += f', {r["late"]} late'
            rate = f'{r["rate_hz"]:.1f} Hz' if r['rate_hz'] else '-'
            yield f'  {name}: {r["count"]} messages, {rate}, {gaps} ({r["time_source"]} times)'


def main(args=None):
    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    extra = remove_ros_args(args if args is not None else sys.argv)[1:]
    if extra:
        print(f'recorder: unexpected arguments {extra}; use --ros-args -p name:=value',
              file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        node = Recorder()
    except (ValueError, InvalidParameterTypeException) as err:
        print(f'recorder: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    node._next_discovery = time.monotonic() + node.discovery_s
    # Every wait bounded (ndsmc.executor.spin_step); rclpy's own executor by this steady
    # timer, since its timed wait makes a timer and a wait set of its own each time.
    node.create_timer(0.1, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
    code = 0
    try:
        while stop['signal'] is None and rclpy.ok():
            spin_step(executor)
            node.tick()
        # Drain what is already queued, so messages published just before the stop are kept.
        deadline = time.monotonic() + 0.5
        last, quiet_since = node.received, time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < 0.1:
            executor.spin_once(timeout_sec=0.02)
            if node.received != last:
                last, quiet_since = node.received, time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:  # noqa: BLE001 - close the bag whatever went wrong, then fail
        node.get_logger().error(f'recorder failed: {err!r}')
        code = 1
    finally:
        node.close()
        for line in node.summary_lines():
            print(line, flush=True)
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
