#!/usr/bin/env python3
"""Recovery of the loop per fault class, on the simulated graph (docs/scenarios.md).

Each run is a scenario (``ndsmc_core.scenario``) of ``--duration`` s in real-time
timing (samples every dt +- 3 ms, commands applied 2-8 ms after their sample, 5 % of
them 20-60 ms later still) with one fault at ``--at`` s, run by the nodes' own code
(``ndsmc_core.runners``) on ``ndsmc_core.simgraph``. Per fault class, ``--seeds`` seeds
(the seed draws the timing; the fault's parameters are drawn from their range by a
second generator of the same seed). Invariants checked on every run: finite values,
|v| <= v_max, commands still coming at the end (no stuck node); figures: the converged
share (max |y| over the last 5 s <= 0.02), the recovery time after the fault ends
(|y| back within 0.02 for good) p50 / p99 / max, and the outage (longest time the
plant went without a new command) p50 / max.

Usage::

    python scripts/scenario_study.py --out docs/scenarios.md   # 1000 seeds per class (~31 min)
    python scripts/scenario_study.py --seeds 20 --only 'kill controller'
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
from pathlib import Path
import random
import sys
import time

from ndsmc_core import params, scenario, simgraph
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
TIMING = {'sample_jitter_s': 0.003, 'command_latency_s': [0.002, 0.008],
          'late': {'p': 0.05, 'extra_s': [0.02, 0.06]}}
#: Seeds per fault class of docs/scenarios.md's table.
SEEDS = 1000
MARK_BEGIN = '<!-- scenario_study: begin -->'
MARK_END = '<!-- scenario_study: end -->'


def _run(job):
    name, seed, duration, at, mode, settings = job
    fault = scenario.fault_classes(at)[name][1](random.Random(f'{name} {seed}'))
    sc = scenario.parse({'mode': mode, 'duration': duration, 'seed': seed,
                         'timing': TIMING, 'faults': [fault]})
    ctrl = params.ControllerParams(mode=mode)
    res = simgraph.run_scenario(sc, controller=ctrl, settings=settings)
    m = simgraph.summarise(res, sc, ctrl.v_max)
    cmd = res['command']
    stuck = not (cmd.size and cmd[-1, 0] > duration - 0.2)
    f = m['faults'][0]
    return (name, m['converged'], m['finite'] and m['v_within_limit'] and not stuck,
            f['recovery_s'], f['outage_s'])


def _pct(values, q):
    return float(np.percentile(values, q)) if values else math.nan


def table(results, seeds, classes) -> str:
    lines = ['| fault class | what | converged | recovery p50 / p99 / max [s] | '
             'never recovered | outage p50 / max [s] | invariants broken |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    for name, (what, _draw) in classes.items():
        rows = [r for r in results if r[0] == name]
        rec = [r[3] for r in rows if r[3] is not None]
        out = [r[4] for r in rows if r[4] is not None]
        lines.append(
            f'| {name} | {what} | {sum(r[1] for r in rows)}/{len(rows)} | '
            f'{_pct(rec, 50):.2f} / {_pct(rec, 99):.2f} / {max(rec, default=math.nan):.2f} | '
            f'{sum(r[3] is None for r in rows)} | '
            f'{_pct(out, 50):.2f} / {max(out, default=math.nan):.2f} | '
            f'{sum(not r[2] for r in rows)} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, default=SEEDS)
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--at', type=float, default=5.0)
    ap.add_argument('--mode', default='dsmc', choices=params.MODES)
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--only', nargs='+', default=None, metavar='CLASS',
                    help='fault classes to run (default: every one)')
    ap.add_argument('--setting', nargs='+', default=[], metavar='NODE.NAME=VALUE',
                    help='graph settings, e.g. plant_sim.stale_command=zero')
    ap.add_argument('--out', default=None,
                    help='markdown file whose marked table is replaced (or written), e.g. '
                         'docs/scenarios.md (default: print only)')
    a = ap.parse_args(argv)
    classes = scenario.fault_classes(a.at)
    if a.only:
        classes = {k: v for k, v in classes.items() if k in a.only}
    settings = {}
    for item in a.setting:
        key, _, value = item.partition('=')
        node, _, name = key.partition('.')
        settings.setdefault(node, {})[name] = yaml.safe_load(value)
    jobs = [(name, seed, a.duration, a.at, a.mode, settings) for name in classes
            for seed in range(a.seeds)]
    t0 = time.time()
    with multiprocessing.Pool(a.jobs) as pool:
        results = pool.map(_run, jobs, chunksize=4)
    text = table(results, a.seeds, classes)
    extra = f' --seeds {a.seeds}' if a.seeds != SEEDS else ''
    extra += ''.join(f' --setting {x}' for x in a.setting)
    extra += (' --only ' + ' '.join(f"'{c}'" for c in a.only)) if a.only else ''
    extra += f' --out {a.out}' if a.out else ''
    note = (f'\n\n{a.seeds} seeds per class, {a.duration:g} s runs of `{a.mode}`, the fault '
            f'at {a.at:g} s ({len(jobs)} runs, {time.time() - t0:.0f} s on {a.jobs} '
            f'processes: `python scripts/scenario_study.py{extra}`).')
    print(text + note)
    if a.out is None:
        return 0
    out = Path(a.out)
    block = f'{MARK_BEGIN}\n{text}{note}\n{MARK_END}'
    if out.exists() and MARK_BEGIN in out.read_text():
        old = out.read_text()
        i, j = old.index(MARK_BEGIN), old.index(MARK_END) + len(MARK_END)
        out.write_text(old[:i] + block + old[j:])
    else:
        out.write_text(block + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
