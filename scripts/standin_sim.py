#!/usr/bin/env python3
"""The settings of ``scripts/standin_ab.py`` on the simulated graph, for comparison.

``standin_ab.py`` runs the real graph against the hardware stand-in
(tests/hardware_standin.py: samples every 10 ms +- 3 ms, each command applied a further
LO-HI ms after it arrives, a share of them later still with ``--late``, with or without
its echo, a driver stall with ``--stall-at``). This runs the same timing as a scenario
(``ndsmc_core.simgraph``; the DDS hop itself is not modelled) over many seeds and judges
each run by the same rule: converged when the median |y| over the second half is at
most 0.01 and its peak at most 0.1.

    python scripts/standin_sim.py --latency-ms 5,20 [--late 0.05,20,60] [--echo] \
        [--stall-at 2.5 --stall-for 0.3] [--param neural_observer:eta:=15.0 ...]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import sys

from ndsmc_core import params, scenario, simgraph
import numpy as np
import yaml


def samples(seed, duration, lo, hi, late=None, echo=False, stall=None,
            obs=params.ObserverParams()):
    """Return the samples of one simulated run of the stand-in's timing (simgraph's columns)."""
    timing = {'sample_jitter_s': 0.003, 'command_latency_s': [lo, hi], 'echo': echo}
    if late:
        timing['late'] = late
    faults = [{'at': stall[0], 'stall': 'plant', 'for_s': stall[1]}] if stall else []
    sc = scenario.parse({'mode': 'dsmc', 'duration': duration, 'seed': seed,
                         'timing': timing, 'faults': faults})
    return simgraph.run_scenario(sc, observer=obs)['samples']


def _run(job):
    seed, duration, lo, hi, late, echo, stall, obs = job
    s = samples(seed, duration, lo, hi, late, echo, stall, obs)
    y = np.abs(s['x1'][s['t'] >= duration / 2])
    med, peak = float(np.median(y)), float(y.max())
    return med <= 0.01 and peak <= 0.1, med


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=50)
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--latency-ms', default='5,20')
    ap.add_argument('--late', default='', metavar='P,LO,HI',
                    help='a share P of the commands a further U(LO, HI) ms later (as the '
                         'stand-in takes it)')
    ap.add_argument('--echo', action='store_true')
    ap.add_argument('--stall-at', type=float, default=None, metavar='S',
                    help='the driver publishes nothing from S seconds on, for --stall-for')
    ap.add_argument('--stall-for', type=float, default=0.3, metavar='D')
    ap.add_argument('--param', nargs='+', default=[], metavar='neural_observer:NAME:=VALUE')
    a = ap.parse_args(argv)
    lo, hi = (float(v) * 1e-3 for v in a.latency_ms.split(','))
    late = None
    if a.late:
        p_late, late_lo, late_hi = (float(v) for v in a.late.split(','))
        late = {'p': p_late, 'extra_s': [late_lo * 1e-3, late_hi * 1e-3]}
    changes = {}
    for p in a.param:
        node, _, rest = p.partition(':')
        name, _, value = rest.partition(':=')
        if node != 'neural_observer':
            ap.error(f'--param {p}: only neural_observer parameters here')
        changes[name] = yaml.safe_load(value)
    obs = params.observer_params(changes, '--param')
    stall = None if a.stall_at is None else (a.stall_at, a.stall_for)
    jobs = [(seed, a.duration, lo, hi, late, a.echo, stall, obs) for seed in range(a.runs)]
    with multiprocessing.Pool(os.cpu_count() or 1) as pool:
        res = pool.map(_run, jobs)
    ok = [m for c, m in res if c]
    late_text = f', {a.late} late' if a.late else ''
    if stall:
        late_text += f', a {a.stall_for} s stall at {a.stall_at} s'
    print(f'{sum(c for c, _ in res)} of {len(res)} converged (latency {a.latency_ms} ms'
          f'{late_text}, echo '
          f'{"on" if a.echo else "off"}{", " + " ".join(a.param) if a.param else ""}); '
          f'median |y| of those: {statistics.median(ok) if ok else float("nan"):.2g} '
          f'({min(ok, default=float("nan")):.2g}-{max(ok, default=float("nan")):.2g})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
