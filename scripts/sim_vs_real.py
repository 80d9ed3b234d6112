#!/usr/bin/env python3
"""The simulated graph against the real one: distributions of y_tail and recovery time.

The real side is ``--runs`` runs of the real graph (``run_loop.sh --no-sim --mode dsmc``)
against the hardware stand-in (tests/hardware_standin.py: samples every 10 ms +- 3 ms,
each command applied when it arrives, plus ``--latency-ms`` if given), one after
another (scripts/standin_ab.py); the simulated side is ``--seeds`` seeds of the same
timing on ``ndsmc_core.simgraph`` (scripts/standin_sim.py), where a command is applied
``--sim-latency-ms`` after its sample: the DDS hops and the nodes, which the simulation
does not model, plus the stand-in's own extra latency. With ``--stall-at`` the driver
publishes nothing for ``--stall-for`` s, and the recovery time is measured too.

Figures per run, computed alike from (t, x1) on both sides (the real side from the bag):
``y_tail_max`` (docs/metrics.md: max |x1| over the second half) and ``recovery_s`` (from
the stall's end until |x1| stays within 0.02, as the recovery table of docs/scenarios.md).

Tolerance: the two sides agree on a figure when a two-sample Kolmogorov-Smirnov test
does not reject that they are one distribution at the 1 % level (p >= 0.01).

    python scripts/sim_vs_real.py --runs 20 --seeds 200 --stall-at 2.5 --duration 12

Needs the built workspace (source scripts/env.sh) and a quiet machine: about 27 s a real run.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import pathlib
import signal
import sys
import tempfile

from ndsmc_core import simgraph
import numpy as np
from scipy import stats
import standin_ab
import standin_sim


def figures(t, x1, stall=None) -> dict:
    """``y_tail_max`` and, with a stall (at, for_s), ``recovery_s`` (None: never)."""
    t, y = np.asarray(t, dtype=float), np.abs(np.asarray(x1, dtype=float))
    out = {'y_tail_max': float(y[t >= t[0] + (t[-1] - t[0]) / 2].max())}
    if stall:
        out['recovery_s'] = simgraph.recovery_time(t, y, stall[0] + stall[1])
    return out


def _sim(job):
    seed, duration, lo, hi, stall = job
    s = standin_sim.samples(seed, duration, lo, hi, stall=stall)
    pub = s['published'] > 0          # the states a driver sent, as the bag holds them
    return figures(s['t'][pub], s['x1'][pub], stall)


def _q(values):
    if not values:
        return 'none'
    return ' / '.join(f'{np.percentile(values, q):.3g}' for q in (10, 50, 90))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=20, help='real runs')
    ap.add_argument('--seeds', type=int, default=200, help='simulated runs')
    ap.add_argument('--duration', type=float, default=12.0)
    ap.add_argument('--latency-ms', default='', metavar='LO,HI',
                    help="the stand-in's extra latency after a command's arrival")
    ap.add_argument('--sim-latency-ms', default='1,4', metavar='LO,HI',
                    help='the simulated latency from a sample to its command applied')
    ap.add_argument('--stall-at', type=float, default=None, metavar='S')
    ap.add_argument('--stall-for', type=float, default=0.3, metavar='D')
    ap.add_argument('--out', type=pathlib.Path, default=None,
                    help='where the bags go (default: a temporary directory)')
    a = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    stall = None if a.stall_at is None else (a.stall_at, a.stall_for)
    lo, hi = (float(v) * 1e-3 for v in a.sim_latency_ms.split(','))
    standin_args = []
    if a.latency_ms:
        standin_args += ['--latency-ms', a.latency_ms]
    if stall:
        standin_args += ['--stall-at', str(a.stall_at), '--stall-for', str(a.stall_for)]
    out = a.out or pathlib.Path(tempfile.mkdtemp(prefix='sim_vs_real_'))
    real, lat = [], []
    for i in range(a.runs):
        r = standin_ab.one_run(out / f'{i}', None, 100 + i, standin_args, a.duration)
        real.append(figures(r['t'], r['x1'], stall))
        lat.append((r['loop_latency_ms_p50'], r['loop_latency_ms_p99'],
                    r['deadline_misses']))
        print(f'real run {i}: {real[-1]}, loop latency p50/p99 {lat[-1][0]:.2f}/'
              f'{lat[-1][1]:.2f} ms, deadline misses {lat[-1][2]}', flush=True)
    with multiprocessing.Pool(os.cpu_count() or 1) as pool:
        sim = pool.map(_sim, [(seed, a.duration, lo, hi, stall) for seed in range(a.seeds)])
    med = [np.median([x[k] for x in lat]) if lat else math.nan for k in (0, 1)]
    print(f'\nreal graph: {a.runs} runs (loop latency p50 {med[0]:.2f} ms, p99 {med[1]:.2f} '
          f'ms: medians over the runs); simulated: {a.seeds} seeds, latency '
          f'{a.sim_latency_ms} ms\n')
    print('| figure | real p10 / p50 / p90 | simulated p10 / p50 / p90 | never (real / sim) '
          '| KS D | KS p | agree (p >= 0.01) |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for key in ['y_tail_max'] + (['recovery_s'] if stall else []):
        rv = [x[key] for x in real if x[key] is not None]
        sv = [x[key] for x in sim if x[key] is not None]
        d, p = stats.ks_2samp(rv, sv) if rv and sv else (math.nan, math.nan)
        print(f'| {key} | {_q(rv)} | {_q(sv)} | {a.runs - len(rv)} / {a.seeds - len(sv)} | '
              f'{d:.3f} | {p:.3g} | {"yes" if p >= 0.01 else "no"} |')
    print(f'\nbags in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
