"""Soak benchmark (not a test): a long real-time run with the recorder, twice.

Runs ``scripts/run_loop.sh --mode dsmc --timing real_time --duration D`` (default 600 s:
10 min at 100 Hz, every node and the recorder) two times: alone, and with a CPU hog (a
busy loop pinned to the last core, the loop nodes free to use every core). During each
run the resident memory (RSS) of every node process is sampled every ``--sample-s``
seconds; afterwards the bag is read back. Figures per run:

- messages expected/recorded, deadline misses (metrics.json, /plant/timing);
- loop latency p99 per minute (state published -> command arrived, /plant/timing) and
  the slope of a least-squares line through them [ms per minute]: no upward trend means
  nothing accumulates in the loop's path;
- RSS per node at start (the first sample after ``--settle-s``) and end, and its slope
  [MB per minute] fitted over the run;
- bag size.

The baseline of the same run is the run without the hog (ratios hog / alone). The
machine is shared and noisy: the figures say so (``machine`` in the JSON).

    python bench/bench_soak.py [--duration 600] [--sample-s 10] [--no-hog]

JSON goes to bench/results/bench_soak_<UTC time>.json. CI never runs this (it is not a
test); ``--duration 60`` gives a quick look.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List

import numpy as np
import psutil

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import rosgraph  # noqa: E402

NODES = ('plant_sim', 'neural_observer', 'controller', 'recorder')


def _hog(stop):  # a busy loop on the last core (its own process)
    try:
        os.sched_setaffinity(0, {os.cpu_count() - 1})
    except (AttributeError, OSError):
        pass
    x = 0
    while not stop.is_set():
        for _ in range(100000):
            x += 1


def _node_of(proc: psutil.Process):
    try:
        cmd = ' '.join(proc.cmdline())
    except psutil.Error:
        return None
    for n in NODES:
        if f'/lib/ndsmc/{n}' in cmd:
            return n
    return None


def one_run(label: str, duration: float, sample_s: float, hog: bool, out: pathlib.Path
            ) -> Dict:
    """Run the loop once; return its figures."""
    bags = out / 'bags'
    bag = bags / label
    stop_hog = multiprocessing.Event()
    hog_proc = None
    if hog:
        hog_proc = multiprocessing.Process(target=_hog, args=(stop_hog,), daemon=True)
        hog_proc.start()
    samples: Dict[str, List] = {n: [] for n in NODES}
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        cmd = ['bash', str(ROOT / 'scripts' / 'run_loop.sh'), '--mode', 'dsmc', '--timing',
               'real_time', '--duration', str(duration), '--domain-id', str(did),
               '--bags-dir', str(bags), '--bag', label]
        t0 = time.monotonic()
        with open(out / f'{label}.run_loop.log', 'w') as log:
            proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                    cwd=str(ROOT))
            parent = psutil.Process(proc.pid)
            while proc.poll() is None:
                now = time.monotonic() - t0
                try:
                    kids = parent.children(recursive=True)
                except psutil.Error:
                    kids = []
                for k in kids:
                    n = _node_of(k)
                    if n is None:
                        continue
                    try:
                        samples[n].append((now, k.memory_info().rss / 2 ** 20))
                    except psutil.Error:
                        pass
                time.sleep(sample_s)
            rc = proc.wait()
    if hog_proc is not None:
        stop_hog.set()
        hog_proc.join(5)
        if hog_proc.is_alive():
            hog_proc.kill()
    res = {'label': label, 'hog': hog, 'duration_s': duration, 'run_loop_status': rc,
           'wall_s': time.monotonic() - t0}
    res.update(_figures(bag, samples))
    return res


def _slope_per_min(t_s, y) -> float:
    t_s, y = np.asarray(t_s, float), np.asarray(y, float)
    if t_s.size < 3:
        return float('nan')
    return float(np.polyfit(t_s / 60.0, y, 1)[0])


def _figures(bag: pathlib.Path, samples) -> Dict:
    out: Dict = {}
    m = json.loads((bag / 'metrics.json').read_text()) if (bag / 'metrics.json').exists() \
        else {}
    out['messages_expected'] = m.get('messages_expected')
    out['messages_recorded'] = m.get('messages_recorded')
    out['deadline_misses'] = m.get('deadline_misses')
    out['y_tail_max'] = m.get('y_tail_max')
    out['loop_latency_ms_p99'] = m.get('loop_latency_ms_p99')
    out['bag_mb'] = sum(f.stat().st_size for f in bag.glob('*') if f.is_file()) / 1e6 \
        if bag.exists() else None
    try:
        from ndsmc_analysis.signals import read_run
        run = read_run(bag)
        tm = run.timing
        t = np.asarray(tm['t'])
        lat = (np.asarray(tm['command_arrival_wall']) - np.asarray(tm['state_pub_wall'])) * 1e3
        ok = np.isfinite(lat) & (lat >= 0)
        minute = (t // 60).astype(int)
        p99 = []
        for k in np.unique(minute):
            sel = ok & (minute == k)
            if sel.sum() >= 100:
                p99.append((int(k), float(np.percentile(lat[sel], 99))))
        out['latency_p99_ms_per_minute'] = [v for _, v in p99]
        out['latency_p99_slope_ms_per_min'] = _slope_per_min([k * 60 for k, _ in p99],
                                                             [v for _, v in p99])
        miss = np.asarray(tm['command_arrival_wall'])
        out['misses_per_minute'] = [int((~np.isfinite(miss[minute == k])
                                          | (miss[minute == k] < 0)).sum())
                                    for k in np.unique(minute)]
    except Exception as exc:  # noqa: BLE001 - a figure missing must not lose the others
        out['analysis_error'] = repr(exc)
    rss = {}
    for n, s in samples.items():
        if len(s) < 2:
            continue
        t_s = np.array([a for a, _ in s])
        mb = np.array([b for _, b in s])
        settled = t_s >= t_s[0] + 30.0
        if settled.sum() < 2:
            settled = np.ones_like(t_s, dtype=bool)
        rss[n] = {'start_mb': float(mb[settled][0]), 'end_mb': float(mb[-1]),
                  'max_mb': float(mb.max()),
                  'slope_mb_per_min': _slope_per_min(t_s[settled], mb[settled]),
                  'samples': [(round(float(a), 1), round(float(b), 2)) for a, b in s]}
    out['rss'] = rss
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=600.0)
    ap.add_argument('--sample-s', type=float, default=10.0)
    ap.add_argument('--no-hog', action='store_true', help='only the run without the hog')
    ap.add_argument('--keep', type=pathlib.Path, default=None,
                    help='directory for the bags and logs (default: a temporary one)')
    a = ap.parse_args(argv)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    out = a.keep or pathlib.Path(tempfile.mkdtemp(prefix='bench_soak_'))
    out.mkdir(parents=True, exist_ok=True)
    runs = [one_run('alone', a.duration, a.sample_s, False, out)]
    if not a.no_hog:
        runs.append(one_run('cpu_hog', a.duration, a.sample_s, True, out))
    doc = {'machine': f'{os.cpu_count()} cores, shared with other work (noisy)',
           'started_utc': stamp, 'out': str(out), 'runs': runs}
    for r in runs:
        print(f"[{r['label']}] {r['duration_s']:g} s: status {r['run_loop_status']}, "
              f"messages {r['messages_recorded']}/{r['messages_expected']}, deadline misses "
              f"{r['deadline_misses']}, latency p99 {r['loop_latency_ms_p99']} ms, "
              f"y_tail_max {r['y_tail_max']}, bag {r['bag_mb']} MB")
        if 'latency_p99_ms_per_minute' in r:
            print(f"  latency p99 per minute [ms]: "
                  f"{[round(v, 2) for v in r['latency_p99_ms_per_minute']]}, slope "
                  f"{r['latency_p99_slope_ms_per_min']:.3f} ms/min")
        for n, v in r['rss'].items():
            print(f"  RSS {n}: {v['start_mb']:.1f} -> {v['end_mb']:.1f} MB "
                  f"(slope {v['slope_mb_per_min']:.2f} MB/min)")
    res = ROOT / 'bench' / 'results' / f'bench_soak_{stamp}.json'
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text(json.dumps(doc, indent=1))
    print(f'  -> {res}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
