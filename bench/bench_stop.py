"""Stop stress benchmark (not a test): start the loop nodes, signal them, count hangs.

One cycle starts ``controller``, ``neural_observer`` and ``plant_sim`` (config/
parameters, the cycle's mode and timing, ``duration`` 0 so the plant runs until stopped,
no recorder) on a ROS domain of its own, waits a random 0.3-2.3 s (so the signal lands
in every phase: while the nodes are built, during the start-up gate, while the loop
runs), then signals the three nodes at once: SIGINT, as ``run_loop.sh`` does, or SIGTERM,
as launch's escalation, systemd and ``docker stop`` do. Cycles go through the three
modes, both timings and both signals in turn, two at a time at most.

For each node the benchmark records how long it took to end after the signal and its
exit status. A node **hangs** when it has not ended ``--hang-s`` (default 4 s) after the
signal, or when it ended only through the exit watchdog of node_support (its log says
"shutdown did not finish"): the watchdog is a safety net, not a stop. A hung node is
then sent SIGTERM (its faulthandler dump of every thread's stack lands in its log) and,
2 s later, SIGKILL; the logs of every cycle with a hang, a traceback or an exit
status other than 0 or death by the signal are kept in ``--keep DIR``.

The nodes are run from ``--src`` (a ``ros2_ws/src`` tree, default this worktree's),
``python -c 'from ndsmc.<node>_node import main; main()'`` with that tree first on
PYTHONPATH, so the same benchmark measures an older checkout (``git worktree add`` /
``git archive`` of the code before a fix) in the same conditions.

    python bench/bench_stop.py [--cycles 210] [--jobs 2] [--src DIR] [--label NAME]

Prints the hang count per node and per mode, the stop-time quantiles, and writes JSON to
bench/results/bench_stop_<label>_<UTC time>.json.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List

from ndsmc_core.params import MODES
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import rosgraph  # noqa: E402

TIMINGS = ('real_time', 'lockstep')
#: run_loop.sh stops with SIGINT; launch, systemd and docker stop with SIGTERM.
SIGNALS = ('SIGINT', 'SIGTERM')
NODES = {'controller': 'controller_node', 'neural_observer': 'observer_node',
         'plant_sim': 'plant_sim_node'}
WATCHDOG_TEXT = 'shutdown did not finish'


def node_cmd(src: pathlib.Path, exe: str, mode: str, timing: str) -> List[str]:
    """The command line of one node of a cycle."""
    config = ROOT / 'config'
    cmd = [sys.executable, '-c',
           f'import sys; from ndsmc.{NODES[exe]} import main; sys.exit(main())',
           '--ros-args', '--params-file', str(config / 'common.yaml'),
           '--params-file', str(config / f'{exe}.yaml')]
    if timing == 'lockstep':
        cmd += ['-p', 'use_sim_time:=true']
    if exe == 'controller':
        cmd += ['-p', f'mode:={mode}']
    if exe == 'plant_sim':
        cmd += ['-p', f'timing:={timing}', '-p', 'duration:=0.0', '-p', 'settle_s:=0.2',
                '-p', "wait_for_recorder:=''"]
        if mode == 'dsmc_ltro':
            cmd += ['-p', "lockstep_sync:=['/controller/command','/observer/estimate']"]
    return cmd


def one_cycle(i: int, src: pathlib.Path, hang_s: float, keep: pathlib.Path,
              rng: random.Random) -> Dict:
    """Run cycle ``i``; return its record."""
    mode = MODES[i % 3]
    timing = TIMINGS[(i // 3) % 2]
    signame = SIGNALS[(i // 6) % 2]
    run_s = rng.uniform(0.3, 2.3)
    logs = pathlib.Path(tempfile.mkdtemp(prefix=f'bench_stop_{i}_'))
    rec = {'cycle': i, 'mode': mode, 'timing': timing, 'signal': signame, 'run_s': run_s,
           'nodes': {}}
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        env['PYTHONPATH'] = os.pathsep.join(
            [str(src / 'ndsmc'), str(src / 'ndsmc_core'), env.get('PYTHONPATH', '')])
        procs = {}
        files = []
        try:
            return _cycle(rec, procs, files, logs, src, env, hang_s, keep)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
            for fh in files:
                fh.close()
            shutil.rmtree(logs, ignore_errors=True)


def _cycle(rec, procs, files, logs, src, env, hang_s, keep) -> Dict:
    """Start, signal and watch the nodes of one cycle (``procs``/``files`` filled in)."""
    mode, timing, signame, run_s = rec['mode'], rec['timing'], rec['signal'], rec['run_s']
    for exe in NODES:
        fh = open(logs / f'{exe}.log', 'w')
        files.append(fh)
        procs[exe] = subprocess.Popen(node_cmd(src, exe, mode, timing), env=env,
                                      stdout=fh, stderr=subprocess.STDOUT,
                                      start_new_session=True)
    time.sleep(run_s)
    t_int = time.monotonic()
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, getattr(signal, signame))
    ended = {}
    while time.monotonic() - t_int < hang_s and len(ended) < len(procs):
        for exe, p in procs.items():
            if exe not in ended and p.poll() is not None:
                ended[exe] = time.monotonic() - t_int
        time.sleep(0.01)
    hung = [exe for exe in procs if exe not in ended]
    for exe in hung:
        os.killpg(procs[exe].pid, signal.SIGTERM)
    term_ok = {}
    t_term = time.monotonic()
    while hung and time.monotonic() - t_term < 2.0 and len(term_ok) < len(hung):
        for exe in hung:
            if exe not in term_ok and procs[exe].poll() is not None:
                term_ok[exe] = True
        time.sleep(0.01)
    for exe in hung:
        if procs[exe].poll() is None:
            os.killpg(procs[exe].pid, signal.SIGKILL)
        procs[exe].wait()
    for fh in files:
        fh.flush()
    for exe, p in procs.items():
        text = (logs / f'{exe}.log').read_text(errors='replace')
        watchdog = WATCHDOG_TEXT in text
        # A traceback at the stop (e.g. rclpy's "failed to initialize wait set: the given
        # context is not valid") is an unclean stop, not a hang; counted apart.
        traceback = 'Traceback (most recent call last)' in text and p.returncode != -2
        outcome = _outcome(p.returncode, text, traceback, exe in hung or watchdog)
        rec['nodes'][exe] = {
            'stop_s': ended.get(exe), 'rc': p.returncode, 'watchdog': watchdog,
            'hang': exe in hung or watchdog, 'traceback': traceback, 'outcome': outcome,
            'sigterm_ended_it': term_ok.get(exe, False) if exe in hung else None}
    if any(n['hang'] or n['traceback'] or n['rc'] not in (0, -2, -15)
           for n in rec['nodes'].values()):
        dest = keep / f'cycle{rec["cycle"]:04d}_{mode}_{timing}_{signame}'
        shutil.copytree(logs, dest, dirs_exist_ok=True)
        rec['logs'] = str(dest)
    return rec


#: How a node ended, worst first (the summary counts each).
OUTCOMES = {
    'hang': 'did not end within --hang-s, or only through the exit watchdog',
    'runtime_error': 'a traceback or an abort once the node was running or being built',
    'import_interrupted': 'the signal came while Python was still importing (status 1)',
    'signal_default': 'ended by the signal itself (default action, before the node ran)',
    'clean': 'exit status 0',
}


def _outcome(rc, text, traceback, hang) -> str:
    if hang:
        return 'hang'
    if rc == 0 and not traceback:
        return 'clean'
    if rc in (-2, -15) and not traceback:
        return 'signal_default'
    if traceback and 'run_node' not in text and 'in <module>' in text:
        return 'import_interrupted'
    return 'runtime_error'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--cycles', type=int, default=210)
    ap.add_argument('--jobs', type=int, default=2, choices=(1, 2))
    ap.add_argument('--hang-s', type=float, default=4.0)
    ap.add_argument('--src', type=pathlib.Path, default=ROOT / 'ros2_ws' / 'src')
    ap.add_argument('--label', default='current')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--keep', type=pathlib.Path, default=None,
                    help='where the logs of hung cycles go (default bench/results/...)')
    a = ap.parse_args(argv)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    keep = a.keep or ROOT / 'bench' / 'results' / f'bench_stop_{a.label}_{stamp}_hangs'
    src = a.src.resolve()
    records: List[Dict] = []
    lock = threading.Lock()
    todo = list(range(a.cycles))
    t0 = time.monotonic()

    def worker(seed):
        rng = random.Random(seed)
        while True:
            with lock:
                if not todo:
                    return
                i = todo.pop(0)
            rec = one_cycle(i, src, a.hang_s, keep, rng)
            with lock:
                records.append(rec)
                if any(n['hang'] for n in rec['nodes'].values()):
                    print(f'  cycle {i} ({rec["mode"]}, {rec["timing"]}): HANG '
                          f'{[k for k, n in rec["nodes"].items() if n["hang"]]} '
                          f'-> {rec.get("logs")}', flush=True)
                if len(records) % 20 == 0:
                    print(f'  {len(records)}/{a.cycles} cycles, '
                          f'{time.monotonic() - t0:.0f} s', flush=True)

    def no_more(_signum, _frame):  # finish the cycles under way, leave no node behind
        with lock:
            todo.clear()
    signal.signal(signal.SIGTERM, no_more)
    signal.signal(signal.SIGINT, no_more)
    threads = [threading.Thread(target=worker, args=(a.seed * 100 + j,))
               for j in range(a.jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    records.sort(key=lambda r: r['cycle'])

    hangs = sum(any(n['hang'] for n in r['nodes'].values()) for r in records)
    per_node = {exe: sum(r['nodes'][exe]['hang'] for r in records) for exe in NODES}
    per_mode = {f'{m}/{t}': sum(any(n['hang'] for n in r['nodes'].values())
                                for r in records if r['mode'] == m and r['timing'] == t)
                for m in MODES for t in TIMINGS}
    per_signal = {sg: sum(any(n['hang'] for n in r['nodes'].values())
                          for r in records if r['signal'] == sg) for sg in SIGNALS}
    stops = np.array([n['stop_s'] for r in records for n in r['nodes'].values()
                      if n['stop_s'] is not None])
    bad_rc = sum(1 for r in records for n in r['nodes'].values()
                 if n['stop_s'] is not None and n['rc'] not in (0, -2, -15))
    tb = sum(1 for r in records for n in r['nodes'].values() if n['traceback'])
    outcomes = {k: sum(1 for r in records for n in r['nodes'].values() if n['outcome'] == k)
                for k in OUTCOMES}
    summary = {
        'label': a.label, 'src': str(src), 'cycles': len(records), 'jobs': a.jobs,
        'hang_s': a.hang_s, 'cycles_with_a_hang': hangs, 'hangs_per_node': per_node,
        'hangs_per_mode_timing': per_mode, 'hangs_per_signal': per_signal,
        'stop_s_p50': float(np.percentile(stops, 50)) if stops.size else None,
        'stop_s_p99': float(np.percentile(stops, 99)) if stops.size else None,
        'stop_s_max': float(stops.max()) if stops.size else None,
        'unexpected_exit_status': bad_rc, 'stops_with_traceback': tb,
        'node_outcomes': outcomes,
        'wall_s': time.monotonic() - t0,
        'machine': 'shared 2-core box, other helpers running (noisy)',
    }
    print(f'bench_stop [{a.label}]: {len(records)} cycles ({a.jobs} at a time), '
          f'{hangs} with a hang (a node not ended {a.hang_s:g} s after the signal, or ended '
          f'by the exit watchdog)')
    print(f'  hangs per node: {per_node}')
    print(f'  hangs per mode/timing: {per_mode}')
    print(f'  hangs per stop signal: {per_signal}')
    if stops.size:
        print(f'  stop time after the signal: p50 {summary["stop_s_p50"]:.3f} s, '
              f'p99 {summary["stop_s_p99"]:.3f} s, max {summary["stop_s_max"]:.3f} s')
    print(f'  node stops by outcome: {outcomes}')
    out = ROOT / 'bench' / 'results' / f'bench_stop_{a.label}_{stamp}.json'
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({'summary': summary, 'cycles': records}, indent=1))
    print(f'  -> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
