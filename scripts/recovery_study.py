#!/usr/bin/env python3
"""What the recovery rules and the ghat'' bound buy, offline (ndsmc_core.faults).

Each table has four columns: the nodes' recovery rules (``max_interval_s`` = 0.05 s: the
restart after a gap, and the observer's start at the measurement when it joins late) off
or on, and the observer's bound ``ghat_ddot_max`` off (0) or at its default. Without the
rules a gap is one long Euler step and a restarted observer starts from xhat0.

1. driver stalls of 0.1, 0.2, 0.3, 0.5 s at 17 times in the first 2 s of a paper DSMC
   run (12 s): runs whose |y| over the last 3 s stays below 0.01;
2. the respawn test's outages: the controller dead at t = 4 s for 1-3 s, then the
   observer at t = 9 s for 1-3 s (30 s runs, |y| over the last 4 s), and the observer
   for 4-8 s (40 s runs);
3. jittered samples and late commands (``faults.jittered``: +-3 ms jitter, three bands
   of command latency), 100 seeds of 10 s DSMC runs per band: runs whose |y| over the
   last 5 s stays below 0.05, and runs that diverged (the rules play no part there).

Usage: python scripts/recovery_study.py   (about 1 minute; the figures of docs/nodes.md
and docs/method.md)
"""

import itertools

from ndsmc_core import faults, params
import numpy as np

BOUND = 0.01
DSMC = params.controller_params({'mode': 'dsmc'})
GDD = params.ObserverParams().ghat_ddot_max
COLUMNS = ((False, 0.0), (True, 0.0), (False, GDD), (True, GDD))


def converged(duration, tail, bound, **kw):
    obs = params.ObserverParams(ghat_ddot_max=bound)
    return faults.tail_max(faults.run(duration, observer=obs, controller=DSMC, **kw),
                           duration - tail, duration) < BOUND


def stalls(d, recover, bound):
    ok = [converged(12.0, 3.0, bound, stalls=[(ts, d)], recover=recover)
          for ts in np.round(np.arange(0.3, 2.0, 0.1), 2)]
    return sum(ok), len(ok)


def outages(recover, bound):
    ok = []
    for dc, do, (tc, to) in itertools.product((1.0, 1.5, 2.0, 3.0), (1.0, 1.5, 2.0, 3.0),
                                              ((4.0, 9.0), (4.3, 9.4), (4.7, 9.8))):
        ok.append(converged(30.0, 4.0, bound, recover=recover,
                            outages=[('controller', tc, dc), ('neural_observer', to, do)]))
    for do, to in itertools.product((4.0, 6.0, 8.0), (9.0, 9.37, 9.81, 10.4)):
        ok.append(converged(40.0, 4.0, bound, recover=recover,
                            outages=[('controller', 4.0, 1.5), ('neural_observer', to, do)]))
    return sum(ok), len(ok)


def jitter(latency, late, bound, seeds=100):
    """(converged, diverged, runs) over ``seeds`` jittered runs."""
    obs = params.ObserverParams(ghat_ddot_max=bound)
    tails = [faults.tail_max(faults.jittered(10.0, s, latency_s=latency, late_p=late[0],
                                             late_s=late[1], observer=obs,
                                             controller=DSMC), 5.0, 10.0)
             for s in range(seeds)]
    return (sum(t < 0.05 for t in tails), sum(t == float('inf') for t in tails), seeds)


def _row(name, cells):
    return f'| {name} | ' + ' | '.join(f'{a} of {b}' for a, b in cells) + ' |'


def _header(first):
    print(f'| {first} | ' + ' | '.join(
        f'rules {"on" if r else "off"}, ghat_ddot_max {g:g}' for r, g in COLUMNS) + ' |')
    print('| --- ' * (len(COLUMNS) + 1) + '|')


def main():
    print(f'Converged (|y| < {BOUND} over the tail), paper DSMC:\n')
    _header('driver stall')
    for d in (0.1, 0.2, 0.3, 0.5):
        print(_row(f'{d} s', [stalls(d, r, g) for r, g in COLUMNS]))
    print()
    _header('respawn outages')
    print(_row('controller 1-3 s, then observer 1-8 s', [outages(r, g) for r, g in COLUMNS]))
    print('\nConverged (|y| < 0.05 over the last 5 s) / diverged, jittered samples '
          '(+-3 ms), paper DSMC:\n')
    print(f'| command latency | later still | ghat_ddot_max 0 | ghat_ddot_max {GDD:g} |')
    print('| --- | --- | --- | --- |')
    for lat, late in (((0.0005, 0.003), (0.02, (0.005, 0.025))),
                      ((0.002, 0.008), (0.02, (0.005, 0.025))),
                      ((0.005, 0.02), (0.2, (0.02, 0.06)))):
        cells = [jitter(lat, late, g) for g in (0.0, GDD)]
        print(f'| {lat[0] * 1e3:g}-{lat[1] * 1e3:g} ms | {late[0]:.0%} of them '
              f'{late[1][0] * 1e3:g}-{late[1][1] * 1e3:g} ms | '
              + ' | '.join(f'{c} / {d} of {n}' for c, d, n in cells) + ' |')


if __name__ == '__main__':
    main()
