"""``ndsmc-sim``: the offline closed loop, metrics.json and samples.csv.

    ndsmc-sim --mode {smc,dsmc,dsmc_ltro,all} [--params FILE ...] [--duration 10] [--out DIR]
              [--schedule 'T: name=value' ...]
    ndsmc-sim --scenario FILE [--seed N] [--mode M] [--params FILE ...] [--out DIR]

Without --params the paper defaults are used (== config/). With --params the files are
merged in order like ROS does (each file: the ``/**`` section, then the node's own).
--mode overrides the controller's ``mode`` parameter (the mode the run starts in).
``--schedule`` replaces the ``schedule`` parameter of the files (ndsmc_core.schedule):
with a schedule, ``events.json`` lists every applied change (time, step, what, and
for a switch the command jump) and ``metrics.json`` gets a ``segments`` entry (metrics
per segment between changes, ``metrics.segments``). Exit status: 0 ok, 2 bad
parameter or usage (nothing written), 1 the run went non-finite (nothing written).
Files are written to temporary names and renamed, so a reader never sees half a file.

``--scenario`` runs the nodes' own code (``ndsmc_core.runners``) on the simulated graph
(``ndsmc_core.simgraph``) under the file's timing and faults (docs/scenarios.md):
``samples.csv`` has one row per sample, published or not (t, stamp, x1, x2, the command
v the plant held, the stamp of that command, stale, published), ``metrics.json`` the
run's figures and each fault's recovery (``simgraph.summarise``), ``events.json`` the
faults and every warning the nodes logged. ``--seed`` replaces the file's seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import signal
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

import numpy as np

from . import loop, metrics, params
from .errors import NonFiniteError

SUMMARY_KEYS = ('y_tail_max', 's1_tail_max', 's2_tail_max', 's1_true_tail_max',
                's2_true_tail_max', 'v_tail_tv', 'v_max_abs',
                'obs_err_tail_max', 'reach_time_s1', 'reach_time_s2')


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='ndsmc-sim', description='Offline closed loop of ndsmc (plant, neural observer, '
        'controller) with the metrics of metrics.md.')
    p.add_argument('--mode', choices=params.MODES + ('all',), default=None,
                   help="controller mode (default: the parameter files' mode, dsmc); "
                        'all = the three, into OUT/<mode>/')
    p.add_argument('--params', metavar='FILE', nargs='+', action='extend', default=[],
                   help='ROS 2 parameter files, merged in order')
    p.add_argument('--duration', type=float, default=None,
                   help='seconds (default: the plant parameter duration, 10)')
    p.add_argument('--out', default='out/sim', help='output directory (default out/sim)')
    p.add_argument('--schedule', metavar='ENTRY', nargs='+', default=None,
                   help="timed live changes, e.g. '5.0: mode=dsmc_ltro' '12.0: h1=3.0' "
                        '(replaces the schedule parameter of the files)')
    p.add_argument('--scenario', metavar='FILE', default=None,
                   help='run a scenario file (timing and faults, docs/scenarios.md) on the '
                        'simulated graph')
    p.add_argument('--seed', type=int, default=None,
                   help="with --scenario: the seed (default: the file's)")
    return p


def load_all(files: Sequence[str]):
    """(CommonParams, PlantParams, ObserverParams, ControllerParams) from files or defaults.

    Raises
    ------
    ParameterError
    """
    common = params.common_params(params.load(files, params.COMMON_SECTION),
                                  files[-1] if files else '<defaults>')
    src = ', '.join(files) if files else '<defaults>'
    plant = params.plant_params(params.load(files, 'plant_sim'), src)
    obs = params.observer_params(params.load(files, 'neural_observer'), src)
    ctrl = params.controller_params(params.load(files, 'controller'), src)
    return common, plant, obs, ctrl


def write_csv(path: pathlib.Path, signals: Dict[str, np.ndarray]) -> None:
    """Write columns with a header row, every float as repr (round-trips exactly)."""
    cols = list(signals)
    rows = zip(*(np.asarray(signals[c], dtype=float).tolist() for c in cols))
    text = ','.join(cols) + '\n' + ''.join(','.join(map(repr, r)) + '\n' for r in rows)
    _atomic_write(path, text)


def _atomic_write(path: pathlib.Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + path.name + '.', dir=str(path.parent))
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def run_mode(mode: str, common, plant, obs, ctrl, duration: Optional[float]):
    """Run one closed loop; return (signals, metrics dict, seconds, events).

    Raises
    ------
    ParameterError
        The schedule does not fit the parameters of this mode.
    """
    ctrl = dataclasses.replace(ctrl, mode=mode)
    cl = loop.build(common, plant, obs, ctrl)
    t0 = time.perf_counter()
    sig = cl.run(duration)
    elapsed = time.perf_counter() - t0
    T = duration if duration is not None else plant.duration
    m = metrics.compute_metrics(sig, mode, duration=T, gains=metrics.surface_gains(ctrl))
    if cl.schedule:
        m['segments'] = metrics.segments(sig, cl.events, mode, duration=T, controller=ctrl)
    return sig, m, elapsed, cl.events


def _fmt(v) -> str:
    if v is None:
        return 'null'
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def summary_line(m: dict, out: pathlib.Path, elapsed: float) -> str:
    parts = ' '.join(f'{k}={_fmt(m[k])}' for k in SUMMARY_KEYS)
    return f'ndsmc-sim {m["mode"]}: {parts} ({elapsed * 1e3:.0f} ms) -> {out}'


def table(results: Dict[str, dict]) -> str:
    keys = ('y_tail_max', 'y_iae', 's1_tail_max', 's2_tail_max', 'reach_time_s1',
            'reach_time_s2', 'v_tail_tv', 'u_tail_tv', 'v_max_abs', 'obs_err_tail_max',
            'ghat_err_tail_rms', 's1_true_tail_max', 's2_true_tail_max')
    modes = list(results)
    w = max(len(k) for k in keys)
    lines = [f'{"metric":<{w}}  ' + '  '.join(f'{m:>10}' for m in modes)]
    for k in keys:
        lines.append(f'{k:<{w}}  ' + '  '.join(f'{_fmt(results[m][k]):>10}' for m in modes))
    if 'smc' in results and 'dsmc' in results and results['dsmc']['v_tail_tv']:
        ratio = results['smc']['v_tail_tv'] / results['dsmc']['v_tail_tv']
        lines.append(f'{"v_tail_tv smc/dsmc":<{w}}  {ratio:>10.4g}')
    return '\n'.join(lines)


def run_scenario_cli(args, common, plant, obs, ctrl) -> int:
    """``--scenario``: run it, write samples.csv, metrics.json and events.json."""
    from . import scenario as _scenario, simgraph
    try:
        sc = _scenario.load(args.scenario, args.seed, common.dt)
        if args.mode == 'all':
            raise params.ParameterError('--mode all: a scenario runs one mode (its own, '
                                        'or one --mode)')
        if args.mode is not None:
            sc = dataclasses.replace(sc, mode=args.mode)
    except params.ParameterError as exc:
        print(f'ndsmc-sim: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res = simgraph.run_scenario(sc, common, plant, obs, ctrl)
    elapsed = time.perf_counter() - t0
    m = dict(simgraph.summarise(res, sc, ctrl.v_max), mode=sc.mode, seed=sc.seed,
             duration=sc.duration, scenario=str(args.scenario))
    out = pathlib.Path(args.out)
    write_csv(out / 'samples.csv', res['samples'])
    _atomic_write(out / 'metrics.json', json.dumps(m, indent=2) + '\n')
    events = {'faults': [{'kind': f.kind, 'target': f.target, 'at': f.at, 'end': f.end,
                          'options': dict(f.options)} for f in sc.faults],
              'log': [{'t': t, 'node': n, 'text': x} for t, n, x in res['log']]}
    _atomic_write(out / 'events.json', json.dumps(events, indent=2) + '\n')
    print(f'ndsmc-sim scenario {args.scenario} (seed {sc.seed}, {sc.mode}): '
          f'y_tail_max={_fmt(m["y_tail_max"])} converged={m["converged"]} '
          f'({elapsed * 1e3:.0f} ms) -> {out}')
    for f in m['faults']:
        rec = ('none before the next fault or the end' if f['recovery_s'] is None
               else f'{_fmt(f["recovery_s"])} s')
        print(f'  {f["kind"]} {f["target"]} at {f["at"]:g} s: peak |y| {_fmt(f["peak_y"])}, '
              f'outage {_fmt(f["outage_s"])} s, recovery {rec}')
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    args = _parser().parse_args(argv)
    if argv is None:
        # As a command: a closed pipe (`| head`) ends it quietly, like other tools.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    try:
        common, plant, obs, ctrl = load_all(args.params)
        if args.schedule is not None:
            spec = next(s for s in params.COMMON_SPECS if s.name == 'schedule')
            common = dataclasses.replace(common, schedule=spec.validate(args.schedule,
                                                                        '--schedule'))
        if args.duration is not None:
            params.PLANT_SPECS[[s.name for s in params.PLANT_SPECS].index('duration')] \
                .validate(args.duration, '--duration')
    except params.ParameterError as exc:
        print(f'ndsmc-sim: {exc}', file=sys.stderr)
        return 2
    if args.scenario is not None:
        return run_scenario_cli(args, common, plant, obs, ctrl)
    modes = params.MODES if args.mode == 'all' else (args.mode or ctrl.mode,)
    out = pathlib.Path(args.out)
    results = {}
    try:
        for mode in modes:
            results[mode] = run_mode(mode, common, plant, obs, ctrl, args.duration)
    except params.ParameterError as exc:
        print(f'ndsmc-sim: {exc}', file=sys.stderr)
        return 2
    except NonFiniteError as exc:
        print(f'ndsmc-sim: run abandoned, nothing written: {exc}', file=sys.stderr)
        return 1
    for mode, (sig, m, elapsed, events) in results.items():
        d = out / mode if args.mode == 'all' else out
        write_csv(d / 'samples.csv', sig)
        _atomic_write(d / 'metrics.json', json.dumps(m, indent=2) + '\n')
        if common.schedule:
            _atomic_write(d / 'events.json', json.dumps(events, indent=2) + '\n')
        print(summary_line(m, d, elapsed))
        for e in events:
            jump = f', jump {e["jump"]:+.4g} (bound {e["jump_bound"]:.4g})' \
                if e['kind'] == 'switch' else ''
            print(f'  t={e["t"]:g} s (step {e["step"]}): {e["node"]} '
                  f'{json.dumps(e["changes"])}{jump}')
    if args.mode == 'all':
        print(table({mode: r[1] for mode, r in results.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
