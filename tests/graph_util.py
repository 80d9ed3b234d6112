"""Helpers of the node-graph tests: run scripts/run_loop.sh or single nodes in their own
processes, always clean them up, read the results back.

Every process started here is killed on the way out, even when the test fails or times
out: run_loop.sh is stopped with SIGINT (it stops its nodes in order), and whatever of
its process tree is still alive after that is killed.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import psutil

import rosgraph

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUN_LOOP = ROOT / 'scripts' / 'run_loop.sh'
CONFIG = ROOT / 'config'
PREFIX = ROOT / 'ros2_ws' / 'install' / 'ndsmc' / 'lib' / 'ndsmc'
PARAM_FILES = [CONFIG / f'{n}.yaml' for n in ('common', 'plant_sim', 'neural_observer',
                                              'controller')]


def _tree(proc: subprocess.Popen) -> List[psutil.Process]:
    try:
        p = psutil.Process(proc.pid)
        return [p] + p.children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def stop_tree(proc: subprocess.Popen, grace: float = 20.0) -> None:
    """SIGINT proc, wait ``grace`` s, then kill every process of its tree."""
    tree = _tree(proc)
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGINT)
            proc.wait(grace)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    for p in tree:
        try:
            if p.is_running():
                p.kill()
        except psutil.NoSuchProcess:
            pass
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        pass


class Spawned:
    """Context manager: a process started with its own stdout/stderr log files."""

    def __init__(self, cmd: Sequence[str], env: Dict[str, str], log_dir: pathlib.Path,
                 name: str):
        self.cmd = [str(c) for c in cmd]
        self.env = env
        log_dir.mkdir(parents=True, exist_ok=True)
        self.out_path = log_dir / f'{name}.out'
        self.err_path = log_dir / f'{name}.err'
        self.proc: Optional[subprocess.Popen] = None

    def __enter__(self) -> 'Spawned':
        self._out = open(self.out_path, 'w')
        self._err = open(self.err_path, 'w')
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=self._out,
                                     stderr=self._err, cwd=str(ROOT))
        return self

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout)

    def stop(self, grace: float = 20.0) -> Optional[int]:
        stop_tree(self.proc, grace)
        return self.proc.returncode

    @property
    def stdout(self) -> str:
        self._out.flush()
        return self.out_path.read_text()

    @property
    def stderr(self) -> str:
        self._err.flush()
        return self.err_path.read_text()

    def __exit__(self, *exc):
        self.stop()
        self._out.close()
        self._err.close()


def run_loop(did: int, bags: pathlib.Path, bag: str, *args: str, timeout: float = 240,
             extra_env: Optional[Dict[str, str]] = None) -> subprocess.CompletedProcess:
    """Run scripts/run_loop.sh to the end on domain ``did``; return its result."""
    env = rosgraph.ros_env(did, **(extra_env or {}))
    cmd = ['bash', str(RUN_LOOP), '--domain-id', str(did), '--bags-dir', str(bags),
           '--bag', bag, *args]
    with Spawned(cmd, env, bags / f'{bag}.test', 'run_loop') as sp:
        try:
            rc = sp.wait(timeout)
        except subprocess.TimeoutExpired:
            sp.stop()
            raise AssertionError(f'run_loop.sh did not finish in {timeout} s:\n'
                                 f'{sp.stdout[-3000:]}\n{sp.stderr[-3000:]}')
        return subprocess.CompletedProcess(cmd, rc, sp.stdout, sp.stderr)


def node_cmd(exe: str, *ros_args: str, params=True) -> List[str]:
    """The command line of an installed node with the config files."""
    cmd = [str(PREFIX / exe), '--ros-args']
    if params:
        cmd += ['--params-file', str(CONFIG / 'common.yaml'),
                '--params-file', str(CONFIG / f'{exe}.yaml')]
    return cmd + list(ros_args)


def metrics(bag_dir: pathlib.Path) -> dict:
    return json.loads((bag_dir / 'metrics.json').read_text())


def read_signals(bag_dir: pathlib.Path) -> Dict[str, np.ndarray]:
    """The per-step signals of a recorded run, through the analysis package's reader."""
    from ndsmc_analysis.signals import read_run
    return read_run(bag_dir).signals


def assert_converged(bag_dir: pathlib.Path, median_max: float = 0.01,
                     peak_max: float = 0.1) -> None:
    """A wall-clock run converged: over the tail (t >= T/2) the median of |y| is at most
    ``median_max`` and its peak at most ``peak_max``.

    Real-time runs share two noisy cores with everything else; a load spike of a few
    hundred ms (deadline misses, a held command) kicks the output up for a moment and
    the loop pulls it back. The median says it converged, the peak that it stayed
    bounded; the exact thresholds of metrics.md are asserted on the lockstep runs.
    """
    s = read_signals(bag_dir)
    t, y = np.asarray(s['t']), np.abs(np.asarray(s['x1']))
    tail = t >= t[0] + (t[-1] - t[0]) / 2
    m = metrics(bag_dir)
    info = {k: m.get(k) for k in ('y_tail_max', 'deadline_misses', 'loop_latency_ms_p99',
                                  'period_jitter_ms_p99', 'samples')}
    assert np.median(y[tail]) <= median_max, (float(np.median(y[tail])), info)
    assert y[tail].max() <= peak_max, (float(y[tail].max()), info)
    assert np.all(np.isfinite(np.asarray(s['v'])))


def offline_samples(mode: str, out: pathlib.Path, duration: float = 10.0
                    ) -> Dict[str, np.ndarray]:
    """``ndsmc-sim`` with the config/ parameter files: its samples.csv as columns."""
    cmd = ['ndsmc-sim', '--mode', mode, '--params', *map(str, PARAM_FILES),
           '--duration', str(duration), '--out', str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120)
    path = out / 'samples.csv'
    if not path.exists():
        path = out / mode / 'samples.csv'
    data = np.genfromtxt(path, delimiter=',', names=True)
    return {name: np.asarray(data[name], dtype=float) for name in data.dtype.names}


class Listener:
    """A rclpy node in this (test) process that records the data topics.

    Used by the tests of single nodes; spinning happens in ``spin_for``.
    """

    TOPICS = ('/plant/state', '/plant/uncertainty', '/plant/timing', '/observer/estimate',
              '/observer/weights', '/controller/command', '/controller/internals')

    def __init__(self, did: int, name: str = 'test_listener', topics=None):
        import rclpy
        from rclpy.qos import QoSProfile
        from std_msgs.msg import Float64MultiArray
        from rclpy.signals import SignalHandlerOptions
        self.rclpy = rclpy
        self.name = name
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=did,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.qos = QoSProfile(depth=100)
        self.got: Dict[str, List[list]] = {t: [] for t in self.TOPICS}
        for t in (topics or self.TOPICS):
            self.node.create_subscription(
                Float64MultiArray, t, lambda m, t=t: self.got[t].append(list(m.data)),
                self.qos)
        self.pubs = {}

    def publisher(self, topic: str):
        from std_msgs.msg import Float64MultiArray
        if topic not in self.pubs:
            self.pubs[topic] = self.node.create_publisher(Float64MultiArray, topic, self.qos)
        return self.pubs[topic]

    def spin_for(self, seconds: float, until=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
            if until is not None and until():
                return True
        return until is None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
