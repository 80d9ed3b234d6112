"""``ndsmc-tune``: tune gains over a grid of initial states with the batch engine.

    ndsmc-tune --mode MODE [--plant MODEL] [--params FILE ...] --x0-grid LO:HI:N
               [--tune NAME[,NAME...]] [--budget N] [--seed S] [--duration T]
               [--progress auto|always|never] --out DIR

The named gains (default: the mode's law gains and the observer's eta and rho) are
searched by ``scipy.optimize.differential_evolution`` with ``vectorized=True``: each
generation is one call of the batch engine over every candidate and every initial
state. Every gain is >= 0 by its rule, starts > 0 and is searched on a log scale within
a decade of its start value (clipped to the rule's bounds); the start (the parameter
files, by default the paper's gains) is in the first generation, so the result is never
worse than it by the objective.

Objective (lower is better), over the N x N grid of initial states::

    J = max y_tail_max + W_TV * max v_tail_tv          (W_TV = 1e-4)

with the metrics of docs/metrics.md (y_tail_max: max |x1| over the second half of the
run; v_tail_tv: total variation of v there, the chattering). A candidate with a diverged
run scores 10 + the diverged share; one its parameter rules refuse scores 20. W_TV makes
a TV of 50 (DSMC with the paper's gains) weigh as much as a y_tail of 0.005.

Writes into DIR: ``best.yaml`` (a ROS 2 parameter file of the tuned values, for
``--params`` of the tools after the start files), ``params/`` (a complete parameter
directory, the start with the tuned values, for ``run_loop.sh --params-dir``),
``history.csv`` (the best candidate per generation), ``summary.json`` (before and after
per metric, the objective, the wall time, the settings) and ``convergence_before.png``
/ ``convergence_after.png``. Deterministic for a given ``--seed``. A bad option exits 2
with the reason and writes nothing.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import pathlib
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ndsmc_core import batch, params
from ndsmc_core.cli import load_all
import numpy as np
import scipy.optimize
import yaml

from .sweep import _join_negative, parse_range, Progress, resolve_name, SweepError

#: Weight of the chattering term of the objective.
W_TV = 1e-4
#: Objective of a candidate with a diverged run (plus the diverged share), and of a
#: candidate its parameter rules refuse.
J_DIVERGED, J_REFUSED = 10.0, 20.0
#: y_tail_max at or below which a run counts as converged (docs/metrics.md).
CONVERGED_Y = 0.01
#: Population per generation, per tuned number (scipy's ``popsize``).
POPSIZE = 5

DEFAULT_TUNE = {
    'smc': ('smc.k', 'smc.lam', 'h1', 'h2', 'eta', 'rho'),
    'dsmc': ('dsmc.k', 'dsmc.lam', 'h1', 'h2', 'eta', 'rho'),
    'dsmc_ltro': ('dsmc.k', 'dsmc.lam', 'h1', 'h2', 'eta', 'rho'),
}


class TuneError(ValueError):
    """Bad tuning input (message: what was wrong and what was expected)."""


class Problem:
    """The tuning problem: the variables, their bounds and the batch objective."""

    def __init__(self, mode: str, files: Sequence[str], plant_model: Optional[str],
                 x0_grid: str, names: Sequence[str], duration: Optional[float]):
        self.common, plant, obs, ctrl = load_all(list(files))
        if plant_model is not None:
            plant = params.plant_params(dict(params.as_ros_values(plant), model=plant_model),
                                        '--plant')
        self.plant = plant
        self.duration = float(plant.duration if duration is None else duration)
        params.PLANT_SPECS[[s.name for s in params.PLANT_SPECS].index('duration')] \
            .validate(self.duration, '--duration')
        axis = parse_range(x0_grid, '--x0-grid')
        self.x0s = [(a, b) for a in axis for b in axis]
        self.base = {'neural_observer': params.as_ros_values(obs),
                     'controller': dict(params.as_ros_values(ctrl), mode=mode)}
        self.mode = mode
        self.vars: List[Tuple[str, str, Any, int]] = []   # (label, node, spec, element)
        seen = set()
        for name in names:
            node, spec = resolve_name(name)
            if node not in self.base:
                raise TuneError(f"--tune {name}: only the neural_observer's and the "
                                f"controller's gains can be tuned, not {node}'s")
            if (node, spec.name) in seen:
                raise TuneError(f'--tune {name}: named twice')
            seen.add((node, spec.name))
            if spec.type not in ('float', 'float_array') or spec.read_only \
                    or not (spec.positive or spec.nonnegative):
                raise TuneError(f'--tune {name}: expected a live gain >= 0 (a number or an '
                                f'array of numbers), {node}.{spec.name} is a '
                                f'{"read-only " if spec.read_only else ""}{spec.type}'
                                f'{"" if spec.positive else " that may be < 0"}')
            value = self.base[node][spec.name]
            if not all(float(v) > 0.0 for v in np.atleast_1d(value)):
                raise TuneError(f'--tune {name}: its start value {value!r} must be > 0 '
                                '(the search is on a log scale around it)')
            if spec.type == 'float':
                self.vars.append((spec.name, node, spec, -1))
            else:
                for i in range(len(value)):
                    self.vars.append((f'{spec.name}[{i}]', node, spec, i))
        self.start = np.array([self._get(self.base, v) for v in self.vars], dtype=float)
        lo, hi = [], []
        for (label, _, spec, _), v0 in zip(self.vars, self.start):
            a, b = math.log10(v0) - 1.0, math.log10(v0) + 1.0
            if spec.minimum is not None and spec.minimum > 0:
                a = max(a, math.log10(spec.minimum))
            if spec.maximum is not None:
                b = min(b, math.log10(spec.maximum))
            lo.append(a)
            hi.append(b)
        self.bounds = list(zip(lo, hi))
        # fails here (exit 2) if the start itself breaks a rule
        self.build(np.log10(self.start))

    @staticmethod
    def _get(values, var):
        _, node, spec, i = var
        v = values[node][spec.name]
        return float(v if i < 0 else v[i])

    def values(self, z: np.ndarray) -> Dict[str, Dict[str, Any]]:
        """Return the node parameter values of the log10 decision vector ``z``."""
        vals = {n: {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in d.items()}
                for n, d in self.base.items()}
        for (label, node, spec, i), zi in zip(self.vars, z):
            v = float(10.0 ** zi)
            if i < 0:
                vals[node][spec.name] = v
            else:
                vals[node][spec.name][i] = v
        return vals

    def build(self, z: np.ndarray):
        """Return (ObserverParams, ControllerParams) of ``z``; ParameterError if refused."""
        vals = self.values(z)
        return (params.observer_params(vals['neural_observer'], 'ndsmc-tune candidate'),
                params.controller_params(vals['controller'], 'ndsmc-tune candidate'))

    def evaluate(self, Z: np.ndarray) -> Dict[str, np.ndarray]:
        """Run every candidate (columns of Z (n, S), log10) on every x0 in one batch.

        Keys: ``J`` and the per-run metrics ``y_tail_max``, ``v_tail_tv`` as (S, G).
        """
        S, G = Z.shape[1], len(self.x0s)
        J = np.full(S, J_REFUSED)
        y = np.full((S, G), np.nan)
        tv = np.full((S, G), np.nan)
        built, idx = [], []
        for s in range(S):
            try:
                built.append(self.build(Z[:, s]))
                idx.append(s)
            except params.ParameterError:
                continue
        if built:
            pl = [dataclasses.replace(self.plant, x0=x0) for x0 in self.x0s]
            plants, obs, ctrls = [], [], []
            for o, c in built:
                plants += pl
                obs += [o] * G
                ctrls += [c] * G
            res = batch.simulate(batch.members(plants, obs, ctrls, [self.common] * len(plants)),
                                 self.duration)
            yy = res.metrics['y_tail_max'].reshape(len(built), G)
            vv = res.metrics['v_tail_tv'].reshape(len(built), G)
            div = res.diverged.reshape(len(built), G)
            for row, s in enumerate(idx):
                y[s], tv[s] = yy[row], vv[row]
                if div[row].any():
                    J[s] = J_DIVERGED + float(div[row].mean())
                else:
                    J[s] = float(np.max(yy[row]) + W_TV * np.max(vv[row]))
        return {'J': J, 'y_tail_max': y, 'v_tail_tv': tv}


def summary_of(y: np.ndarray, tv: np.ndarray) -> Dict[str, Any]:
    """Return the grid's numbers of one parameter set (y, tv: per x0, NaN = diverged)."""
    fin = np.isfinite(y)
    return {'runs': int(y.size), 'diverged': int(np.count_nonzero(~fin)),
            'converged': int(np.count_nonzero(fin & (y <= CONVERGED_Y))),
            'converged_share': float(np.count_nonzero(fin & (y <= CONVERGED_Y)) / y.size),
            'y_tail_median': float(np.median(y[fin])) if fin.any() else None,
            'y_tail_worst': float(np.max(y[fin])) if fin.all() else None,
            'v_tail_tv_worst': float(np.max(tv[fin])) if fin.all() else None}


def _write_yaml(path: pathlib.Path, vals: Dict[str, Dict[str, Any]], names) -> None:
    doc: Dict[str, Any] = {}
    for node in ('neural_observer', 'controller'):
        tuned = {n: vals[node][n] for n in names.get(node, [])}
        if tuned:
            doc[node] = {'ros__parameters': tuned}
    path.write_text('# ndsmc-tune result: the tuned values only (use it after the config '
                    'files)\n' + yaml.safe_dump(doc, sort_keys=False))


def _write_params_dir(d: pathlib.Path, prob: 'Problem', vals) -> None:
    """Write a complete parameter directory for ``run_loop.sh --params-dir``: start + tuned."""
    d.mkdir(exist_ok=True)
    docs = {'common': {params.COMMON_SECTION: params.as_ros_values(prob.common)},
            'plant_sim': {'plant_sim': params.as_ros_values(prob.plant)},
            'neural_observer': {'neural_observer': vals['neural_observer']},
            'controller': {'controller': vals['controller']}}
    for name, doc in docs.items():
        body = {sec: {'ros__parameters': {k: (list(v) if isinstance(v, tuple) else v)
                                          for k, v in values.items()}}
                for sec, values in doc.items()}
        (d / f'{name}.yaml').write_text('# ndsmc-tune: the start parameters with the tuned '
                                        'values\n' + yaml.safe_dump(body, sort_keys=False))


def _map(out: pathlib.Path, prob: Problem, y: np.ndarray, name: str) -> None:
    from . import sweep_plots
    rows = []
    for (a, b), yi in zip(prob.x0s, y):
        st = ('diverged' if not np.isfinite(yi) else
              'converged' if yi <= CONVERGED_Y else 'not_converged')
        rows.append({'x0_1': str(a), 'x0_2': str(b), 'status': st, 'y_tail_max': str(yi)})
    tmp = out / f'.{name}'
    tmp.mkdir(exist_ok=True)
    path = sweep_plots.convergence_map(rows, f'{prob.mode} {name}', tmp, CONVERGED_Y)
    path.replace(out / f'convergence_{name}.png')
    tmp.rmdir()


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='ndsmc-tune', description='Tune gains over a grid of initial states by '
        'differential evolution on the batch engine (docs/sweep.md).')
    ap.add_argument('--mode', required=True, choices=params.MODES, help='controller mode')
    ap.add_argument('--plant', metavar='MODEL', help='plant model (docs/plants.md; '
                    "default: the parameter files' model)")
    ap.add_argument('--params', nargs='+', default=[], metavar='FILE',
                    help='ROS 2 parameter files, merged in order (the start)')
    ap.add_argument('--x0-grid', required=True, metavar='LO:HI:N',
                    help='the N x N grid of initial states on [LO, HI]^2')
    ap.add_argument('--tune', metavar='NAME[,NAME...]',
                    help="gains to tune (default: the mode's law gains, h1, h2, eta, rho)")
    ap.add_argument('--budget', type=int, default=400,
                    help='candidate evaluations (default 400; each runs the whole grid)')
    ap.add_argument('--seed', type=int, default=0, help='seed (default 0)')
    ap.add_argument('--duration', type=float, help='seconds per run (default: the '
                    'plant parameter duration, 10)')
    ap.add_argument('--progress', choices=('auto', 'always', 'never'), default='auto')
    ap.add_argument('--out', required=True, help='output directory')
    return ap


def main(argv: Optional[List[str]] = None) -> int:
    args = _parser().parse_args(_join_negative(list(sys.argv[1:] if argv is None else argv)))
    try:
        names = ([n.strip() for n in args.tune.split(',') if n.strip()] if args.tune
                 else list(DEFAULT_TUNE[args.mode]))
        if not names:
            raise TuneError('--tune: expected at least one gain name')
        prob = Problem(args.mode, args.params, args.plant, args.x0_grid, names, args.duration)
        n = len(prob.vars)
        per_gen = POPSIZE * n
        if args.budget < 2 * per_gen:
            raise TuneError(f'--budget: {args.budget} is less than two generations of '
                            f'{per_gen} candidates ({POPSIZE} per tuned number, {n} numbers)')
    except (TuneError, SweepError, params.ParameterError) as exc:
        print(f'ndsmc-tune: {exc}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    generations = args.budget // per_gen - 1
    enabled = {'auto': None, 'always': True, 'never': False}[args.progress]
    prog = Progress(generations + 1, enabled=enabled)
    history: List[Dict[str, Any]] = []
    best = {'J': math.inf, 'z': np.log10(prob.start)}
    evals = [0]

    def objective(Z):
        r = prob.evaluate(Z)
        evals[0] += Z.shape[1]
        i = int(np.argmin(r['J']))
        if r['J'][i] < best['J']:
            best['J'], best['z'] = float(r['J'][i]), Z[:, i].copy()
        return r['J']

    def callback(intermediate_result):
        z = best['z']
        history.append(dict({'generation': len(history), 'evaluations': evals[0],
                             'best_J': best['J']},
                            **{label: float(10.0 ** zi)
                               for (label, *_), zi in zip(prob.vars, z)}))
        prog.update(1, f"best J {best['J']:.4g}")

    t0 = time.perf_counter()
    before = prob.evaluate(np.log10(prob.start)[:, None])
    scipy.optimize.differential_evolution(
        objective, prob.bounds, x0=np.log10(prob.start), seed=args.seed, popsize=POPSIZE,
        maxiter=generations, vectorized=True, updating='deferred', polish=False, tol=0.0,
        callback=callback)
    wall = time.perf_counter() - t0
    after = prob.evaluate(best['z'][:, None])
    vals = prob.values(best['z'])
    tuned_names: Dict[str, List[str]] = {}
    for _, node, spec, _ in prob.vars:
        if spec.name not in tuned_names.setdefault(node, []):
            tuned_names[node].append(spec.name)
    _write_yaml(out / 'best.yaml', vals, tuned_names)
    _write_params_dir(out / 'params', prob, vals)
    with open(out / 'history.csv', 'w', newline='', encoding='utf-8') as fh:
        cols = ['generation', 'evaluations', 'best_J'] + [v[0] for v in prob.vars]
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(history)
    summary = {
        'mode': args.mode, 'plant': prob.plant.model, 'x0_grid': args.x0_grid,
        'runs_per_candidate': len(prob.x0s), 'duration_s': prob.duration,
        'seed': args.seed, 'budget': args.budget, 'evaluations': evals[0],
        'generations': len(history), 'wall_s': wall,
        'objective': {'formula': 'max y_tail_max + W_TV * max v_tail_tv; diverged: '
                      f'{J_DIVERGED:g} + diverged share; refused: {J_REFUSED:g}',
                      'W_TV': W_TV, 'before': float(before['J'][0]),
                      'after': float(after['J'][0])},
        'tuned': {label: {'before': float(v0), 'after': float(10.0 ** z),
                          'bounds': [float(10.0 ** a), float(10.0 ** b)]}
                  for (label, *_), v0, z, (a, b) in zip(prob.vars, prob.start, best['z'],
                                                        prob.bounds)},
        'before': summary_of(before['y_tail_max'][0], before['v_tail_tv'][0]),
        'after': summary_of(after['y_tail_max'][0], after['v_tail_tv'][0]),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    _map(out, prob, before['y_tail_max'][0], 'before')
    _map(out, prob, after['y_tail_max'][0], 'after')
    b, a = summary['before'], summary['after']
    print(f"ndsmc-tune {args.mode} on {prob.plant.model}: J {summary['objective']['before']:.4g}"
          f" -> {summary['objective']['after']:.4g}, converged {b['converged']}/{b['runs']} "
          f"-> {a['converged']}/{a['runs']}, {evals[0]} candidates in {wall:.1f} s -> {out}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
