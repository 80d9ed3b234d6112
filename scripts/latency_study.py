#!/usr/bin/env python3
r"""The loop under command latency and sampling jitter, with and without the echo.

Offline, on ``ndsmc_core.faults.jittered``: the plant in continuous time (RK4 sub-steps
of at most 1 ms), the state sampled every dt +- 3 ms and stamped with its sampling time,
each command reaching the plant a random latency after its sample and held from its
arrival (in order, as one reliable stream delivers them). Per cell: ``--seeds`` runs of
``--duration`` s from the paper's x0; **converged**: max |x1| over the last 5 s at most
0.02. Three ways for the observer to know the plant's input over each interval
(``echo``): ``off``, the command computed at the previous sample (a driver without
/plant/timing); ``held``, the input in force at the sample over the whole interval; and
``piecewise``, the mean of what the plant held over the interval (the old command until
the new one arrived, then the new one).

Usage::

    python scripts/latency_study.py            # 100 seeds: docs/latency.md (4800 runs, ~20 min)
    python scripts/latency_study.py --seeds 10 --out /tmp/latency.md
    python scripts/latency_study.py --seeds 10 --only-dsmc --derivative levant --clips \
        --jobs 1 --out /tmp/latency_levant.md

``--derivative`` (with ``--levant-L``) and ``--ghat-ddot-max`` override the neural
observer's ``derivative`` and bound in every configuration; ``--only-dsmc`` keeps the two
neural DSMC configurations;
``--clips`` adds to each cell the runs in which the observer's ``ghat_ddot_max``
clipped ghat'' and in how many samples in all. ``--predict`` adds under each observer
input a row with the controller's latency predictor on (``predict.model: observer``,
``predict.latency_s`` = the band's mid latency), leaves dsmc_ltro out (it refuses the
predictor) and adds smc with the measured-start observer; ``--echoes`` keeps the
observer inputs listed, and may add ``assumed`` (no echo: the observer assumes every
command arrives the band's mid latency after its sample). Without them the output is as
before.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import os
from pathlib import Path
import statistics
import sys
import time

from ndsmc_core import faults, params
from ndsmc_core.observer import NeuralObserver
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIG = sorted(str(p) for p in (ROOT / 'config').glob('*.yaml'))
DESIGN = ROOT / 'config' / 'variants' / 'measured_start_observer.yaml'
PAPER = ROOT / 'config' / 'variants' / 'paper.yaml'
BOUND = 0.02
TAIL_S = 5.0
JITTER_S = 0.003
#: (label, latency band [s], probability of a later command, how much later [s])
BANDS = (
    ('0.5-3 ms', (0.0005, 0.003), 0.0, (0.0, 0.0)),
    ('2-8 ms', (0.002, 0.008), 0.0, (0.0, 0.0)),
    ('5-20 ms', (0.005, 0.020), 0.0, (0.0, 0.0)),
    ('2-8 ms, 5 % 20-60 ms later', (0.002, 0.008), 0.05, (0.020, 0.060)),
)
ECHOES = ('off', 'held', 'piecewise')
#: What --echoes may list: ECHOES and ``assumed`` (faults.jittered, at the band's mid).
ECHO_CHOICES = ECHOES + ('assumed',)


def _configurations():
    """(label, observer params, mode): the paper observer with each law, and the design."""
    paper = params.observer_params(params.load(CONFIG + [str(PAPER)], 'neural_observer'))
    design = params.observer_params(params.load(CONFIG + [str(DESIGN)], 'neural_observer'))
    return (('paper observer', paper, 'dsmc'),
            (f'`{DESIGN.relative_to(ROOT)}`', design, 'dsmc'),
            ('(no neural observer in the law)', paper, 'dsmc_ltro'),
            ('paper observer', paper, 'smc'))


class _CountingObserver(NeuralObserver):
    """The neural observer that counts the samples where ghat_ddot_max clips ghat''.

    It clips after the step with the same bound (the same values as the observer's own
    clip) and adds 1 to :attr:`clipped` at each sample where a component was beyond it.
    """

    clipped = 0

    def _set_params(self, p):
        super()._set_params(p)
        self._bound, self._gddmax = self._gddmax, 0.0

    def step(self, *args, **kwargs):
        """Step, then clip ghat'' and count."""
        est = super().step(*args, **kwargs)
        m = self._bound
        if m > 0.0 and (np.abs(est.ghat_ddot) > m).any():
            type(self).clipped += 1
            est.ghat_ddot = np.clip(est.ghat_ddot, -m, m)
        return est


def _mid(band):
    """Return the mid latency of a band's base interval [s] (the predictor's tau)."""
    return 0.5 * (band[1][0] + band[1][1])


def _controller(mode, predict):
    """Return the controller of ``mode``, with the predictor at ``predict`` s (None: off)."""
    if predict is None:
        return params.ControllerParams(mode=mode)
    return params.ControllerParams(mode=mode, predict_model='observer',
                                   predict_latency_s=predict)


def _run(job):
    obs, mode, band, echo, seed, duration, clips, predict = job
    _label, latency, late_p, late_s = band
    if clips:
        faults.NeuralObserver = _CountingObserver
        _CountingObserver.clipped = 0
    try:
        res = faults.jittered(duration, seed, jitter_s=JITTER_S, latency_s=latency,
                              late_p=late_p, late_s=late_s, echo=echo, observer=obs,
                              assumed_latency_s=_mid(band) if echo == 'assumed' else 0.0,
                              controller=_controller(mode, predict))
    finally:
        faults.NeuralObserver = NeuralObserver
    y = faults.tail_max(res, duration - TAIL_S, duration)
    return (y, _CountingObserver.clipped) if clips else y


def _cell(ys, clips=False):
    if clips:
        ys, cl = [y for y, _ in ys], [c for _, c in ys]
    ok = [y for y in ys if y <= BOUND]
    lost = sum(1 for y in ys if y == float('inf'))
    med = f'{statistics.median(ok):.2g}' if ok else '-'
    out = f'{len(ok)}/{len(ys)}, {med}' + (f', {lost} div.' if lost else '')
    if clips:
        out += f'; clipped in {sum(1 for c in cl if c)} runs, {sum(cl)} samples'
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=100, help='runs per cell (default 100)')
    ap.add_argument('--duration', type=float, default=15.0, help='s per run (default 15)')
    ap.add_argument('--out', type=Path, default=ROOT / 'docs' / 'latency.md',
                    help='the markdown file to write (default docs/latency.md)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                    help='processes (1: in this one)')
    ap.add_argument('--derivative', choices=params.DERIVATIVES,
                    help="the neural observer's derivative in every configuration "
                         '(default: as config/*.yaml)')
    ap.add_argument('--levant-L', type=float,
                    help='levant.L with --derivative levant (default: as config/*.yaml)')
    ap.add_argument('--ghat-ddot-max', type=float,
                    help="the neural observer's ghat_ddot_max in every configuration, 0 = off "
                         '(default: as config/*.yaml)')
    ap.add_argument('--only-dsmc', action='store_true',
                    help='only the two neural DSMC configurations')
    ap.add_argument('--clips', action='store_true',
                    help="count where the observer's ghat_ddot_max clips ghat''")
    ap.add_argument('--predict', action='store_true',
                    help="add rows with the controller's latency predictor at each band's "
                         'mid latency (smc and dsmc, both observers)')
    ap.add_argument('--echoes', default=','.join(ECHOES),
                    help='the observer inputs, comma-separated, of '
                         f'{",".join(ECHO_CHOICES)} (default: {",".join(ECHOES)})')
    args = ap.parse_args(argv)
    if args.seeds < 1 or not args.duration > TAIL_S:
        ap.error(f'--seeds must be >= 1 and --duration > {TAIL_S:g} s')
    if args.levant_L is not None and not args.levant_L > 0.0:
        ap.error('--levant-L must be > 0')
    if args.ghat_ddot_max is not None and not args.ghat_ddot_max >= 0.0:
        ap.error('--ghat-ddot-max must be >= 0')
    echoes = tuple(e for e in args.echoes.split(',') if e)
    if not echoes or any(e not in ECHO_CHOICES for e in echoes):
        ap.error(f'--echoes: a comma-separated subset of {",".join(ECHO_CHOICES)}')
    configs = _configurations()
    if args.predict:
        configs = tuple(c for c in configs if c[2] != 'dsmc_ltro') + (
            (configs[1][0], configs[1][1], 'smc'),)
    if args.only_dsmc:
        configs = tuple(c for c in configs if c[2] == 'dsmc')
    over = {}
    if args.derivative is not None:
        over['derivative'] = args.derivative
    if args.levant_L is not None:
        over['levant_L'] = args.levant_L
    if args.ghat_ddot_max is not None:
        over['ghat_ddot_max'] = args.ghat_ddot_max
    if over:
        configs = tuple((label, dataclasses.replace(obs, **over), mode)
                        for label, obs, mode in configs)
    preds = (False, True) if args.predict else (False,)
    cells = [(c, band, echo, pr) for c in configs for band in BANDS for echo in echoes
             for pr in preds]
    jobs = [(c[1], c[2], band, echo, seed, args.duration, args.clips,
             _mid(band) if pr else None)
            for c, band, echo, pr in cells for seed in range(args.seeds)]
    began = time.monotonic()
    if args.jobs == 1:
        ys = [_run(j) for j in jobs]
    else:
        with multiprocessing.Pool(args.jobs) as pool:
            ys = pool.map(_run, jobs, chunksize=8)
    took = time.monotonic() - began
    per = {}
    for i, (c, band, echo, pr) in enumerate(cells):
        per[(c[0], c[2], band[0], echo, pr)] = ys[i * args.seeds:(i + 1) * args.seeds]

    cmd = 'python scripts/latency_study.py' + (
        f' --seeds {args.seeds}' if args.seeds != 100 else '') + (
        f' --duration {args.duration:g}' if args.duration != 15.0 else '') + (
        ' --only-dsmc' if args.only_dsmc else '') + (
        f' --derivative {args.derivative}' if args.derivative else '') + (
        f' --levant-L {args.levant_L:g}' if args.levant_L is not None else '') + (
        f' --ghat-ddot-max {args.ghat_ddot_max:g}' if args.ghat_ddot_max is not None
        else '') + (
        ' --clips' if args.clips else '') + (
        ' --predict' if args.predict else '') + (
        f' --echoes {",".join(echoes)}' if echoes != ECHOES else '')
    out = ['# The loop under command latency, with and without the echo', '',
           f'Generated by `{cmd}` (do not edit by hand; {len(jobs)} runs in {took:.0f} s).',
           '', __doc__.split('\n\n')[1].replace('``--seeds``', str(args.seeds))
           .replace('``--duration``', f'{args.duration:g}'), '',
           'Each cell: converged runs / runs, median y_tail (max |x1| over the last '
           f'{TAIL_S:g} s) of the converged runs, and the runs that diverged. A driver '
           'gives the observer `piecewise` when it echoes on /plant/timing what it '
           'applied and when (docs/hardware.md).', '']
    if 'assumed' in echoes:
        out += ['Rows `assumed`: no echo; the observer integrates each interval with the '
                'input that every command arriving the mid latency of the band after its '
                'sample would give (tau in the header).', '']
    if args.predict:
        out += ['Rows *+ predictor*: the controller with `predict.model: observer` and '
                '`predict.latency_s` = the mid latency of the band (tau in the header; '
                'for the band with late commands, the mid of its base interval).', '']
    show_tau = args.predict or 'assumed' in echoes
    heads = [b[0] + (f' (tau {1e3 * _mid(b):g} ms)' if show_tau else '') for b in BANDS]
    for label, obs, mode in configs:
        out += [f'## {mode}, {label}', '',
                '| observer input | ' + ' | '.join(heads) + ' |',
                '| --- |' + ' --- |' * len(BANDS)]
        for echo in echoes:
            for pr in preds:
                out.append(f'| `{echo}`' + (' + predictor' if pr else '') + ' | ' + ' | '.join(
                    _cell(per[(label, mode, b[0], echo, pr)], args.clips) for b in BANDS)
                    + ' |')
        out.append('')
    args.out.write_text('\n'.join(out))
    print(f'{args.out}: {len(jobs)} runs in {took:.0f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
