"""Regenerate docs/robustness.md and its figures: the robustness study of the three loops.

    bash scripts/robustness.sh          # = python scripts/robustness.py [--out out/robustness]

Every table and figure comes from an ``ndsmc-sweep`` run whose command is printed in the
document; the sweeps' full outputs (runs.csv, summary.json, all figures) stay in --out,
the figures the document shows are copied to docs/figures/robustness/.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import pathlib
import shlex
import shutil
import statistics
import sys
import time

from ndsmc_analysis import sweep
from ndsmc_core import params, scenario, simgraph
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
FIG = ROOT / 'docs' / 'figures' / 'robustness'
PAPER = 'config/variants/paper.yaml'
TIGHTER = 'config/variants/measured_start_observer.yaml'
GRID = '-2.5:2.5:11'
CONFIG = sorted(str(p) for p in (ROOT / 'config').glob('*.yaml'))
#: The timing study on the simulated graph: (label, latency band [s], late share,
#: how much later [s]); 15 s runs, converged = max |x1| over the last 5 s <= 0.02.
BANDS = (
    ('0.5-3 ms', (0.0005, 0.003), 0.0, (0.0, 0.0)),
    ('2-8 ms', (0.002, 0.008), 0.0, (0.0, 0.0)),
    ('5-20 ms', (0.005, 0.020), 0.0, (0.0, 0.0)),
    ('2-8 ms, 5 % 20-60 ms later', (0.002, 0.008), 0.05, (0.020, 0.060)),
)
TIMING_S = 15.0
#: The jitter bounds j of the square table of section 6 [s].
SQUARE_JITTERS = (0.0, 0.003, 0.0045)


def _observer(files):
    """Return (observer params, neural_observer settings) of config/ and ``files``."""
    values = params.load(CONFIG + [str(ROOT / f) for f in files], 'neural_observer')
    settings = {k: v for k, v in values.items()
                if k in {s.name for s in params.GRAPH_SPECS['neural_observer']}}
    return params.observer_params(values), settings


def _timing_run(job):
    """One run of the simulated graph: y_tail_max (inf when it diverged)."""
    files, mode, model, jitter, band, echo, x0, seed = job
    obs, settings = _observer(files)
    _label, latency, late_p, late_s = band
    sc = scenario.Scenario(mode=mode, duration=TIMING_S, seed=seed,
                           timing=scenario.Timing(jitter, latency, late_p, late_s, echo))
    plant = params.PlantParams(model=model, **({} if x0 is None else {'x0': x0}))
    res = simgraph.run_scenario(sc, plant=plant, observer=obs,
                                settings={'neural_observer': settings})
    m = simgraph.summarise(res, sc)
    return math.inf if m['diverged'] or not m['finite'] else m['y_tail_max']


def _timing_cell(ys):
    ok = [y for y in ys if y <= simgraph.CONVERGED_Y]
    lost = sum(1 for y in ys if y == math.inf)
    med = f'{statistics.median(ok):.2g}' if ok else '-'
    return f'{len(ok)}/{len(ys)}, {med}' + (f', {lost} div.' if lost else '')


def _square_x0(seed):
    """Return the seed's initial state, uniform on [-2.5, 2.5]^2."""
    rng = np.random.default_rng(10_000 + seed)
    return tuple(float(v) for v in rng.uniform(-2.5, 2.5, 2))


def timing_study(seeds: int, square_seeds: int, jobs: int):
    """Section 6: the loop under command latency and jitter on the simulated graph."""
    configs = (('dsmc', 'paper observer (before)', (PAPER,)),
               ('dsmc', 'default observer (after)', ()),
               ('dsmc', f'`{TIGHTER}`', (TIGHTER,)),
               ('dsmc_ltro', '(no neural observer in the law)', ()),
               ('smc', 'paper observer (before)', (PAPER,)),
               ('smc', 'default observer (after)', ()))
    table = [(c, b, e, s) for c in configs for b in BANDS for e in (False, True)
             for s in range(seeds)]
    square = [(c, model, j, b, s) for c in configs if c[2] != (TIGHTER,)
              for model in params.PAPER_MODELS for j in SQUARE_JITTERS
              for b in BANDS for s in range(square_seeds)]
    work = ([(files, mode, 'improved', 0.003, b, e, None, s)
             for (mode, _l, files), b, e, s in table]
            + [(files, mode, model, j, b, False, _square_x0(s), s)
               for (mode, _l, files), model, j, b, s in square])
    t0 = time.perf_counter()
    with multiprocessing.Pool(jobs) as pool:
        ys = pool.map(_timing_run, work, chunksize=8)
    took = time.perf_counter() - t0
    print(f'robustness: timing study, {len(work)} runs in {took:.0f} s', file=sys.stderr)
    per = {}
    for (c, b, e, _s), y in zip(table, ys):
        per.setdefault(('t', c, b[0], e), []).append(y)
    for (c, model, j, b, _s), y in zip(square, ys[len(table):]):
        per.setdefault(('s', c, model, j, b[0]), []).append(y)
    heads = '| observer input | ' + ' | '.join(b[0] for b in BANDS) + ' |'
    rule = '| --- |' + ' --- |' * len(BANDS)
    md = ['## 6. Under command latency and sampling jitter (the simulated graph)', '',
          f'`bash scripts/robustness.sh` ({len(work)} runs in {took:.0f} s). The runners '
          'of the nodes on the simulated graph (`ndsmc_core.simgraph`, docs/scenarios.md): '
          'the plant in continuous time, sample k at k dt + U(-j, j), each command applied a '
          'latency from the band after the sample it answers (in order, held until the '
          'next), the observer told what the plant held (*echo*, /plant/timing with '
          '`applied_from`) or not (*no echo*: it assumes `no_echo_latency_s`, two periods '
          "by default; 0 in the paper's configuration, the command from its stamp on). "
          f'{TIMING_S:g} s runs; **converged**: max |x1| over the last '
          f'{simgraph.TAIL_S:g} s <= {simgraph.CONVERGED_Y:g}. Each cell: converged / '
          'runs, median y_tail of the converged runs, runs that diverged.', '',
          f"### From the paper's x0, improved plant, jitter +-3 ms, {seeds} seeds per cell",
          '']
    for mode, label, files in configs:
        md += [f'#### {mode}, {label}', '', heads, rule]
        for e in (False, True):
            md.append(f'| {"echo" if e else "no echo"} | ' + ' | '.join(
                _timing_cell(per[('t', (mode, label, files), b[0], e)]) for b in BANDS)
                + ' |')
        md.append('')
    md += ['### Initial states, both plant models, jitter 0-4.5 ms, no echo', '',
           f'{square_seeds} seeds per cell, each from its own initial state drawn uniformly '
           'from [-2.5, 2.5]^2 (the same states in every cell).', '']
    for c in configs:
        if c[2] == (TIGHTER,):
            continue
        mode, label, files = c
        md += [f'#### {mode}, {label}', '',
               '| plant, jitter | ' + ' | '.join(b[0] for b in BANDS) + ' |', rule]
        for model in params.PAPER_MODELS:
            for j in SQUARE_JITTERS:
                md.append(f'| {model}, +-{1e3 * j:g} ms | ' + ' | '.join(
                    _timing_cell(per[('s', c, model, j, b[0])]) for b in BANDS) + ' |')
        md.append('')
    return md


def run(out: pathlib.Path, name: str, args, figures=True):
    """One sweep into out/name; returns (command line, summary)."""
    d = out / name
    argv = list(args) + ['--out', str(d)] + ([] if figures else ['--no-figures'])
    t0 = time.perf_counter()
    rc = sweep.main(argv)
    if rc != 0:
        raise SystemExit(f'robustness: sweep {name} failed ({rc})')
    print(f'robustness: {name} done in {time.perf_counter() - t0:.1f} s', file=sys.stderr)
    shown = ['ndsmc-sweep'] + list(args) + ['--out', f'out/robustness/{name}']
    return ' '.join(shlex.quote(a) for a in shown), json.loads((d / 'summary.json').read_text())


def copy(out: pathlib.Path, name: str, files):
    FIG.mkdir(parents=True, exist_ok=True)
    links = []
    for f in files:
        src = out / name / f
        if src.is_file():
            dst = FIG / f'{name}__{f}'
            shutil.copyfile(src, dst)
            links.append(f'![{name} {f}](figures/robustness/{dst.name})')
    return links


def q(s, mode, key, p):
    v = s['modes'][mode]['quantiles'].get(key)
    return float('nan') if v is None else v[p]


def fmt(v):
    return 'n/a' if v != v else (f'{v:.2g}' if abs(v) < 1e-3 else f'{v:.4g}')


def row(label, s, mode):
    m = s['modes'][mode]
    return (f'| {label} | {m["converged"]}/{m["runs"]} | {m["diverged"]} | '
            f'{fmt(q(s, mode, "y_tail_max", "p50"))} | '
            f'{fmt(q(s, mode, "y_tail_max", "p100"))} | '
            f'{fmt(q(s, mode, "v_tail_tv", "p50"))} | '
            f'{fmt(q(s, mode, "s1_true_tail_max", "p50"))} '
            f'/ {fmt(q(s, mode, "s2_true_tail_max", "p50"))} |')


HEAD = ('| case | converged | diverged | y_tail median | y_tail worst (not diverged) | '
        'v_tail_tv median | s1 / s2 true median |\n| --- | --- | --- | --- | --- | --- | --- |')


#: The real-graph spot checks beside section 6: measured with the real nodes over DDS
#: against the jittered hardware stand-in, not by this script (its command is quoted).
REAL_GRAPH = (
    '### The real graph beside it (spot checks)',
    '',
    'The real nodes over DDS against the jittered hardware stand-in (tests/'
    'hardware_standin.py: wall-clock physics, stamps +-3 ms, each command applied the '
    "band's latency after its arrival, so 1.5-6 ms of DDS more than on the simulated "
    'graph), 10 s, the default observer, 5 runs per cell; converged: median |y| <= 0.01 '
    'and peak <= 0.1 over the second half (notes/observer-design-2026-12.md). Measured with '
    '`python scripts/standin_ab.py --runs 5 --no-defaults --param '
    'neural_observer:no_echo_latency_s:=0.02 --standin-args "--latency-ms LO,HI '
    '[--late 0.05,20,60] [--echo]"` (the default given explicitly; `:=0.01` for the last '
    'row; the echo rows ran with `start`, `eta` and `rho` given instead, the same '
    'values, and with the echo the assumed latency is unused):',
    '',
    '| stand-in | 0.5-3 ms | 2-8 ms | 5-20 ms | 2-8 ms, 5 % 20-60 ms later |',
    '| --- | --- | --- | --- | --- |',
    '| no echo | 5/5, median 0.00034-0.00042 | 5/5, 0.00027-0.00031 | 5/5, 0.00016-0.00024 '
    '| 5/5, 0.00024-0.00029 |',
    '| echo | 5/5, 0.00034-0.00038 | 5/5, 0.00029-0.00034 | 5/5, 0.00021-0.00029 | 5/5, '
    '0.00024-0.00031 |',
    '| no echo, `no_echo_latency_s` one period (before the default of two) | 5/5 | 5/5 | '
    '4/5 (one run peaked at 2.0) | 5/5 |',
    '',
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', default=str(ROOT / 'out' / 'robustness'))
    ap.add_argument('--seeds', type=int, default=100,
                    help='seeds per cell of the timing table of section 6 (default 100)')
    ap.add_argument('--square-seeds', type=int, default=5,
                    help='initial states per cell of its square table (default 5)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                    help='processes of section 6')
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.square_seeds < 1 or args.jobs < 1:
        ap.error('--seeds, --square-seeds and --jobs must be >= 1')
    out = pathlib.Path(args.out)
    if FIG.exists():
        shutil.rmtree(FIG)
    md = [
        '# Robustness of the three loops',
        '',
        'Generated by `bash scripts/robustness.sh` (`scripts/robustness.py`; do not edit by',
        'hand). Each run: 10 s, 100 Hz, paper gains unless the case says otherwise, the batch',
        'engine `ndsmc_core.batch` (equal to the scalar loop, tests/test_core_batch.py).',
        '**Converged**: did not diverge and y_tail_max = max |x1| over t >= 5 s <= 0.01;',
        '**diverged**: the run went non-finite (the scalar loop would raise). The initial',
        f'states are the 11 x 11 grid of [-2.5, 2.5]^2 (`--x0-grid {GRID}`). "Paper" is',
        f"the paper's observer configuration (`{PAPER}`: xhat(0) = 0, eta = 2, rho = 3),",
        'the "before"; "default" is the default observer of `config/` (start = measured,',
        ('eta = 10, rho = 10; docs/method.md, "The default observer"), the "after". '
         's1 / s2 true: the'),
        "surfaces on the plant's true state (docs/metrics.md). Worst y_tail is over the runs",
        'that did not diverge. Maps: filled square converged, ring not converged, cross',
        'diverged, colour log10 y_tail_max. DSMC-LTRO does not use the neural observer, so its',
        'rows do not change with it.',
        '',
    ]
    # 1. the x0 square, both plant models, both observer configurations
    md += ['## 1. Initial states, both plant models', '']
    for obs_name, extra in (('paper', ['--params', PAPER]), ('default', [])):
        for model in ('improved', 'original'):
            name = f'x0_{obs_name}_{model}'
            cmd, s = run(out, name, ['--mode', 'all', *extra, '--x0-grid', GRID, '--grid',
                                     f'model={model}'])
            md += [f'### {obs_name.replace("_", " ")}, {model} plant', '', f'    {cmd}', '',
                   HEAD]
            md += [row(mode, s, mode) for mode in s['modes']]
            maps = [f'convergence_{m}.png' for m in s['modes']]
            md += ['', ' '.join(copy(out, name, maps)), '']
    # 2. uncertainties on and off
    md += ['## 2. With and without each uncertainty (improved plant)', '',
           'matched = g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos t, mismatched = g1 = x1 sin x2 '
           '(Eq. 79).', '']
    for obs_name, extra in (('paper', ['--params', PAPER]), ('default', [])):
        name = f'uncertainty_{obs_name}'
        cmd, s = run(out, name, ['--mode', 'all', *extra, '--x0-grid', GRID, '--grid',
                                 'matched=true,false', '--grid', 'mismatched=true,false'],
                     figures=False)
        md += [f'### {obs_name.replace("_", " ")}', '', f'    {cmd}', '',
               '| matched | mismatched | mode | converged | diverged | y_tail median | '
               'y_tail worst |', '| --- | --- | --- | --- | --- | --- | --- |']
        import csv
        rows = list(csv.DictReader(open(out / name / 'runs.csv', newline='')))
        for mt in ('true', 'false'):
            for mm in ('true', 'false'):
                for mode in s['modes']:
                    rs = [r for r in rows if r['mode'] == mode and r['matched'] == mt
                          and r['mismatched'] == mm]
                    ys = sorted(float(r['y_tail_max']) for r in rs if r['y_tail_max'])
                    conv = sum(r['status'] == 'converged' for r in rs)
                    div = sum(r['status'] == 'diverged' for r in rs)
                    med = ys[len(ys) // 2] if ys else float('nan')
                    worst = ys[-1] if ys else float('nan')
                    md.append(f'| {mt} | {mm} | {mode} | {conv}/{len(rs)} | {div} | '
                              f'{fmt(med)} | {fmt(worst)} |')
        md.append('')
    # 2b. uncertainty amplitudes
    md += ['## 2b. Uncertainty amplitudes (improved plant)', '',
           'g1 and g2 scaled by `mismatched_scale` and `matched_scale` (1 in Eq. 79); each '
           'cell: 25 initial states (5 x 5 grid of the square), the number the converged '
           'share, the colour the median log10 y_tail_max.', '']
    for obs_name, extra in (('paper', ['--params', PAPER]), ('default', [])):
        name = f'amplitude_{obs_name}'
        cmd, s = run(out, name, ['--mode', 'all', *extra, '--x0-grid', '-2.5:2.5:5',
                                 '--grid', 'matched_scale=0,0.5,1,1.5,2,3', '--grid',
                                 'mismatched_scale=0,0.5,1,1.5,2'])
        md += [f'### {obs_name.replace("_", " ")}', '', f'    {cmd}', '']
        maps = [f'heatmap_plant_sim.matched_scale__plant_sim.mismatched_scale_{m}.png'
                for m in s['modes']]
        md += [' '.join(copy(out, name, maps)), '']
    # 3. the eta / rho plane of the observer
    md += ['## 3. The eta / rho plane of the neural observer (dsmc, improved plant)', '',
           'Each cell: 25 initial states (5 x 5 grid of the square); the number is the '
           'converged share, the colour the median log10 y_tail_max.', '']
    for start in ('measured', 'fixed'):
        name = f'eta_rho_{start}'
        cmd, s = run(out, name, ['--mode', 'dsmc', '--x0-grid', '-2.5:2.5:5', '--grid',
                                 f'start={start}', '--grid', 'eta=1,2,3,5,8,12,15,20,25,30',
                                 '--grid', 'rho=1,3,5,10,20'])
        md += [f'### start = {start}', '', f'    {cmd}', '']
        md += [' '.join(copy(out, name, ['heatmap_neural_observer.eta__neural_observer.rho'
                                         '_dsmc.png'])), '']
    # 4. the h1 / h2 reading
    md += ['## 4. The other h1 / h2 reading (improved plant)', '',
           'The laws put h1 on s and h2 on sign(s) (the project, h1 = 2, h2 = 0.5); the '
           "theorems' closed forms swap them (h1 = 0.5, h2 = 2 here). docs/method.md.", '']
    for obs_name, extra in (('paper', ['--params', PAPER]), ('default', [])):
        md += [f'### {obs_name.replace("_", " ")}', '']
        for h1, h2 in (('2.0', '0.5'), ('0.5', '2.0')):
            name = f'h1h2_{obs_name}_{h1}_{h2}'
            cmd, s = run(out, name, ['--mode', 'all', *extra, '--x0-grid', GRID, '--grid',
                                     f'h1={h1}', '--grid', f'h2={h2}'], figures=False)
            md += [f'h1 = {h1}, h2 = {h2}:', '', f'    {cmd}', '', HEAD]
            md += [row(mode, s, mode) for mode in s['modes']] + ['']
    # 5. observer directions
    md += ['## 5. Observer designs measured (dsmc, both plant models)', '',
           'The directions studied, each on the 11 x 11 square and both plant models '
           "(242 runs per line), from the paper's observer configuration (`" + PAPER + '`). '
           'The default is start = measured with eta = 10, rho = 10; eta = 15 is `'
           + TIGHTER + '`.',
           '',
           '| design | command | converged | diverged | y_tail median | y_tail worst | '
           'v_tail_tv median | v_max_abs worst |', '| --- | --- | --- | --- | --- | --- | '
           '--- | --- |']
    designs = [
        ('paper observer', []),
        ('+ output injection l = 2', ['--grid', 'injection=2']),
        ('+ output injection l = 2, eta = 20', ['--grid', 'injection=2', '--grid', 'eta=20']),
        ('+ W projection: Frobenius norm of W <= 5', ['--grid', 'w_max=5']),
        ("+ bounds: abs(ghat') <= 20, abs(ghat'') <= 50",
         ['--grid', 'ghat_dot_max=20', '--grid', 'ghat_ddot_max=50']),
        ('+ start = measured', ['--grid', 'start=measured']),
        ('+ start = measured, eta = 10, rho = 10 (the default)',
         ['--grid', 'start=measured', '--grid', 'eta=10', '--grid', 'rho=10']),
        ('+ start = measured, eta = 15, rho = 10',
         ['--grid', 'start=measured', '--grid', 'eta=15', '--grid', 'rho=10']),
        ('+ start = measured, eta = 25, rho = 10', ['--grid', 'start=measured', '--grid',
                                                    'eta=25', '--grid', 'rho=10']),
        ("the default + bounds: abs(ghat') <= 20, abs(ghat'') <= 100",
         ['--grid', 'start=measured', '--grid', 'eta=10', '--grid', 'rho=10', '--grid',
          'ghat_dot_max=20', '--grid', 'ghat_ddot_max=100']),
    ]
    for i, (label, extra) in enumerate(designs):
        name = f'design_{i}'
        cmd, s = run(out, name, ['--mode', 'dsmc', '--params', PAPER, '--x0-grid', GRID,
                                 '--grid', 'model=improved,original', *extra], figures=False)
        m = s['modes']['dsmc']
        md.append(f'| {label} | `{cmd}` | {m["converged"]}/{m["runs"]} | {m["diverged"]} | '
                  f'{fmt(q(s, "dsmc", "y_tail_max", "p50"))} | '
                  f'{fmt(q(s, "dsmc", "y_tail_max", "p100"))} | '
                  f'{fmt(q(s, "dsmc", "v_tail_tv", "p50"))} | '
                  f'{fmt(q(s, "dsmc", "v_max_abs", "p100"))} |')
    cmd, s = run(out, 'design_ltro', ['--mode', 'dsmc_ltro', '--x0-grid', GRID, '--grid',
                                      'model=improved,original'], figures=False)
    m = s['modes']['dsmc_ltro']
    md.append(f'| DSMC-LTRO (for reference) | `{cmd}` | {m["converged"]}/{m["runs"]} | '
              f'{m["diverged"]} | {fmt(q(s, "dsmc_ltro", "y_tail_max", "p50"))} | '
              f'{fmt(q(s, "dsmc_ltro", "y_tail_max", "p100"))} | '
              f'{fmt(q(s, "dsmc_ltro", "v_tail_tv", "p50"))} | '
              f'{fmt(q(s, "dsmc_ltro", "v_max_abs", "p100"))} |')
    md.append('')
    md += timing_study(args.seeds, args.square_seeds, args.jobs)
    md += list(REAL_GRAPH)
    size = sum(p.stat().st_size for p in FIG.glob('*.png'))
    md += [f'Figures: {len(list(FIG.glob("*.png")))} PNGs, {size / 1e3:.0f} kB in '
           '`docs/figures/robustness/`.', '']
    (ROOT / 'docs' / 'robustness.md').write_text('\n'.join(md) + '\n')
    print(f'robustness: wrote docs/robustness.md and {FIG}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
