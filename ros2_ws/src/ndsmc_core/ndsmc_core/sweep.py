"""``ndsmc-sweep``: many closed-loop runs over grids or seeded random draws of parameters.

    ndsmc-sweep --mode MODE [--mode ...] [--params FILE ...] [--x0-grid LO:HI:N]
                [--grid NAME=V1,V2,... | NAME=LO:HI:N] [--random NAME=uniform:LO:HI ...]
                [--samples N] [--seed S] [--spec SWEEP.yaml] [--duration T]
                [--engine batch|scalar] [--chunk N] [--scheduler ADDRESS]
                [--converged-y 0.01] [--no-figures] --out DIR

Parameters are named by ROS name, optionally with the node (``controller.h1``,
``neural_observer.eta``, ``plant_sim.model``, ``controller.dsmc.k``); a bare name that is
unique over the three nodes is enough (``h1``, ``eta``, ``x0``, ``model``, ``matched``).
Grid values are the cartesian product; ``--x0-grid -2.5:2.5:11`` is the 11 x 11 square
of initial states. Random draws (``uniform:LO:HI``, ``loguniform:LO:HI``,
``choice:A,B``; ``x0`` draws both components) take ``--samples`` seeded draws, each
combined with every grid point. Every parameter set is validated like a parameter file
(exit 2 naming the parameter, value and rule).

The spec YAML holds the same keys::

    modes: [smc, dsmc, dsmc_ltro]
    params: [config/controller.yaml]
    duration: 10
    grid: {x0: '-2.5:2.5:11', controller.h1: [0.5, 2.0]}
    random: {samples: 50, seed: 1, draws: {eta: 'loguniform:0.5:8'}}
    converged_y: 0.01

Outputs in DIR: ``runs.csv`` (one row per run: run, mode, status, diverged_t, the
parameters with ``x0_1, x0_2``, every metric of :data:`batch.METRIC_KEYS`),
``summary.json`` (per mode: runs, converged, converged_share, not_converged, diverged,
quantiles of every metric over the runs that did not diverge, wall_s) and, unless
``--no-figures``, PNG figures from :mod:`ndsmc_analysis.sweep_plots` (imported only
then, so ndsmc_core needs no matplotlib). A run is ``converged`` when it did not diverge
and y_tail_max <= --converged-y, ``diverged`` when it went non-finite (the scalar loop's
NonFiniteError; the sweep goes on), else ``not_converged``.

Exit status: 0 done, 2 bad usage or parameter (nothing run).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import pathlib
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import yaml

from . import batch, loop, metrics, params
from .cli import _atomic_write, load_all
from .errors import NonFiniteError

__all__ = ['main', 'SweepError', 'resolve_name', 'build_runs', 'run_sweep', 'QUANTILES']

NODES = ('plant_sim', 'neural_observer', 'controller')
QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
STATUS = ('converged', 'not_converged', 'diverged')


class SweepError(ValueError):
    """Bad sweep input (message: what was wrong and what was expected)."""


# ------------------------------------------------------------------------ parameters

def _spec_index() -> Dict[str, List[Tuple[str, params.ParamSpec]]]:
    idx: Dict[str, List[Tuple[str, params.ParamSpec]]] = {}
    for node in NODES:
        for spec in params.SPECS[node]:
            if spec in params.COMMON_SPECS:
                continue
            idx.setdefault(spec.name, []).append((node, spec))
    return idx


def resolve_name(name: str) -> Tuple[str, params.ParamSpec]:
    """(node, spec) of ``node.param`` or a bare parameter name unique over the nodes.

    Raises
    ------
    SweepError
    """
    idx = _spec_index()
    for node in NODES:
        if name.startswith(node + '.'):
            bare = name[len(node) + 1:]
            for n, spec in idx.get(bare, []):
                if n == node:
                    return node, spec
            own = sorted(s.name for s in params.SPECS[node] if s not in params.COMMON_SPECS)
            raise SweepError(f"unknown parameter '{name}': {node} has no parameter '{bare}' "
                             f"(expected one of {', '.join(own)})")
    if name in idx and len(idx[name]) == 1:
        return idx[name][0]
    if name in idx:
        raise SweepError(f"parameter '{name}' is ambiguous: prefix the node "
                         f"({', '.join(n + '.' + name for n, _ in idx[name])})")
    raise SweepError(f"unknown parameter '{name}' (expected NODE.NAME or one of "
                     f"{', '.join(sorted(idx))})")


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise SweepError(f'{what}: {text!r} is not a number') from None
    if not math.isfinite(v):
        raise SweepError(f'{what}: {text!r} is not finite')
    return v


def parse_range(text: str, what: str) -> List[float]:
    """``LO:HI:N`` -> N evenly spaced values (N >= 1 integer, LO <= HI)."""
    parts = str(text).split(':')
    if len(parts) != 3:
        raise SweepError(f'{what}: {text!r} is not LO:HI:N (e.g. -2.5:2.5:11)')
    lo, hi = _number(parts[0], what), _number(parts[1], what)
    try:
        n = int(parts[2])
    except ValueError:
        raise SweepError(f'{what}: N in {text!r} is not an integer') from None
    if n < 1 or hi < lo or (n == 1 and hi != lo):
        raise SweepError(f'{what}: {text!r} needs N >= 1 and LO <= HI (LO = HI when N = 1)')
    return [float(v) for v in np.linspace(lo, hi, n)]


def _grid_values(name: str, spec: params.ParamSpec, raw: Any) -> List[Any]:
    what = f'grid {name}'
    if spec.name == 'x0':
        if isinstance(raw, str):
            axis = parse_range(raw, what)
            return [(a, b) for a in axis for b in axis]
        vals = list(raw)
        if not all(hasattr(v, '__len__') and len(v) == 2 for v in vals):
            raise SweepError(f"{what}: expected 'LO:HI:N' or a list of [x1, x2] pairs")
        return [tuple(v) for v in vals]
    if isinstance(raw, str) and raw.count(':') == 2 and spec.type == 'float':
        return parse_range(raw, what)
    if isinstance(raw, str):
        items = [s for s in raw.split(',') if s != '']
    elif isinstance(raw, (list, tuple)):
        items = list(raw)
    else:
        items = [raw]
    if not items:
        raise SweepError(f'{what}: no values')
    out = []
    for it in items:
        out.append(_coerce(spec, it, what))
    return out


def _coerce(spec: params.ParamSpec, value: Any, what: str) -> Any:
    if isinstance(value, str):
        if spec.type == 'float':
            return _number(value, what)
        if spec.type == 'bool':
            low = value.strip().lower()
            if low not in ('true', 'false'):
                raise SweepError(f'{what}: {value!r} is not true or false')
            return low == 'true'
        if spec.type == 'float_array':
            return [_number(v, what) for v in value.split(';')]
    return value


def _draw(name: str, spec: params.ParamSpec, desc: Any, rng: np.random.Generator, n: int):
    what = f'random {name}'
    text = str(desc)
    kind, _, rest = text.partition(':')
    if kind in ('uniform', 'loguniform'):
        parts = rest.split(':')
        if len(parts) != 2:
            raise SweepError(f"{what}: expected '{kind}:LO:HI', got {text!r}")
        lo, hi = _number(parts[0], what), _number(parts[1], what)
        if not hi > lo or (kind == 'loguniform' and lo <= 0.0):
            raise SweepError(f'{what}: needs LO < HI' + (' and LO > 0' if kind == 'loguniform'
                                                         else '') + f', got {text!r}')
        size = (n, 2) if spec.name == 'x0' else (n,)
        u = rng.uniform(0.0, 1.0, size)
        v = lo + (hi - lo) * u if kind == 'uniform' else np.exp(
            math.log(lo) + (math.log(hi) - math.log(lo)) * u)
        return [tuple(float(a) for a in r) for r in v] if spec.name == 'x0' else [
            float(a) for a in v]
    if kind == 'choice':
        opts = [_coerce(spec, s, what) for s in rest.split(',') if s != '']
        if not opts:
            raise SweepError(f"{what}: expected 'choice:A,B,...'")
        return [opts[i] for i in rng.integers(0, len(opts), n)]
    raise SweepError(f"{what}: expected uniform:LO:HI, loguniform:LO:HI or choice:A,B; "
                     f'got {text!r}')


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a sweep: its swept values and validated parameters."""

    index: int
    mode: str
    values: Tuple[Tuple[str, Any], ...]
    plant: params.PlantParams
    observer: params.ObserverParams
    controller: params.ControllerParams


def build_runs(modes: Sequence[str], files: Sequence[str], grid: Dict[str, Any],
               draws: Dict[str, Any], samples: int, seed: int) -> Tuple[List[Run], list]:
    """Every run of the sweep, validated. Returns (runs, swept names in column order).

    Raises
    ------
    SweepError, params.ParameterError
    """
    _, plant, obs, ctrl = load_all(list(files))
    axes = []
    names = []
    for name, raw in grid.items():
        node, spec = resolve_name(name)
        axes.append([(node, spec, v) for v in _grid_values(name, spec, raw)])
        names.append((node, spec))
    rnd: List[List[Tuple[str, params.ParamSpec, Any]]] = []
    if draws:
        if samples < 1:
            raise SweepError(f'--samples: need >= 1 random draws, got {samples}')
        rng = np.random.default_rng(seed)
        cols = []
        for name, desc in draws.items():
            node, spec = resolve_name(name)
            if (node, spec) in names:
                raise SweepError(f"parameter '{name}' is both on the grid and drawn")
            cols.append([(node, spec, v) for v in _draw(name, spec, desc, rng, samples)])
            names.append((node, spec))
        rnd = [list(r) for r in zip(*cols)]
    combos = [list(c) for c in itertools.product(*axes)] if axes else [[]]
    if rnd:
        combos = [c + r for c in combos for r in rnd]
    runs = []
    base = {'plant_sim': params.as_ros_values(plant), 'neural_observer':
            params.as_ros_values(obs), 'controller': params.as_ros_values(ctrl)}
    builders = {'plant_sim': params.plant_params, 'neural_observer': params.observer_params,
                'controller': params.controller_params}
    cache: Dict[tuple, Any] = {}
    for mode in modes:
        for combo in combos:
            vals = {n: dict(v) for n, v in base.items()}
            vals['controller']['mode'] = mode
            for node, spec, v in combo:
                vals[node][spec.name] = list(v) if isinstance(v, tuple) else v
            built = {}
            for node in NODES:
                key = (node, repr(sorted(vals[node].items())))
                if key not in cache:
                    src = 'sweep run with ' + ', '.join(
                        f'{n}.{s.name}={v!r}' for n, s, v in combo) if combo else 'sweep'
                    cache[key] = builders[node](vals[node], src)
                built[node] = cache[key]
            runs.append(Run(len(runs), mode, tuple((f'{n}.{s.name}', v) for n, s, v in combo),
                            built['plant_sim'], built['neural_observer'], built['controller']))
    return runs, names


# -------------------------------------------------------------------------- running

def run_chunk(runs: Sequence[Run], duration: float, engine: str,
              common: Optional[params.CommonParams] = None) -> Dict[str, Any]:
    """Run one chunk (one mode) and return metrics arrays, diverged flags and times.

    ``engine='batch'`` advances the chunk together (:func:`batch.simulate`), ``'scalar'``
    runs ``loop.ClosedLoop`` per run; a NonFiniteError marks the run diverged.
    """
    common = common or params.CommonParams()
    n = len(runs)
    if engine == 'batch':
        p = batch.members([r.plant for r in runs], [r.observer for r in runs],
                          [r.controller for r in runs], [common] * n)
        res = batch.simulate(p, duration)
        dt = np.where(res.diverged, res.diverged_step * common.dt, np.nan)
        return {'metrics': {k: res.metrics[k].tolist() for k in batch.METRIC_KEYS},
                'diverged': res.diverged.tolist(), 'diverged_t': dt.tolist()}
    out = {k: [] for k in batch.METRIC_KEYS}
    div, dts = [], []
    for r in runs:
        cl = loop.build(common, r.plant, r.observer, r.controller)
        try:
            sig = cl.run(duration)
        except NonFiniteError:
            # the step where it failed: the loop stops there; re-run is not needed to
            # know it diverged, but the time is part of the record
            div.append(True)
            dts.append(_diverged_t(cl, duration, common.dt))
            for k in out:
                out[k].append(math.nan)
            continue
        m = metrics.compute_metrics(sig, r.mode, duration=duration,
                                    gains=metrics.surface_gains(r.controller))
        div.append(False)
        dts.append(math.nan)
        for k in out:
            out[k].append(math.nan if m[k] is None else float(m[k]))
    return {'metrics': out, 'diverged': div, 'diverged_t': dts}


def _diverged_t(cl, duration: float, dt: float) -> float:
    """Time of the failing step of a scalar run (bisection on the run length)."""
    lo, hi = 0, int(round(duration / dt))       # lo steps succeed, hi steps fail
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            cl.run(mid * dt)
            lo = mid
        except NonFiniteError:
            hi = mid
    return lo * dt


class Progress:
    """A progress bar on stderr, silent when stderr is not a terminal."""

    def __init__(self, total: int, stream=None, enabled: Optional[bool] = None):
        self.total = max(total, 1)
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.done = 0
        self.t0 = time.perf_counter()

    def update(self, n: int, label: str = '') -> None:
        self.done += n
        if not self.enabled:
            return
        frac = self.done / self.total
        bar = '#' * int(30 * frac)
        el = time.perf_counter() - self.t0
        self.stream.write(f'\r[{bar:<30}] {self.done}/{self.total} runs {el:6.1f} s {label}')
        if self.done >= self.total:
            self.stream.write('\n')
        self.stream.flush()


def run_sweep(runs: Sequence[Run], duration: float, engine: str = 'batch', chunk: int = 2000,
              scheduler: Optional[str] = None, progress: Optional[Progress] = None,
              common: Optional[params.CommonParams] = None):
    """Run every run in chunks of one mode; return (results per run index, wall_s per mode).

    With ``scheduler`` the chunks are submitted to that dask.distributed scheduler.
    """
    by_mode: Dict[str, List[Run]] = {}
    for r in runs:
        by_mode.setdefault(r.mode, []).append(r)
    chunks = []
    for mode, rs in by_mode.items():
        size = chunk if engine == 'batch' else max(1, min(chunk, 50))
        for i in range(0, len(rs), size):
            chunks.append((mode, rs[i:i + size]))
    results: Dict[int, dict] = {}
    wall: Dict[str, float] = {m: 0.0 for m in by_mode}

    def take(mode, rs, out, sec):
        wall[mode] += sec
        for j, r in enumerate(rs):
            results[r.index] = {'metrics': {k: v[j] for k, v in out['metrics'].items()},
                                'diverged': out['diverged'][j],
                                'diverged_t': out['diverged_t'][j]}
        if progress is not None:
            progress.update(len(rs), mode)

    if scheduler is None:
        for mode, rs in chunks:
            t0 = time.perf_counter()
            out = run_chunk(rs, duration, engine, common)
            take(mode, rs, out, time.perf_counter() - t0)
        return results, wall
    from distributed import Client
    t_start = time.perf_counter()
    with Client(scheduler, set_as_default=False) as client:
        futs = {}
        for mode, rs in chunks:
            f = client.submit(_timed_chunk, rs, duration, engine, common, pure=False)
            futs[f] = (mode, rs)
        # in submission order (the cluster runs them in parallel meanwhile); a chunk
        # that raised re-raises here
        for f, (mode, rs) in futs.items():
            out, sec = client.gather(f)
            take(mode, rs, out, sec)
    # per-mode wall_s is the compute time of its chunks; the cluster's elapsed time
    # is reported separately by the caller
    wall['_elapsed'] = time.perf_counter() - t_start
    return results, wall


def _timed_chunk(rs, duration, engine, common):
    t0 = time.perf_counter()
    out = run_chunk(rs, duration, engine, common)
    return out, time.perf_counter() - t0


# -------------------------------------------------------------------------- writing

def status_of(res: dict, converged_y: float) -> str:
    if res['diverged']:
        return 'diverged'
    y = res['metrics']['y_tail_max']
    return 'converged' if (y is not None and y <= converged_y) else 'not_converged'


def _columns(names) -> List[str]:
    cols = []
    for node, spec in names:
        if spec.name == 'x0':
            continue
        if spec.type == 'float_array':
            cols += [f'{node}.{spec.name}_{i + 1}' for i in range(spec.length or 1)]
        else:
            cols.append(f'{node}.{spec.name}')
    return cols


def _cell(v) -> str:
    if v is None:
        return ''
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return '' if not math.isfinite(v) else repr(v)
    return str(v)


def write_outputs(out: pathlib.Path, runs: Sequence[Run], names, results, wall,
                  converged_y: float, meta: dict) -> dict:
    """runs.csv and summary.json; returns the summary."""
    pcols = _columns(names)
    header = (['run', 'mode', 'status', 'diverged_t', 'x0_1', 'x0_2', 'model', 'matched',
               'mismatched'] + [c for c in pcols if c not in (
                   'plant_sim.model', 'plant_sim.matched', 'plant_sim.mismatched')]
              + list(batch.METRIC_KEYS))
    lines = [','.join(header)]
    for r in runs:
        res = results[r.index]
        vals = dict(r.values)
        row = {'run': r.index, 'mode': r.mode, 'status': status_of(res, converged_y),
               'diverged_t': res['diverged_t'], 'x0_1': r.plant.x0[0], 'x0_2': r.plant.x0[1],
               'model': r.plant.model, 'matched': r.plant.matched,
               'mismatched': r.plant.mismatched}
        for node, spec in names:
            key = f'{node}.{spec.name}'
            if spec.name == 'x0' or key in row:
                continue
            v = vals[key]
            if spec.type == 'float_array':
                for i, e in enumerate(v):
                    row[f'{key}_{i + 1}'] = float(e)
            else:
                row[key] = v
        row.update(res['metrics'])
        lines.append(','.join(_cell(row.get(c)) for c in header))
    _atomic_write(out / 'runs.csv', '\n'.join(lines) + '\n')
    summary = {'meta': meta, 'modes': {}}
    for mode in dict.fromkeys(r.mode for r in runs):
        rs = [results[r.index] for r in runs if r.mode == mode]
        st = [status_of(x, converged_y) for x in rs]
        n = len(rs)
        q = {}
        for k in batch.METRIC_KEYS:
            a = np.array([x['metrics'][k] for x in rs if not x['diverged']], dtype=float)
            a = a[np.isfinite(a)]
            q[k] = ({f'p{int(round(p * 100))}': float(np.quantile(a, p)) for p in QUANTILES}
                    if a.size else None)
        conv = st.count('converged')
        summary['modes'][mode] = {
            'runs': n, 'converged': conv, 'converged_share': conv / n if n else None,
            'not_converged': st.count('not_converged'), 'diverged': st.count('diverged'),
            'wall_s': wall.get(mode), 'quantiles': q}
    _atomic_write(out / 'summary.json', json.dumps(summary, indent=2) + '\n')
    return summary


# ------------------------------------------------------------------------------ CLI

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ndsmc-sweep', description=(
        'Many offline closed-loop runs over grids or seeded random draws of parameters '
        '(batch engine), with runs.csv, summary.json and figures.'))
    p.add_argument('--spec', metavar='YAML', help='sweep spec file (flags add to it)')
    p.add_argument('--mode', action='append', default=[],
                   help="controller mode (repeatable, comma separated or 'all')")
    p.add_argument('--params', metavar='FILE', nargs='+', action='extend', default=[],
                   help='ROS 2 parameter files, merged in order (the base of every run)')
    p.add_argument('--x0-grid', metavar='LO:HI:N',
                   help='the N x N grid of initial states on [LO, HI]^2')
    p.add_argument('--grid', metavar='NAME=VALUES', action='append', default=[],
                   help='a grid axis: NAME=V1,V2,... or NAME=LO:HI:N (repeatable)')
    p.add_argument('--random', metavar='NAME=DIST', action='append', default=[],
                   help='a random draw: NAME=uniform:LO:HI, loguniform:LO:HI or '
                        'choice:A,B (repeatable)')
    p.add_argument('--samples', type=int, default=None, help='random draws (default 100)')
    p.add_argument('--seed', type=int, default=None, help='seed of the draws (default 0)')
    p.add_argument('--duration', type=float, default=None,
                   help='seconds per run (default: the plant parameter duration, 10)')
    p.add_argument('--engine', choices=('batch', 'scalar'), default='batch')
    p.add_argument('--chunk', type=int, default=2000, help='runs per batch (default 2000)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='dask.distributed scheduler address: run the chunks there')
    p.add_argument('--converged-y', type=float, default=None,
                   help='converged when y_tail_max <= this (default 0.01)')
    p.add_argument('--no-figures', action='store_true', help='write no figures')
    p.add_argument('--progress', choices=('auto', 'always', 'never'), default='auto',
                   help='progress bar on stderr (auto: when stderr is a terminal)')
    p.add_argument('--out', required=True, help='output directory')
    return p


def _kv(items: Sequence[str], flag: str) -> Dict[str, str]:
    out = {}
    for it in items:
        name, sep, val = it.partition('=')
        if not sep or not name or not val:
            raise SweepError(f'{flag}: {it!r} is not NAME=VALUES')
        out[name.strip()] = val.strip()
    return out


def _load_spec(path: str) -> dict:
    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise SweepError(f'{path}: cannot read sweep spec: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise SweepError(f'{path}: not valid YAML: {exc}') from None
    doc = {} if doc is None else doc
    if not isinstance(doc, dict):
        raise SweepError(f'{path}: expected a mapping with keys modes, params, duration, '
                         'grid, random, converged_y')
    unknown = set(doc) - {'modes', 'params', 'duration', 'grid', 'random', 'converged_y',
                          'engine', 'chunk'}
    if unknown:
        raise SweepError(f'{path}: unknown keys {sorted(unknown)} (expected modes, params, '
                         'duration, grid, random, converged_y, engine, chunk)')
    for key in ('grid', 'random'):
        if key in doc and not isinstance(doc[key], dict):
            raise SweepError(f'{path}: {key} must be a mapping')
    return doc


def _modes(raw: Sequence[str]) -> List[str]:
    out: List[str] = []
    for item in raw:
        for m in str(item).split(','):
            m = m.strip()
            if m == 'all':
                out += [x for x in params.MODES if x not in out]
            elif m in params.MODES:
                if m not in out:
                    out.append(m)
            elif m:
                raise SweepError(f"--mode: {m!r} is not one of {', '.join(params.MODES)}, all")
    return out


def _join_negative(argv: Sequence[str]) -> List[str]:
    """``--x0-grid -2.5:2.5:11`` -> ``--x0-grid=-2.5:2.5:11``.

    argparse takes a value that starts with '-' and is not a plain number for an option.
    """
    out: List[str] = []
    it = iter(argv)
    for a in it:
        if a in _VALUE_FLAGS:
            nxt = next(it, None)
            if nxt is None:
                out.append(a)
            else:
                out.append(f'{a}={nxt}')
        else:
            out.append(a)
    return out


_VALUE_FLAGS = ('--x0-grid', '--grid', '--random')


def main(argv: Optional[List[str]] = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(_join_negative(raw))
    try:
        spec = _load_spec(args.spec) if args.spec else {}
        modes = _modes(list(spec.get('modes', [])) + args.mode) or ['dsmc']
        files = [str(f) for f in spec.get('params', [])] + args.params
        grid = dict(spec.get('grid', {}) or {})
        if args.x0_grid:
            grid['x0'] = args.x0_grid
        grid.update(_kv(args.grid, '--grid'))
        rnd = dict(spec.get('random', {}) or {})
        draws = dict(rnd.get('draws', {}) or {})
        draws.update(_kv(args.random, '--random'))
        samples = args.samples if args.samples is not None else int(rnd.get('samples', 100))
        seed = args.seed if args.seed is not None else int(rnd.get('seed', 0))
        conv_y = args.converged_y if args.converged_y is not None else float(
            spec.get('converged_y', 0.01))
        if not (math.isfinite(conv_y) and conv_y > 0):
            raise SweepError(f'--converged-y: {conv_y!r} must be finite and > 0')
        if args.chunk < 1:
            raise SweepError(f'--chunk: {args.chunk} must be >= 1')
        common, plant, _, _ = load_all(files)
        duration = args.duration if args.duration is not None else float(
            spec.get('duration', plant.duration))
        params.PLANT_SPECS[[s.name for s in params.PLANT_SPECS].index('duration')] \
            .validate(duration, '--duration')
        runs, names = build_runs(modes, files, grid, draws, samples, seed)
    except (SweepError, params.ParameterError) as exc:
        print(f'ndsmc-sweep: {exc}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    enabled = {'auto': None, 'always': True, 'never': False}[args.progress]
    prog = Progress(len(runs), enabled=enabled)
    t0 = time.perf_counter()
    results, wall = run_sweep(runs, duration, args.engine, args.chunk, args.scheduler, prog,
                              common)
    meta = {'argv': raw, 'engine': args.engine,
            'duration_s': duration, 'converged_y': conv_y, 'runs': len(runs),
            'params': files, 'grid': {k: v for k, v in grid.items()},
            'random': {'samples': samples, 'seed': seed, 'draws': draws} if draws else None,
            'scheduler': args.scheduler, 'wall_s_total': time.perf_counter() - t0}
    summary = write_outputs(out, runs, names, results, wall, conv_y, meta)
    if not args.no_figures:
        try:
            from ndsmc_analysis import sweep_plots
        except ImportError as exc:
            print(f'ndsmc-sweep: no figures ({exc}); runs.csv and summary.json written',
                  file=sys.stderr)
        else:
            sweep_plots.write_figures(out, converged_y=conv_y)
    for mode, s in summary['modes'].items():
        q = s['quantiles']['y_tail_max']
        med = f"{q['p50']:.3g}" if q else 'n/a'
        print(f"ndsmc-sweep {mode}: {s['converged']}/{s['runs']} converged, "
              f"{s['diverged']} diverged, median y_tail {med}, {s['wall_s']:.1f} s -> {out}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
