"""Helpers of the node-graph tests: run scripts/run_loop.sh or single nodes in their own
processes, always clean them up, read the results back.

Every process started here is killed on the way out, even when the test fails or times
out: run_loop.sh is stopped with SIGINT (it stops its nodes in order), and whatever of
its process tree is still alive after that is killed.
"""

from __future__ import annotations

import contextlib
import functools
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
import pytest

import rosgraph

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUN_LOOP = ROOT / 'scripts' / 'run_loop.sh'
CONFIG = ROOT / 'config'
PREFIX = ROOT / 'ros2_ws' / 'install' / 'ndsmc' / 'lib' / 'ndsmc'
PARAM_FILES = [CONFIG / f'{n}.yaml' for n in ('common', 'plant_sim', 'neural_observer',
                                              'controller')]
#: The paper's exact configuration, laid over PARAM_FILES (``run_loop.sh --params``).
PAPER = CONFIG / 'variants' / 'paper.yaml'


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


#: run_loop's arguments for a test that does not look at the figures: the analysis at the
#: end of the run draws none (a few seconds of CPU less per run).
NO_FIGURES = ('--figures', 'none')


def run_loop(did: int, bags: pathlib.Path, bag: str, *args: str, timeout: float = 240,
             extra_env: Optional[Dict[str, str]] = None,
             figures: bool = False) -> subprocess.CompletedProcess:
    """Run scripts/run_loop.sh to the end on domain ``did``; return its result.

    The analysis draws no figure unless ``figures`` (:data:`NO_FIGURES`).
    """
    env = rosgraph.ros_env(did, **(extra_env or {}))
    cmd = ['bash', str(RUN_LOOP), '--domain-id', str(did), '--bags-dir', str(bags),
           '--bag', bag, *(() if figures else NO_FIGURES), *args]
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


#: A real-time run in which more than this fraction of the periods missed their deadline
#: (ndsmc-analyze: ``deadline_misses`` over ``samples``) was not run at 100 Hz. The CI
#: machines are shared 2-core machines: runs there have had 71 %, 82 % and 87 % of
#: their periods late, while a run on a quiet machine has none to a few per cent, and
#: the runs that miss the convergence bounds on their own (the real weaknesses, kept
#: failing) had 1-10 %.
OVERLOADED_FRACTION = 0.5


# The reason of a real-time test's skip when every run was overloaded; tests/conftest.py
# counts these apart from the judged ones.
NOT_JUDGED = 'not judged'


class Overloaded(Exception):
    """A real-time run missed a convergence bound in a run that was not real time."""


def overloaded(bag_dir: pathlib.Path) -> Optional[str]:
    """Why the recorded run was not a real-time run (:data:`OVERLOADED_FRACTION`), or None."""
    m = metrics(bag_dir)
    misses, n = m.get('deadline_misses') or 0, m.get('samples') or 0
    if n and misses > OVERLOADED_FRACTION * n:
        return f'{misses} of {n} periods missed their deadline'
    return None


@contextlib.contextmanager
def judged_in_real_time(bag_dir: pathlib.Path):
    """Around the convergence assertions of a real-time run (and only those).

    A failed assertion stays a failure, unless the run was overloaded: then it is raised
    as :class:`Overloaded`, which :func:`real_time` answers with another run. Everything
    a test asserts outside this block (the wiring: what was logged, counted, published)
    is asserted in every run, overloaded or not.
    """
    try:
        yield
    except AssertionError as exc:
        why = overloaded(bag_dir)
        if why is None:
            raise
        raise Overloaded(f'{why}; then: {exc}') from exc


def real_time(attempts: int = 2):
    """Decorator of a test of a real-time run, whose convergence is judged in
    :func:`judged_in_real_time`.

    A run that missed because it was overloaded (:class:`Overloaded`) does not count: the
    test runs again (a fresh ``tmp_path`` sub-directory), up to ``attempts`` runs in all.
    If every run was overloaded, the test is reported as skipped with the figures of each
    run: the machine did not run the 100 Hz loop, so convergence in real time was not
    judged. That is the honest verdict there; it is not a pass. A run that was not
    overloaded is judged by the unchanged bounds, and a miss in it fails the test.
    """
    def decorate(test):
        @functools.wraps(test)
        def wrapper(*args, **kwargs):
            base = kwargs.get('tmp_path')
            why = []
            for k in range(attempts):
                if base is not None and k:
                    kwargs['tmp_path'] = base / f'rerun{k}'
                    kwargs['tmp_path'].mkdir()
                try:
                    return test(*args, **kwargs)
                except Overloaded as exc:
                    why.append(str(exc))
                    print(f'{test.__name__}: run {k + 1} overloaded: {exc}')
            pytest.skip(f'{NOT_JUDGED}: the machine did not run the 100 Hz loop in real '
                        f'time in any of {attempts} runs: ' + ' | '.join(why))
        wrapper.ndsmc_real_time = True      # the realtime tier (tests/conftest.py)
        return wrapper
    return decorate


def assert_converged(bag_dir: pathlib.Path, median_max: float = 0.01,
                     peak_max: float = 0.1) -> None:
    """A wall-clock run converged: over the tail (t >= T/2) the median of |y| is at most
    ``median_max`` and its peak at most ``peak_max``.

    Real-time runs share two noisy cores with everything else; a load spike of a few
    hundred ms (deadline misses, a held command) kicks the output up for a moment and
    the loop pulls it back. The median says it converged, the peak that it stayed
    bounded; the exact thresholds of metrics.md are asserted on the lockstep runs. A run
    that was overloaded raises :class:`Overloaded` instead (:func:`judged_in_real_time`).
    """
    s = read_signals(bag_dir)
    assert np.all(np.isfinite(np.asarray(s['v'])))      # in every run, overloaded or not
    with judged_in_real_time(bag_dir):
        _assert_converged(bag_dir, s, median_max, peak_max)


def _assert_converged(bag_dir, s, median_max, peak_max):
    t, y = np.asarray(s['t']), np.abs(np.asarray(s['x1']))
    tail = t >= t[0] + (t[-1] - t[0]) / 2
    m = metrics(bag_dir)
    info = {k: m.get(k) for k in ('y_tail_max', 'deadline_misses', 'loop_latency_ms_p99',
                                  'period_jitter_ms_p99', 'samples')}
    assert np.median(y[tail]) <= median_max, (float(np.median(y[tail])), info)
    assert y[tail].max() <= peak_max, (float(y[tail].max()), info)


def offline_samples(mode: str, out: pathlib.Path, duration: float = 10.0,
                    extra_params: Sequence[pathlib.Path] = ()) -> Dict[str, np.ndarray]:
    """``ndsmc-sim`` with the config/ parameter files (and ``extra_params`` over them).

    Return its samples.csv as columns.
    """
    cmd = ['ndsmc-sim', '--mode', mode, '--params', *map(str, PARAM_FILES),
           *map(str, extra_params), '--duration', str(duration), '--out', str(out)]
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
