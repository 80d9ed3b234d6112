"""Benchmark (not a test): ndsmc-analyze on a 10 s and on a 10 min bag.

Each bag is written by ``tests/synth.py`` from an offline closed-loop run (dsmc,
paper defaults; 7 ndsmc topics plus /clock per step, as the lockstep graph records).
Measured in the same process, per bag:

- baseline: the bare rosbags read of every ndsmc message plus
  ``typestore.deserialize_cdr`` of each (what any analysis has to do at least);
- read: ``signals.read_run`` (read, layout check, alignment, timing, counts);
- metrics: ``compute_metrics`` on the run;
- figures, csv: drawing and saving every figure; writing signals.csv;
- analysis: ``ndsmc-analyze BAG`` end to end (read, metrics.json, every figure, CSV,
  PlotJuggler layout, report.md), in-process, imports already done;

reported in seconds and as ratios to the baseline. Best of ``REPEATS`` runs. Then, once
each, the peak of Python's traced memory (``tracemalloc``: numpy's arrays included) of
the baseline, of ``read_run`` and of writing signals.csv, in MiB and as ratios to the
baseline's. Results go to bench/results/bench_analysis.json.

Usage: python bench/bench_analysis.py [--long-s 600] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import matplotlib
import numpy as np
import rosbags
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from ndsmc_analysis import analyze, export, signals
from ndsmc_analysis.figures import figures_for
from ndsmc_analysis.figures.common import save
from ndsmc_core import loop, params

ROOT = Path(__file__).resolve().parent
# the synthetic bag writer is a test helper, not part of the installed packages
sys.path.insert(0, str(ROOT.parent / 'tests'))
import synth  # noqa: E402
MSGTYPE = 'std_msgs/msg/Float64MultiArray'


def baseline(path: Path) -> int:
    """Bare rosbags read + deserialize of every Float64MultiArray message."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    n = 0
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.msgtype == MSGTYPE]
        for _, _, raw in reader.messages(connections=conns):
            ts.deserialize_cdr(raw, MSGTYPE)
            n += 1
    return n


def peak_mib(fn) -> float:
    """Return the peak traced memory of ``fn()`` [MiB] (tracemalloc, one frame)."""
    tracemalloc.start(1)
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()


def best(fn, repeats: int):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bench_bag(tmp: Path, duration: float, repeats: int) -> dict:
    closed = loop.build(controller=params.ControllerParams(mode='dsmc'))
    t0 = time.perf_counter()
    samples = closed.run(duration)
    sim_s = time.perf_counter() - t0
    bag_path = tmp / f'bag_{int(duration)}s'
    t0 = time.perf_counter()
    bag = synth.write_bag(bag_path, samples, 'dsmc')
    write_s = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in bag_path.glob('*.mcap'))

    base_s, n_msgs = best(lambda: baseline(bag_path), repeats)
    read_s, run = best(lambda: signals.read_run(bag_path), repeats)
    metrics_s, m = best(lambda: analyze.run_metrics(run), repeats)
    out = tmp / f'out_{int(duration)}s'
    out.mkdir()

    def figures():
        for spec in figures_for(run.mode):
            fig = spec.draw(run, spec.number(run.mode), m)
            if fig is not None:
                save(fig, out / spec.filename(run.mode))
    figures_s, _ = best(figures, repeats)
    csv_s, _ = best(lambda: export.write_csv(out / 'signals.csv', run), repeats)

    def full():
        rc = analyze.main([str(bag_path), '--out', str(out), '-q'])
        assert rc == 0
    full_s, _ = best(full, repeats)
    base_mib = peak_mib(lambda: baseline(bag_path))
    read_mib = peak_mib(lambda: signals.read_run(bag_path))
    csv_mib = peak_mib(lambda: export.write_csv(out / 'signals.csv', run))
    return {
        'duration_s': duration,
        'steps': int(samples['t'].size),
        'messages_read': n_msgs,
        'messages_in_bag': int(sum(bag.counts.values())),
        'bag_mib': size / 2 ** 20,
        'simulate_s': sim_s,
        'write_bag_s': write_s,
        'baseline_read_deserialize_s': base_s,
        'read_run_s': read_s,
        'metrics_s': metrics_s,
        'figures_s': figures_s,
        'csv_s': csv_s,
        'analysis_s': full_s,
        'ratio_read_run_to_baseline': read_s / base_s,
        'ratio_analysis_to_baseline': full_s / base_s,
        'analysis_us_per_message': full_s / n_msgs * 1e6,
        'baseline_peak_mib': base_mib,
        'read_run_peak_mib': read_mib,
        'csv_peak_mib': csv_mib,
        'ratio_read_run_peak_to_baseline': read_mib / base_mib,
        'ratio_csv_peak_to_baseline': csv_mib / base_mib,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--long-s', type=float, default=600.0, help='long bag duration [s]')
    ap.add_argument('--repeats', type=int, default=3, help='best of N (long bag: 1 + N//3)')
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix='bench-analysis-'))
    try:
        rows = [bench_bag(tmp, 10.0, args.repeats),
                bench_bag(tmp, args.long_s, max(1, 1 + args.repeats // 3))]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result = {
        'benchmark': 'analysis',
        'when_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'machine': {'platform': platform.platform(), 'python': sys.version.split()[0],
                    'cpus': os.cpu_count(), 'processor': platform.processor() or None},
        'versions': {'rosbags': getattr(rosbags, '__version__', None),
                     'numpy': np.__version__, 'matplotlib': matplotlib.__version__},
        'baseline': 'rosbags Reader + deserialize_cdr of every ndsmc message, same bag, '
                    'same process',
        'runs': rows,
    }
    print(f'{"bag":>8} {"msgs":>8} {"MiB":>6} {"baseline s":>10} {"read_run s":>10} '
          f'{"figures s":>9} {"csv s":>6} {"analysis s":>10} {"read/base":>9} '
          f'{"analysis/base":>13}')
    for r in rows:
        print(f'{r["duration_s"]:>7g}s {r["messages_read"]:>8} {r["bag_mib"]:>6.1f} '
              f'{r["baseline_read_deserialize_s"]:>10.3f} {r["read_run_s"]:>10.3f} '
              f'{r["figures_s"]:>9.3f} {r["csv_s"]:>6.3f} '
              f'{r["analysis_s"]:>10.3f} {r["ratio_read_run_to_baseline"]:>9.2f} '
              f'{r["ratio_analysis_to_baseline"]:>13.2f}')
    print(f'\n{"bag":>8} {"baseline peak MiB":>17} {"read_run peak MiB":>17} '
          f'{"csv peak MiB":>12} {"read/base":>9} {"csv/base":>8}')
    for r in rows:
        print(f'{r["duration_s"]:>7g}s {r["baseline_peak_mib"]:>17.1f} '
              f'{r["read_run_peak_mib"]:>17.1f} {r["csv_peak_mib"]:>12.1f} '
              f'{r["ratio_read_run_peak_to_baseline"]:>9.2f} '
              f'{r["ratio_csv_peak_to_baseline"]:>8.2f}')
    out = ROOT / 'results'
    out.mkdir(exist_ok=True)
    (out / 'bench_analysis.json').write_text(json.dumps(result, indent=2) + '\n')
    print(f'-> {out / "bench_analysis.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
