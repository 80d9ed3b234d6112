"""``ndsmc-analyze BAG [BAG ...] [--out DIR]``: metrics, the paper's figures and a report.

They are made from the rosbag2 bag(s) of ndsmc runs.

Per run, into the bag directory (or ``DIR/<bag name>/`` with ``--out DIR``):

- ``metrics.json``: exactly the keys of docs/metrics.md, by
  ``ndsmc_core.metrics.compute_metrics`` (timing keys from /plant/timing, or from the
  receive times of state and command for a bag without it);
- ``figures/figNN_<what>.png``: the paper's Figs. 2-22 that apply to the run's mode,
  and ``figures/extra_<what>.png`` (estimation errors, spectrum of v, loop latency);
- ``report.md``: metrics table, message counts, figures, how to open the data;
- with a change log in the bag (live changes, switches, a schedule; see
  ``ndsmc_analysis.events``): a labelled marker per change on every time-series
  figure, a ``segments`` entry in ``metrics.json`` (the metrics of each segment between
  changes, ``ndsmc_core.metrics.segments``, with the command jump at each switch) and
  the segment and change tables in ``report.md``;
- ``signals.csv`` (the aligned signals of every state step), ``plotjuggler_layout.xml``
  (over the CSV) and ``foxglove_layout.json`` (over the bag).

``--figures comparison`` draws only the comparison's figures, ``--figures none`` no figure
at all (metrics, reports and CSV only: many bags of a sweep, say).

With several bags, a comparison (``report.md``, ``comparison_metrics.csv`` and
``.json``, overlay figures) goes into ``DIR`` with ``--out DIR``, else into
``comparison/`` next to the first bag.

Exit status: 0 done; 2 bad input (not a bag, a missing topic, unknown mode), with a
message naming what was wrong and what was expected.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
import sys
import time
from typing import Dict, List, Optional, Sequence

from ndsmc_bag.bagread import BagError, recorded_params
from ndsmc_core import metrics as core_metrics

from . import events as run_events
from . import export, outages, report
from .figures import compare as compare_figs
from .figures import figures_for
from .figures.common import MODE_NAMES, save, shade_spans
from .signals import MODES, read_run, Run

__all__ = ['main', 'run_metrics', 'analyse_run', 'compare_runs', 'default_out_dir',
           'FIG_DIR', 'CSV_NAME', 'LAYOUT_NAME', 'FOXGLOVE_LAYOUT_NAME']

FIG_DIR = 'figures'
#: --figures: which figures are drawn
FIGURE_CHOICES = ('all', 'comparison', 'none')
#: metrics.json key, after the metrics.md keys: messages left out of the analysis,
#: topic -> reason (ndsmc_bag.bagread.REJECT_REASONS) -> count; {} for a clean bag.
REJECTED_KEY = 'messages_rejected'
CSV_NAME = 'signals.csv'
LAYOUT_NAME = 'plotjuggler_layout.xml'
FOXGLOVE_LAYOUT_NAME = 'foxglove_layout.json'


def surface_gains(run: Run) -> Dict:
    """Return the surface gains of the run's controller, for the true-surface metrics.

    Those of :func:`run_controller` (the parameter files recorded in the bag).
    """
    return core_metrics.surface_gains(run_controller(run))


def run_controller(run: Run):
    """Return the run's controller parameters at its start (``params.ControllerParams``).

    From the parameter files the recorder stored in ``custom_data``, merged as ROS
    merges them (:func:`ndsmc_bag.bagread.recorded_params`), else the paper
    defaults (what the nodes declare without a file). Files that do not validate fall
    back to the defaults. The mode is the run's.
    """
    from ndsmc_core import params as core_params
    try:
        values = recorded_params(run.custom_data, 'controller')
        values['mode'] = run.mode
        return core_params.controller_params(values, 'bag custom_data', strict=False)
    except core_params.ParameterError:
        return core_params.ControllerParams(mode=run.mode)


def run_metrics(run: Run, t_tail: Optional[float] = None) -> Dict:
    """Return the metrics.json of a run: compute_metrics on its signals, timing and counts."""
    timing = None
    if run.timing is not None:
        timing = {'t': run.timing['t'], 'state_pub_wall': run.timing['state_pub_wall'],
                  'command_arrival_wall': run.timing['command_arrival_wall'], 'dt': run.dt}
    m = core_metrics.compute_metrics(
        run.signals, run.mode, t_tail=t_tail, timing=timing,
        messages_expected=run.counts['expected'], messages_recorded=run.counts['recorded'],
        gains=surface_gains(run))
    if tuple(m) != tuple(core_metrics.KEYS) and set(m) != set(core_metrics.KEYS):
        raise AssertionError(f'compute_metrics returned keys {sorted(m)}; expected '
                             f'{list(core_metrics.KEYS)}')
    return {k: m[k] for k in core_metrics.KEYS}


def default_out_dir(bag: Path) -> Path:
    """Return where a run's outputs go without --out: the bag directory itself.

    For a bare .mcap file: ``<stem>_analysis/`` beside it.
    """
    bag = Path(bag)
    if bag.is_file():
        if bag.name == 'metadata.yaml':
            return bag.parent
        return bag.parent / f'{bag.stem}_analysis'
    return bag


def _clean(fig_dir: Path) -> None:
    """Remove figures of an earlier analysis, so the folder shows this one's only."""
    for old in list(fig_dir.glob('fig*.png')) + list(fig_dir.glob('extra_*.png')) + \
            list(fig_dir.glob('compare_*.png')):
        old.unlink()


def analyse_run(run: Run, out_dir: Path, t_tail: Optional[float] = None,
                draw: bool = True) -> Dict:
    """Write metrics.json, the figures, signals.csv, the layout and report.md of one run.

    The figures are drawn unless ``draw`` is false.

    Returns
    -------
    dict
        ``metrics``, ``figures`` (list of dicts: number, title, file or reason), paths.
    """
    out_dir = Path(out_dir)
    fig_dir = out_dir / FIG_DIR
    fig_dir.mkdir(parents=True, exist_ok=True)
    _clean(fig_dir)
    m = run_metrics(run, t_tail)
    events = run_events.read_events(run.path, run, run.warnings)
    doc = dict(m)
    doc[REJECTED_KEY] = run.rejected
    segments = None
    if any(e.get('kind') in ('retune', 'switch') for e in events):
        segments = run_events.run_segments(run, events, controller=run_controller(run))
        doc['segments'] = segments
    (out_dir / 'metrics.json').write_text(json.dumps(doc, indent=2, allow_nan=False) + '\n')
    gaps = outages.find_gaps(run)
    outs = outages.find_outages(run, outages.read_events(run.path))
    shade = outages.spans(gaps, outs, float(run.signals['t'][-1]))
    figures = []
    for spec in figures_for(run.mode) if draw else ():
        number = spec.number(run.mode)
        fig = spec.draw(run, number, m)
        if fig is not None and shade:
            shade_spans(fig, shade)
        if fig is not None:
            run_events.draw_markers(fig, events)
        title = _title(number, run.mode, spec.what)
        if fig is None:
            figures.append({'key': spec.key, 'number': number, 'title': title, 'file': None,
                            'reason': 'the bag lacks its signals'})
            continue
        name = spec.filename(run.mode)
        save(fig, fig_dir / name)
        figures.append({'key': spec.key, 'number': number, 'title': title,
                        'file': f'{FIG_DIR}/{name}'})
    cols = export.write_csv(out_dir / CSV_NAME, run)
    export.write_plotjuggler_layout(out_dir / LAYOUT_NAME, CSV_NAME, cols,
                                    (run.record['t'][0], run.record['t'][-1]))
    export.write_foxglove_layout(out_dir / FOXGLOVE_LAYOUT_NAME, run)
    rep = report.run_report(out_dir, run, m, figures, CSV_NAME, LAYOUT_NAME,
                            export.foxglove_paths(run), t_tail, gaps=gaps, outages=outs,
                            events=events, segments=segments,
                            foxglove_layout=FOXGLOVE_LAYOUT_NAME)
    return {'metrics': m, 'figures': figures, 'report': rep, 'out_dir': out_dir,
            'events': events, 'segments': segments}


def _title(number, mode, what) -> str:
    if number is None:
        return f'Extra: {what}'
    if isinstance(number, int) and number >= 6:
        return f'Fig. {number} ({MODE_NAMES.get(mode, mode)}): {what}'
    return f'Fig. {number}: {what}'


def compare_runs(runs: Sequence[Run], results: Sequence[Dict], out_dir: Path,
                 draw: bool = True) -> Dict:
    """Write the comparison of several runs into ``out_dir``, its figures if ``draw``."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / FIG_DIR
    fig_dir.mkdir(parents=True, exist_ok=True)
    _clean(fig_dir)
    metrics = [r['metrics'] for r in results]
    title_name = ', '.join(r.name for r in runs)
    if len(title_name) > 90:
        title_name = f'{len(runs)} runs'
    figures = []
    for key, signal, what, ylabel in compare_figs.OVERLAYS if draw else ():
        fig = compare_figs.overlay(runs, signal, what, ylabel, title_name)
        if fig is None:
            continue
        name = f'compare_{key}.png'
        save(fig, fig_dir / name)
        figures.append({'title': f'Comparison: {what}', 'file': f'{FIG_DIR}/{name}'})
    fig = compare_figs.tv_bars(runs, metrics, title_name) if draw else None
    if fig is not None:
        save(fig, fig_dir / 'compare_v_tail_tv.png')
        figures.append({'title': 'Comparison: chattering index v_tail_tv',
                        'file': f'{FIG_DIR}/compare_v_tail_tv.png'})
    keys = list(core_metrics.KEYS)
    with (out_dir / 'comparison_metrics.csv').open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['run', 'bag'] + keys)
        for r, m in zip(runs, metrics):
            w.writerow([r.name, str(r.path)] + ['' if m[k] is None else m[k] for k in keys])
    (out_dir / 'comparison_metrics.json').write_text(json.dumps(
        [{'run': r.name, 'bag': str(r.path), 'metrics': m} for r, m in zip(runs, metrics)],
        indent=2, allow_nan=False) + '\n')
    rep = report.comparison_report(out_dir, runs, metrics,
                                   [res['out_dir'] for res in results], figures)
    return {'figures': figures, 'report': rep, 'out_dir': out_dir}


def _run_dirs(bags: Sequence[Path], runs: Sequence[Run], out: Optional[Path]) -> List[Path]:
    if out is None:
        return [default_out_dir(b) for b in bags]
    dirs, used = [], set()
    for run in runs:
        name, i = run.name, 2
        while name in used:
            name, i = f'{run.name}_{i}', i + 1
        used.add(name)
        dirs.append(out / name)
    return dirs


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='ndsmc-analyze',
        description="Metrics (metrics.json), the paper's figures (PNG), report.md and a "
                    'CSV export from the rosbag2 bag(s) of ndsmc runs; with several bags, '
                    'a comparison too.')
    p.add_argument('bags', nargs='+', metavar='BAG', type=Path,
                   help='bag directory (with metadata.yaml), bare .mcap file, or a directory '
                        'of .mcap parts')
    p.add_argument('--out', type=Path, metavar='DIR',
                   help='write each run into DIR/<bag name>/ and the comparison into DIR '
                        '(default: each run into its bag directory, the comparison into '
                        "<first bag's parent>/comparison)")
    p.add_argument('--mode', choices=MODES,
                   help='controller mode, for bags whose custom_data does not say it')
    p.add_argument('--t-tail', type=float, metavar='S',
                   help='start of the tail [s] for the tail metrics (default T/2)')
    p.add_argument('--figures', choices=FIGURE_CHOICES, default='all',
                   help='which figures to draw: all (default), only the comparison of '
                        'several bags, or none (metrics, reports and CSV only)')
    p.add_argument('-q', '--quiet', action='store_true', help='print only errors')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    log = (lambda *a, **k: None) if args.quiet else print
    t0 = time.perf_counter()
    runs = []
    try:
        for bag in args.bags:
            runs.append(read_run(bag, mode=args.mode))
    except BagError as err:
        print(f'ndsmc-analyze: error: {err}', file=sys.stderr)
        return 2
    if args.t_tail is not None:
        for run in runs:
            t = run.signals['t']
            if not t[0] <= args.t_tail < t[-1]:
                print(f'ndsmc-analyze: error: --t-tail {args.t_tail:g} s is outside run '
                      f'{run.name} (t = {t[0]:g} .. {t[-1]:g} s); expected a time inside '
                      f'every run', file=sys.stderr)
                return 2
    dirs = _run_dirs(args.bags, runs, args.out)
    results = []
    for run, d in zip(runs, dirs):
        res = analyse_run(run, d, args.t_tail, draw=args.figures == 'all')
        results.append(res)
        for w in run.warnings:
            log(f'{run.name}: warning: {w}')
        drawn = sum(1 for f in res['figures'] if f['file'])
        log(f'{run.name} ({run.mode}, {run.steps} steps): {drawn} figures, metrics.json, '
            f'report.md -> {d}')
    if len(runs) > 1:
        cdir = args.out if args.out is not None else default_out_dir(args.bags[0]).parent / \
            'comparison'
        res = compare_runs(runs, results, cdir, draw=args.figures != 'none')
        log(f'comparison of {len(runs)} runs -> {res["report"]}')
    log(f'done in {time.perf_counter() - t0:.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
