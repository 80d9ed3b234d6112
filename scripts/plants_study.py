"""The built-in plants with the paper's gains and with their tuned files: docs/plants.md.

    python scripts/plants_study.py [--grid -2.5:2.5:11] [--duration 10] [--out out/plants]

For every built-in plant and mode: ``ndsmc-sweep`` over the N x N square of initial
states, once with the config files (the paper's gains) and once with
``config/plants/<plant>.yaml`` after them (where it exists); prints the markdown table
of docs/plants.md (converged share, median and worst y_tail, worst v TV).
"""

from __future__ import annotations

import argparse
import csv
import math
import pathlib
import subprocess
import sys

from ndsmc_core.params import MODES

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = [str(ROOT / 'config' / f'{n}.yaml')
          for n in ('common', 'plant_sim', 'neural_observer', 'controller')]


def sweep(model: str, extra, grid: str, duration: float, out: pathlib.Path):
    out.mkdir(parents=True, exist_ok=True)
    pf = out / 'model.yaml'
    pf.write_text(f'plant_sim:\n  ros__parameters:\n    model: "{model}"\n')
    subprocess.run(['ndsmc-sweep', '--mode', 'all', '--params', *CONFIG, str(pf), *extra,
                    '--x0-grid', grid, '--duration', str(duration), '--no-figures',
                    '--progress', 'never', '--out', str(out)], check=True,
                   capture_output=True, text=True)
    with open(out / 'runs.csv', newline='', encoding='utf-8') as fh:
        rows = list(csv.DictReader(fh))
    res = {}
    for mode in MODES:
        rs = [r for r in rows if r['mode'] == mode]
        y = [float(r['y_tail_max']) if r['y_tail_max'] else math.inf for r in rs]
        tv = [float(r['v_tail_tv']) if r['v_tail_tv'] else math.inf for r in rs]
        conv = sum(r['status'] == 'converged' for r in rs)
        ys = sorted(y)
        res[mode] = (conv, len(rs), ys[len(ys) // 2], max(y), max(tv))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--grid', default='-2.5:2.5:11')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--out', default=str(ROOT / 'out' / 'plants'))
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / 'ros2_ws' / 'src' / 'ndsmc_core'))
    from ndsmc_core import plants
    print('| plant | mode | paper gains: converged | median / worst y_tail | worst v TV '
          '| tuned file: converged | median / worst y_tail | worst v TV |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- |')
    for model in plants.BUILTIN:
        out = pathlib.Path(args.out) / model
        paper = sweep(model, [], args.grid, args.duration, out / 'paper')
        tuned_file = ROOT / 'config' / 'plants' / f'{model}.yaml'
        tuned = (sweep(model, [str(tuned_file)], args.grid, args.duration, out / 'tuned')
                 if tuned_file.exists() else None)
        for mode in MODES:
            c, n, med, worst, tv = paper[mode]
            cells = [f'{c}/{n}', f'{med:.4f} / {worst:.4f}', f'{tv:.1f}']
            if tuned:
                c, n, med, worst, tv = tuned[mode]
                cells += [f'{c}/{n}', f'{med:.4f} / {worst:.4f}', f'{tv:.1f}']
            else:
                cells += ['(paper gains)', '', '']
            print(f'| {model} | {mode} | ' + ' | '.join(cells) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
