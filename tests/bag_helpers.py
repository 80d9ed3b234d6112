"""Process helpers of the bag tests: start node executables, stop them, always clean up."""

from __future__ import annotations

import collections
import os
import pathlib
import signal
import subprocess
import sys
import time

import rosgraph

ROOT = pathlib.Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'ros2_ws' / 'install'


def exe(name: str) -> str:
    """Path of a node executable of the ndsmc package (what `ros2 run ndsmc name` runs)."""
    path = INSTALL / 'ndsmc' / 'lib' / 'ndsmc' / name
    if not path.exists():
        raise FileNotFoundError(f'{path}: build first (scripts/build.sh)')
    return str(path)


class Procs:
    """Started processes of one test; ``close()`` kills whatever is still running."""

    def __init__(self, did: int, logdir: pathlib.Path):
        self.did = did
        self.logdir = pathlib.Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        self.procs = []

    def start(self, name: str, argv, **env) -> subprocess.Popen:
        out = open(self.logdir / f'{name}.log', 'w')
        proc = subprocess.Popen([str(a) for a in argv], stdout=out, stderr=subprocess.STDOUT,
                                env=rosgraph.ros_env(self.did, **env), cwd=ROOT,
                                start_new_session=True)
        proc.log_path = self.logdir / f'{name}.log'
        proc.name = name
        self.procs.append(proc)
        return proc

    def python(self, name: str, script, *args, **env) -> subprocess.Popen:
        return self.start(name, [sys.executable, str(script), *args], **env)

    def log(self, proc) -> str:
        return proc.log_path.read_text()

    def wait_log(self, proc, text: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log(proc):
                return
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{proc.name}: no {text!r} within {timeout} s; log:\n'
                             f'{self.log(proc)}')

    def stop(self, proc, sig=signal.SIGINT, timeout: float = 20.0) -> int:
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
            raise AssertionError(f'{proc.name} ignored {sig!r}; log:\n{self.log(proc)}')

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(5)


def rosbags_counts(bag) -> collections.Counter:
    """Messages per topic read with rosbags' rosbag2 reader (metadata.yaml + MCAP)."""
    from rosbags.rosbag2 import Reader
    counts = collections.Counter()
    with Reader(bag) as reader:
        for conn, _t, _raw in reader.messages():
            counts[conn.topic] += 1
    return counts


def rosbags_stamps(bag, topic: str) -> list:
    """Element 0 (t) of every message of a Float64MultiArray topic, by rosbags."""
    return [t for _log_ns, t in rosbags_logged_stamps(bag, topic)]


def rosbags_logged_stamps(bag, topic: str) -> list:
    """(log time in ns after the bag start, element 0) of every message of a
    Float64MultiArray topic in log-time order, by rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, log_ns, raw in reader.messages(connections=conns):
            out.append((log_ns - reader.start_time,
                        float(store.deserialize_cdr(raw, conn.msgtype).data[0])))
    return out


def rosbags_rows(bag, topic: str) -> list:
    """Every message's data of a Float64MultiArray topic, in log-time order, by rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _t, raw in reader.messages(connections=conns):
            out.append([float(x) for x in store.deserialize_cdr(raw, conn.msgtype).data])
    return out


def mcap_counts(bag, files=None) -> collections.Counter:
    """Messages per topic decoded with mcap + mcap-ros2-support, file by file (no rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = pathlib.Path(bag)
    if files is None:
        import yaml
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        files = meta['rosbag2_bagfile_information']['relative_file_paths']
    counts = collections.Counter()
    for name in files:
        with open(bag / name, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _s, channel, _m, _obj in reader.iter_decoded_messages():
                counts[channel.topic] += 1
    return counts
