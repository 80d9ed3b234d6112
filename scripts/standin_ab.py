#!/usr/bin/env python3
"""A/B of the real graph with the jittered hardware stand-in: one observer setting or two.

Runs ``run_loop.sh --no-sim --mode dsmc`` against tests/hardware_standin.py (its own
wall-clock physics, stamps jittered by +-3 ms, the input held from each command's
arrival) ``--runs`` times per setting, alternating the settings so that both see the
same machine, and prints per run the median and the peak of |y| over the second half,
the deadline misses and the loop latency p99 of ndsmc-analyze. ``--busy`` adds
duty-cycled busy loops (fractions of each 10 ms, one process each) for a loaded
machine. The figures of docs/method.md ("Estimated uncertainty and its derivatives"):

    python scripts/standin_ab.py --runs 8 --param neural_observer:ghat_ddot_max:=0.0
    python scripts/standin_ab.py --runs 6 --busy 0.9,0.5 --param neural_observer:ghat_ddot_max:=0.0

and the real-graph spot checks of docs/latency.md (the start = measured design, each
command applied 5-20 ms after its arrival, without and with the echo)::

    D="neural_observer:start:=measured neural_observer:eta:=15.0 neural_observer:rho:=10.0"
    python scripts/standin_ab.py --runs 5 --param "$D" --standin-args "--latency-ms 5,20"
    python scripts/standin_ab.py --runs 5 --param "$D" --standin-args "--latency-ms 5,20 --echo"

Each --param is one setting (NODE:NAME:=VALUE, as run_loop.sh takes it); the defaults
are the other unless ``--no-defaults``. Needs the built workspace (source
scripts/env.sh). About 25 s a run.
"""

from __future__ import annotations

import argparse
import multiprocessing
import pathlib
import signal
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'tests'))

# from tests/, once it is on the path
import graph_util  # noqa: E402, I100
import rosgraph  # noqa: E402


def _busy(fraction: float) -> None:
    while True:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.01 * fraction:
            pass
        time.sleep(0.01 * (1.0 - fraction))


def one_run(out: pathlib.Path, param, seed: int, standin_args=(), duration: float = 10.0
            ) -> dict:
    """Run once: the tail's median and peak of |y|, misses, loop latency, t and x1."""
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        cmd = ['bash', str(graph_util.RUN_LOOP), '--no-sim', '--mode', 'dsmc',
               '--duration', '0', '--timing', 'real_time', '--domain-id', str(did),
               '--bags-dir', str(out), '--bag', 'hw']
        for one in (param or '').split():
            cmd += ['--param', one]
        standin = ['python', str(ROOT / 'tests' / 'hardware_standin.py'),
                   '--duration', f'{duration:g}', '--jitter-ms', '3', '--subscribers', '3',
                   '--seed', str(seed)] + list(standin_args)
        with graph_util.Spawned(cmd, env, out / 'logs', 'run_loop') as loop, \
                graph_util.Spawned(standin, env, out / 'logs', 'standin') as sc:
            sc.wait(120)
            loop.proc.send_signal(signal.SIGINT)
            rc = loop.wait(120)
            err = loop.stderr
    if rc != 0:
        raise SystemExit(f'standin_ab: run_loop.sh exited {rc} ({param or "defaults"}):\n'
                         + err[-2000:])
    sig, m = graph_util.read_signals(out / 'hw'), graph_util.metrics(out / 'hw')
    t, y = np.asarray(sig['t']), np.abs(np.asarray(sig['x1']))
    tail = t >= t[0] + (t[-1] - t[0]) / 2
    return {'median': float(np.median(y[tail])), 'peak': float(y[tail].max()),
            'deadline_misses': m.get('deadline_misses'),
            'loop_latency_ms_p99': m.get('loop_latency_ms_p99'),
            'loop_latency_ms_p50': m.get('loop_latency_ms_p50'),
            't': t, 'x1': np.asarray(sig['x1'])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=4, help='runs per setting')
    ap.add_argument('--param', action='append', default=[],
                    help='a setting to compare with the defaults (NODE:NAME:=VALUE; several '
                         'separated by spaces in one argument make one setting)')
    ap.add_argument('--standin-args', default='',
                    help='extra arguments of tests/hardware_standin.py, e.g. '
                         '"--latency-ms 5,20 --echo"')
    ap.add_argument('--busy', default='', help='comma-separated busy fractions in (0, 1)')
    ap.add_argument('--no-defaults', action='store_true',
                    help='run only the --param settings, not the defaults beside them')
    ap.add_argument('--out', type=pathlib.Path, default=None,
                    help='where the bags go (default: a temporary directory)')
    args = ap.parse_args(argv)
    busy = [float(f) for f in args.busy.split(',') if f]
    if any(not 0.0 < f < 1.0 for f in busy):
        ap.error(f'--busy {args.busy}: expected fractions in (0, 1)')
    # As tests/conftest.py: a background job inherits SIGINT ignored, and run_loop.sh
    # could then not be stopped with it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    out = args.out or pathlib.Path(tempfile.mkdtemp(prefix='standin_ab_'))
    burners = [multiprocessing.Process(target=_busy, args=(f,), daemon=True) for f in busy]
    for b in burners:
        b.start()
    settings = ([] if args.no_defaults else [None]) + args.param
    if not settings:
        ap.error('--no-defaults needs a --param')
    held = {s: 0 for s in settings}
    try:
        for i in range(args.runs):
            for s in settings:
                r = one_run(out / f'{i}_{settings.index(s)}', s, 100 + i,
                            args.standin_args.split())
                held[s] += r['median'] <= 0.01 and r['peak'] <= 0.1
                print(f'run {i} {s or "defaults"}: median |y| {r["median"]:.4g}, peak '
                      f'{r["peak"]:.4g}, deadline misses {r["deadline_misses"]}, loop '
                      f'latency p99 {r["loop_latency_ms_p99"]:.1f} ms', flush=True)
    finally:
        for b in burners:
            b.terminate()
    for s in settings:
        print(f'{s or "defaults"}: converged (median <= 0.01, peak <= 0.1) in {held[s]} of '
              f'{args.runs}; bags in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
