#!/usr/bin/env python3
"""What the recovery rules of the nodes buy, offline (ndsmc_core.faults).

Two tables, each with the rules (``max_interval_s`` = 0.05 s: the restart after a gap,
and the observer's start at the measurement when it joins late) and without them (one
long Euler step over a gap; a restarted observer from xhat0):

1. driver stalls of 0.1, 0.2, 0.3 s at 17 times in the first 2 s of a paper DSMC run
   (12 s): runs whose |y| over the last 3 s stays below 0.01;
2. the respawn test's outages: the controller dead at t = 4 s for 1-3 s, then the
   observer at t = 9 s for 1-3 s (30 s runs, |y| over the last 4 s), and the observer
   for 4-8 s (40 s runs).

Usage: python scripts/recovery_study.py   (about 2 minutes; the figures of docs/nodes.md)
"""

import itertools

import numpy as np
from ndsmc_core import faults, params

BOUND = 0.01


def converged(duration, tail, **kw):
    return faults.tail_max(faults.run(duration, **kw), duration - tail, duration) < BOUND


def stalls(recover):
    cp = params.controller_params({'mode': 'dsmc'})
    out = {}
    for d in (0.1, 0.2, 0.3):
        ok = [converged(12.0, 3.0, stalls=[(ts, d)], controller=cp, recover=recover)
              for ts in np.round(np.arange(0.3, 2.0, 0.1), 2)]
        out[d] = (sum(ok), len(ok))
    return out


def outages(recover):
    cp = params.controller_params({'mode': 'dsmc'})
    ok = []
    for dc, do, (tc, to) in itertools.product((1.0, 1.5, 2.0, 3.0), (1.0, 1.5, 2.0, 3.0),
                                              ((4.0, 9.0), (4.3, 9.4), (4.7, 9.8))):
        ok.append(converged(30.0, 4.0, outages=[('controller', tc, dc),
                                                ('neural_observer', to, do)],
                            controller=cp, recover=recover))
    for do, to in itertools.product((4.0, 6.0, 8.0), (9.0, 9.37, 9.81, 10.4)):
        ok.append(converged(40.0, 4.0, outages=[('controller', 4.0, 1.5),
                                                ('neural_observer', to, do)],
                            controller=cp, recover=recover))
    return sum(ok), len(ok)


def main():
    print('| driver stall | converged, one Euler step over the gap | converged, restart '
          '(max_interval_s 0.05) |')
    print('| --- | --- | --- |')
    without, with_ = stalls(False), stalls(True)
    for d in without:
        print(f'| {d} s | {without[d][0]} of {without[d][1]} | {with_[d][0]} of {with_[d][1]} |')
    a, b = outages(False), outages(True)
    print()
    print('| respawn outages | converged, observer from xhat0 | converged, from the '
          'measurement |')
    print('| --- | --- | --- |')
    print(f'| controller 1-3 s, then observer 1-8 s | {a[0]} of {a[1]} | {b[0]} of {b[1]} |')


if __name__ == '__main__':
    main()
