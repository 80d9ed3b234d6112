"""Benchmark of the ndsmc_core loops: scalar ClosedLoop against the batch engine.

    python bench/bench_core.py [--repeat 3] [--sizes 1,100,1000,10000] [--out bench/results]

Not a test (no timed asserts): every figure is a ratio against the scalar loop measured
in the same run, because the machine is shared.

1. The scalar ``loop.ClosedLoop.run`` of one 10 s run (1000 steps) per mode, best of
   --repeat, and its cost per step (the nodes' per-step budget at 100 Hz).
2. The batch engine (``batch.simulate``) at each batch size N per mode: seconds per run
   and the ratio scalar / batch per run; with N = 1 the per-step cost of a batch of one
   (would the scalar classes be thin wrappers over it?).
3. The wall time of a 10,000-run sweep per mode: ``batch.simulate`` over 10,000 members
   (x0 on a 100 x 100 grid of [-2.5, 2.5]^2), with its converged share.
4. With ``--baseline SRC`` (the ``ros2_ws/src/ndsmc_core`` of another checkout, e.g. a
   ``git worktree`` of the commit before a change): the scalar step and a batch of
   --baseline-n runs of this tree and of that one, in alternating subprocesses, and
   the ratio this / baseline per mode (below 1: this tree is faster).

The batch engine replaces the second numpy copy of the laws this benchmark used to carry
(a python-control ``nlsys`` loop): the engine's update functions are the array form.
Prints a table and writes bench/results/bench_core-<stamp>.json (git-ignored).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

import numpy as np

from ndsmc_core import __version__, batch, loop, params

C = params.CommonParams()
OBS = params.ObserverParams()
PLANT = params.PlantParams()


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def grid_members(mode, n_side):
    g = np.linspace(-2.5, 2.5, n_side)
    plants = [dataclasses.replace(PLANT, x0=(float(a), float(b))) for a in g for b in g]
    n = len(plants)
    return batch.members(plants, [OBS] * n, [params.ControllerParams(mode=mode)] * n)


#: What one subprocess of --baseline times (best of its own repeats), printed as JSON.
_TIMER = r"""
import json, sys, time
from ndsmc_core import batch, loop, params
duration, n, repeat = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
C, OBS, PLANT = params.CommonParams(), params.ObserverParams(), params.PlantParams()
out = {}
for mode in params.MODES:
    ctrl = params.ControllerParams(mode=mode)
    cl = loop.build(C, PLANT, OBS, ctrl)
    p = batch.members([PLANT] * n, [OBS] * n, [ctrl] * n)
    best = [float('inf'), float('inf')]
    for _ in range(repeat):
        for i, fn in enumerate((lambda: cl.run(duration), lambda: batch.simulate(p, duration))):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    out[mode] = best
print(json.dumps(out))
"""


def against_baseline(src, duration, n, repeat):
    """Time this tree and the tree at ``src`` alternately; return per-mode results."""
    here = pathlib.Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'ndsmc_core'
    trees = {'this': str(here), 'baseline': str(pathlib.Path(src).resolve())}
    best = {}
    for _ in range(repeat):
        for name, path in trees.items():
            env = dict(os.environ, PYTHONPATH=path)
            proc = subprocess.run([sys.executable, '-c', _TIMER, str(duration), str(n), '5'],
                                  env=env, capture_output=True, text=True, check=True)
            for mode, (sc, bt) in json.loads(proc.stdout).items():
                b = best.setdefault(mode, {}).setdefault(name, [float('inf')] * 2)
                b[0], b[1] = min(b[0], sc), min(b[1], bt)
    steps = int(round(duration / C.dt))
    out = {}
    for mode, b in best.items():
        out[mode] = {
            'scalar_us_per_step': {k: v[0] / steps * 1e6 for k, v in b.items()},
            f'batch_{n}_s': {k: v[1] for k, v in b.items()},
            'scalar_ratio_this_per_baseline': b['this'][0] / b['baseline'][0],
            'batch_ratio_this_per_baseline': b['this'][1] / b['baseline'][1]}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--sizes', default='1,100,1000,10000',
                    help='batch sizes N, comma separated')
    ap.add_argument('--sweep-runs', type=int, default=10000,
                    help='runs of the sweep per mode (a square number; 0 skips it)')
    ap.add_argument('--out', default=str(pathlib.Path(__file__).parent / 'results'))
    ap.add_argument('--baseline', metavar='SRC',
                    help='another ndsmc_core source tree to compare with (section 4)')
    ap.add_argument('--baseline-n', type=int, default=1000,
                    help='batch size of the comparison (default 1000)')
    ap.add_argument('--only-baseline', action='store_true',
                    help='run section 4 only')
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(',') if s]
    steps = int(round(args.duration / C.dt))

    res = {'ndsmc_core': __version__, 'python': platform.python_version(),
           'numpy': np.__version__, 'machine': platform.machine(), 'cpus': os.cpu_count(),
           'load_avg': os.getloadavg(), 'duration_s': args.duration, 'repeat': args.repeat,
           'modes': {}}
    print(f'ndsmc_core {__version__}, python {res["python"]}, numpy {res["numpy"]}, '
          f'{res["cpus"]} cpus, load {res["load_avg"][0]:.1f}; {args.duration:g} s runs '
          f'({steps} steps), best of {args.repeat}')
    if args.baseline:
        res['baseline'] = {'src': args.baseline, 'n': args.baseline_n,
                           'modes': against_baseline(args.baseline, args.duration,
                                                     args.baseline_n, args.repeat)}
        print(f'against {args.baseline} (alternating subprocesses, best of {args.repeat}):')
        print(f'{"mode":<10} {"scalar us/step this":>20} {"baseline":>9} {"ratio":>6} '
              f'{"batch " + str(args.baseline_n) + " ratio":>16}')
        for mode, r in res['baseline']['modes'].items():
            us = r['scalar_us_per_step']
            print(f'{mode:<10} {us["this"]:>20.2f} {us["baseline"]:>9.2f} '
                  f'{r["scalar_ratio_this_per_baseline"]:>6.3f} '
                  f'{r["batch_ratio_this_per_baseline"]:>16.3f}')
    print(f'{"mode":<10} {"loop":<16} {"N":>6} {"s/run":>10} {"us/step/run":>12} '
          f'{"scalar/batch":>13}')
    for mode in (() if args.only_baseline else params.MODES):
        ctrl = params.ControllerParams(mode=mode)
        cl = loop.build(C, PLANT, OBS, ctrl)
        sec, _ = best_of(lambda: cl.run(args.duration), args.repeat)
        r = {'scalar_s_per_run': sec, 'scalar_us_per_step': sec / steps * 1e6, 'batch': {}}
        print(f'{mode:<10} {"ClosedLoop.run":<16} {1:>6} {sec:>10.4f} '
              f'{sec / steps * 1e6:>12.2f} {"1":>13}')
        for n in sizes:
            p = batch.members([PLANT] * n, [OBS] * n, [ctrl] * n)
            rep = args.repeat if n <= 1000 else 1
            bsec, _ = best_of(lambda: batch.simulate(p, args.duration), rep)
            per_run = bsec / n
            r['batch'][n] = {'s_per_batch': bsec, 's_per_run': per_run,
                             'us_per_step': bsec / steps * 1e6,
                             'ratio_scalar_per_batch_run': sec / per_run}
            print(f'{"":<10} {"batch.simulate":<16} {n:>6} {per_run:>10.6f} '
                  f'{per_run / steps * 1e6:>12.3f} {sec / per_run:>12.1f}x')
        if args.sweep_runs:
            side = int(round(args.sweep_runs ** 0.5))
            p = grid_members(mode, side)
            t0 = time.perf_counter()
            out = batch.simulate(p, args.duration)
            wall = time.perf_counter() - t0
            y = out.metrics['y_tail_max']
            conv = int(np.count_nonzero(y <= 0.01))
            r['sweep'] = {'runs': p.n, 'wall_s': wall, 'converged': conv,
                          'diverged': int(out.diverged.sum()),
                          'scalar_estimate_s': sec * p.n}
            print(f'{"":<10} {"sweep " + str(p.n) + " runs":<16} {"":>6} wall {wall:.1f} s '
                  f'(scalar would take ~{sec * p.n:.0f} s), converged {conv}/{p.n}, '
                  f'diverged {int(out.diverged.sum())}')
        res['modes'][mode] = r
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f'bench_core-{time.strftime("%Y%m%dT%H%M%S")}.json'
    path.write_text(json.dumps(res, indent=2) + '\n')
    print(f'-> {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
