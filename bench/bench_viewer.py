"""Benchmark (not a test): the loop's latency with a live viewer client and without.

Real-time runs of plant_sim, neural_observer and controller (``bench_loop.run_ndsmc``,
mode dsmc, no recorder), alternately without a viewer and with the viewer
(``ndsmc.viewer_node``, default settings but free ports; no browser on the page) and a Foxglove WebSocket
client (tests/foxglove_client.py) that subscribes every channel and reads all the
time, each run on its own ROS domain. Figures per run, from /plant/timing: loop
latency (state published to command received) p50/p99, period jitter p99, deadline
misses; with the viewer also the messages the client received and the viewer's CPU.
The medians over the rounds are printed side by side; JSON goes to
bench/results/bench_viewer_<UTC time>.json.

    python bench/bench_viewer.py [--duration 20] [--rounds 3] [--max-rate-hz 50]
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import pathlib
import platform
import re
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
sys.path.insert(0, str(ROOT / 'bench'))

import bench_loop  # noqa: E402

KEYS = ('latency_ms_p50', 'latency_ms_p99', 'period_jitter_ms_p99', 'deadline_misses')


def viewer_beside(max_rate_hz: float, stats: dict):
    """Return a ``beside`` for run_ndsmc: the viewer and a reading client on the domain."""

    @contextlib.contextmanager
    def beside(did, env, tmp):
        import foxglove_client
        import graph_util
        import psutil
        cmd = graph_util.node_cmd('viewer', '-p', 'port:=0', '-p', 'http_port:=0', '-p',
                                  f'max_rate_hz:={max_rate_hz!r}', params=False)
        with graph_util.Spawned(cmd, env, tmp / f'viewer_{did}', 'viewer') as sp:
            port = None
            end = time.monotonic() + 60
            while port is None and time.monotonic() < end and sp.proc.poll() is None:
                m = re.search(r'ws://127\.0\.0\.1:(\d+)', sp.stderr + sp.stdout)
                port = int(m.group(1)) if m else None
                time.sleep(0.1)
            if port is None:
                raise RuntimeError(f'the viewer did not start: {sp.stderr[-2000:]}')
            client = foxglove_client.FoxgloveClient('127.0.0.1', port)
            stop = threading.Event()

            def read():
                subscribed = set()
                while not stop.is_set():
                    client.poll(0.1)
                    new = sorted(set(client.channels) - subscribed)
                    if new:
                        client.subscribe(new)
                        subscribed.update(new)
            reader = threading.Thread(target=read, daemon=True)
            reader.start()
            proc = psutil.Process(sp.proc.pid)
            cpu0, wall0 = sum(proc.cpu_times()[:2]), time.time()
            try:
                yield
            finally:
                cpu1, wall1 = sum(proc.cpu_times()[:2]), time.time()
                stop.set()
                reader.join(5)
                client.close()
                stats.update(client_messages=len(client.messages),
                             viewer_cpu_percent=100.0 * (cpu1 - cpu0) / (wall1 - wall0))
    return beside


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--mode', default='dsmc')
    ap.add_argument('--max-rate-hz', type=float, default=50.0)
    args = ap.parse_args(argv)
    runs = {'none': [], 'viewer': []}
    with tempfile.TemporaryDirectory(prefix='bench_viewer_') as tmpd:
        tmp = pathlib.Path(tmpd)
        for _ in range(args.rounds):
            for kind in ('none', 'viewer'):
                stats: dict = {}
                beside = viewer_beside(args.max_rate_hz, stats) if kind == 'viewer' else None
                figs = bench_loop.figures(*bench_loop.run_ndsmc(
                    'real_time', args.duration, args.mode, tmp, beside=beside), 'real_time')
                figs.update(stats)
                figs['loadavg_1min'] = os.getloadavg()[0]
                runs[kind].append(figs)
                print(kind, {k: round(v, 3) if isinstance(v, float) else v
                             for k, v in figs.items()
                             if k in KEYS or k in stats or k == 'loadavg_1min'})
    print(f'\nloop latency, real time, {args.mode}, {args.duration:g} s runs, '
          f'{args.rounds} rounds (medians), {os.cpu_count()} CPUs, '
          f'{platform.processor() or platform.machine()}; viewer at {args.max_rate_hz:g} Hz '
          'with one reading client')
    print(f'{"figure":<24} {"no viewer":>10} {"viewer":>10}')
    table = {}
    for key in KEYS:
        a = float(np.median([r[key] for r in runs['none']]))
        b = float(np.median([r[key] for r in runs['viewer']]))
        table[key] = {'none': a, 'viewer': b}
        print(f'{key:<24} {a:10.3f} {b:10.3f}')
    for key in ('client_messages', 'viewer_cpu_percent'):
        vals = [r[key] for r in runs['viewer'] if key in r]
        if vals:
            print(f'{key:<24} {"":>10} {float(np.median(vals)):10.1f}')
    outdir = ROOT / 'bench' / 'results'
    outdir.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    path = outdir / f'bench_viewer_{stamp}.json'
    path.write_text(json.dumps({'mode': args.mode, 'duration_s': args.duration,
                                'rounds': args.rounds, 'max_rate_hz': args.max_rate_hz,
                                'cpus': os.cpu_count(), 'runs': runs, 'table': table},
                               indent=2))
    print(f'JSON: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
