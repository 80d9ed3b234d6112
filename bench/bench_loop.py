"""Benchmark of the ROS loop (not a test): ndsmc against a bare rclpy relay.

Measured in the same run, each on its own ROS domain, localhost only:

- ndsmc: plant_sim, neural_observer and controller (mode dsmc, config/ parameters), no
  recorder; the figures come from /plant/timing (wall time a state was published, wall
  time its command arrived at the plant).
- baseline: three bare rclpy processes passing Float64MultiArray over the same three
  hops (plant -> /plant/state -> observer -> /observer/estimate -> controller ->
  /controller/command -> plant) with no math and no validation, the same QoS (reliable,
  keep last 10), the same 100 Hz steady-clock timer and the same bookkeeping, spun by
  rclpy's own executor.
- ndsmc again in real time with rclpy's SingleThreadedExecutor (``NDSMC_EXECUTOR=rclpy``)
  instead of the nodes' ndsmc.executor.LeanExecutor: a second table, lean against rclpy.

Figures: loop latency (state published to command received) p50/p99, period jitter p99
(|actual state period - 10 ms|) and deadline misses (command not in by the next tick) in
real time, lockstep speed (simulated s per wall s), and in real time the CPU of the
three processes while the loop steps (user + system, per cent of one core, from their
psutil times sampled every 0.2 s, over the stepping from 1 s after its first state on):
the mean of the three and the busiest. The table prints ndsmc, the
baseline and their ratio; JSON goes to bench/results/bench_loop_<UTC time>.json.

    python bench/bench_loop.py [--duration 10] [--mode dsmc]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

DT = 0.01


# ----------------------------------------------------------------------- the baseline
def relay(role: str, timing: str, duration: float, out: str) -> int:
    """One process of the bare relay (run as ``bench_loop.py --role ROLE``)."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = Node(f'relay_{role}')

    def msg_of(values):
        m = Float64MultiArray()
        m.data = values
        return m

    if role == 'observer':
        pub = node.create_publisher(Float64MultiArray, '/observer/estimate', qos)
        node.create_subscription(
            Float64MultiArray, '/plant/state',
            lambda m: pub.publish(msg_of([m.data[0], m.data[1], m.data[2]] + [0.0] * 6)), qos)
    elif role == 'controller':
        pub = node.create_publisher(Float64MultiArray, '/controller/command', qos)
        node.create_subscription(Float64MultiArray, '/observer/estimate',
                                 lambda m: pub.publish(msg_of([m.data[0], 0.0])), qos)
    else:
        n = int(round(duration / DT))
        pub = node.create_publisher(Float64MultiArray, '/plant/state', qos)
        st = {'k': -1, 'pub': [], 'arr': [], 'started': False, 'done': False}
        wall = Clock(clock_type=ClockType.STEADY_TIME)

        def publish_next():
            st['k'] += 1
            st['arr'].append(-1.0)
            st['pub'].append(time.time())
            pub.publish(msg_of([st['k'] * DT, 0.0, 0.0]))

        def on_command(m):
            now = time.time()
            k = st['k']
            if k < 0 or m.data[0] != k * DT:
                return
            st['arr'][k] = now
            if timing == 'lockstep':
                if k + 1 >= n:
                    st['done'] = True
                else:
                    publish_next()

        def tick():
            if st['k'] + 1 >= n:
                st['done'] = True
                return
            publish_next()

        node.create_subscription(Float64MultiArray, '/controller/command', on_command, qos)
        t0 = time.monotonic()
        while (pub.get_subscription_count() < 1
               or node.count_publishers('/controller/command') < 1
               or time.monotonic() - t0 < 1.0):
            rclpy.spin_once(node, timeout_sec=0.05)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.05)
        if timing == 'lockstep':
            publish_next()
        else:
            node.create_timer(DT, tick, clock=wall)
            publish_next()
        while not st['done']:
            rclpy.spin_once(node, timeout_sec=0.1)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
        pathlib.Path(out).write_text(json.dumps({'pub': st['pub'], 'arr': st['arr']}))
        node.destroy_node()
        rclpy.try_shutdown()
        return 0
    try:
        rclpy.spin(node)
    except BaseException:
        pass
    return 0


# ----------------------------------------------------------------------- the runs
def _spawn(cmd, env, log):
    return subprocess.Popen([str(c) for c in cmd], env=env, stdout=log, stderr=log,
                            cwd=str(ROOT))


class CpuSampler:
    """The user + system CPU seconds of some processes, sampled with the wall time."""

    def __init__(self, procs):
        import psutil
        self._ps = [psutil.Process(p.pid) for p in procs]
        self.rows = []           # (wall time.time(), [cpu s of each process])

    def sample(self):
        cpu = []
        for p in self._ps:
            try:
                t = p.cpu_times()
                cpu.append(t.user + t.system)
            except Exception:            # gone: this sample is incomplete
                return
        self.rows.append((time.time(), cpu))

    def percent(self, start: float, end: float):
        """Per cent of one core of each process between the samples in [start, end]."""
        rows = [r for r in self.rows if start <= r[0] <= end]
        if len(rows) < 2 or rows[-1][0] - rows[0][0] < 1.0:
            return None
        (w0, c0), (w1, c1) = rows[0], rows[-1]
        return [100.0 * (b - a) / (w1 - w0) for a, b in zip(c0, c1)]


def run_baseline(timing: str, duration: float, tmp: pathlib.Path):
    import graph_util
    import rosgraph
    out = tmp / f'relay_{timing}.json'
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        log = open(tmp / f'relay_{timing}.log', 'w')
        me = [sys.executable, __file__, '--timing', timing, '--duration', str(duration),
              '--out', str(out), '--role']
        procs = [_spawn(me + ['controller'], env, log), _spawn(me + ['observer'], env, log)]
        plant = _spawn(me + ['plant'], env, log)
        cpu = CpuSampler(procs + [plant])
        try:
            end = time.monotonic() + duration * 3 + 60
            while plant.poll() is None and time.monotonic() < end:
                cpu.sample()
                time.sleep(0.2)
        finally:
            for p in procs + [plant]:
                graph_util.stop_tree(p, grace=10)
            log.close()
    d = json.loads(out.read_text())
    return np.asarray(d['pub']), np.asarray(d['arr']), cpu


def run_ndsmc(timing: str, duration: float, mode: str, tmp: pathlib.Path,
              executor: str = 'lean'):
    import graph_util
    import rosgraph
    from ndsmc_core import topics
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        env['NDSMC_EXECUTOR'] = executor       # ndsmc.executor.make_executor
        lst = graph_util.Listener(did, name='bench_listener', topics=[topics.PLANT_TIMING.topic])
        log = open(tmp / f'ndsmc_{timing}_{executor}.log', 'w')
        sim = ['-p', 'use_sim_time:=true'] if timing == 'lockstep' else []
        extra = ([] if mode != 'dsmc_ltro' or timing != 'lockstep' else
                 ['-p', "plant_sim:lockstep_sync:=['/controller/command','/observer/estimate']"])
        procs = [
            _spawn(graph_util.node_cmd('controller', '-p', f'controller:mode:={mode}', *sim),
                   env, log),
            _spawn(graph_util.node_cmd('neural_observer', *sim), env, log)]
        plant = _spawn(graph_util.node_cmd(
            'plant_sim', '-p', f'plant_sim:timing:={timing}',
            '-p', f'plant_sim:duration:={float(duration)}', *sim, *extra), env, log)
        rows = lst.got[topics.PLANT_TIMING.topic]
        cpu = CpuSampler(procs + [plant])
        try:
            end = time.monotonic() + duration * 3 + 60
            while plant.poll() is None and time.monotonic() < end:
                cpu.sample()
                lst.spin_for(0.2)
            lst.spin_for(0.5)
        finally:
            for p in procs + [plant]:
                graph_util.stop_tree(p, grace=10)
            lst.close()
            log.close()
    if plant.returncode != 0:
        raise RuntimeError(f'plant_sim exited {plant.returncode}; see {tmp}')
    arr = np.asarray(rows, dtype=float).reshape(-1, topics.PLANT_TIMING.size)
    arr = arr[np.argsort(arr[:, 0])]
    return arr[:, 1], arr[:, 2], cpu


def figures(pub: np.ndarray, arr: np.ndarray, cpu: CpuSampler, timing: str) -> dict:
    ok = arr > 0
    lat = (arr[ok] - pub[ok]) * 1e3
    out = {'steps': int(pub.size), 'commands': int(ok.sum())}
    if timing == 'real_time':
        per = np.diff(pub) * 1e3
        # A command arriving after the next state was published missed its deadline.
        late = np.zeros(pub.size, bool)
        late[:-1] = ~ok[:-1] | (arr[:-1] > pub[1:])
        late[-1] = not ok[-1]
        out.update(latency_ms_p50=float(np.percentile(lat, 50)),
                   latency_ms_p99=float(np.percentile(lat, 99)),
                   period_jitter_ms_p99=float(np.percentile(np.abs(per - DT * 1e3), 99)),
                   deadline_misses=int(late.sum()))
        busy = cpu.percent(float(pub[0]) + 1.0, float(pub[-1]))
        if busy is not None:
            out.update(cpu_percent_mean=float(np.mean(busy)), cpu_percent_max=max(busy))
    else:
        wall = float(arr[ok].max() - pub[0])
        out.update(lockstep_sim_s_per_wall_s=pub.size * DT / wall, wall_s=wall,
                   latency_ms_p50=float(np.percentile(lat, 50)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description='ndsmc loop benchmark against a bare relay')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--mode', default='dsmc')
    ap.add_argument('--role', choices=('plant', 'observer', 'controller'))
    ap.add_argument('--timing', default='real_time')
    ap.add_argument('--out')
    args = ap.parse_args(argv)
    if args.role:
        return relay(args.role, args.timing, args.duration, args.out)

    results = {}
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmpd:
        tmp = pathlib.Path(tmpd)
        for timing in ('real_time', 'lockstep'):
            results[timing] = {
                'ndsmc': figures(*run_ndsmc(timing, args.duration, args.mode, tmp), timing),
                'baseline': figures(*run_baseline(timing, args.duration, tmp), timing)}
        # The nodes' executor against rclpy's own (NDSMC_EXECUTOR=rclpy), same run.
        rclpy_ex = figures(*run_ndsmc('real_time', args.duration, args.mode, tmp,
                                      executor='rclpy'), 'real_time')
    rows = [('real_time', 'latency_ms_p50'), ('real_time', 'latency_ms_p99'),
            ('real_time', 'period_jitter_ms_p99'), ('real_time', 'deadline_misses'),
            ('real_time', 'cpu_percent_mean'), ('real_time', 'cpu_percent_max'),
            ('lockstep', 'lockstep_sim_s_per_wall_s'), ('lockstep', 'latency_ms_p50')]
    print(f'ndsmc loop ({args.mode}, {args.duration:g} s runs) vs bare rclpy relay, '
          f'{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}')
    print(f'{"timing":<10} {"figure":<28} {"ndsmc":>10} {"relay":>10} {"ratio":>8}')
    table = []
    for timing, key in rows:
        a, b = results[timing]['ndsmc'].get(key), results[timing]['baseline'].get(key)
        if a is None or b is None:          # too short a run to sample the CPU
            continue
        ratio = (a / b) if b else None
        table.append({'timing': timing, 'figure': key, 'ndsmc': a, 'baseline': b,
                      'ratio': ratio})
        rs = f'{ratio:8.2f}' if ratio is not None else f'{"-":>8}'
        print(f'{timing:<10} {key:<28} {a:10.3f} {b:10.3f} {rs}')
    print(f'\nndsmc with ndsmc.executor.LeanExecutor vs with rclpy\'s SingleThreadedExecutor '
          f'(real time)')
    print(f'{"figure":<28} {"lean":>10} {"rclpy":>10} {"ratio":>8}')
    executor_table = []
    for key in ('cpu_percent_mean', 'cpu_percent_max', 'latency_ms_p50', 'latency_ms_p99',
                'deadline_misses'):
        a, b = results['real_time']['ndsmc'].get(key), rclpy_ex.get(key)
        if a is None or b is None:
            continue
        ratio = (a / b) if b else None
        executor_table.append({'figure': key, 'lean': a, 'rclpy': b, 'ratio': ratio})
        rs = f'{ratio:8.2f}' if ratio is not None else f'{"-":>8}'
        print(f'{key:<28} {a:10.3f} {b:10.3f} {rs}')
    outdir = ROOT / 'bench' / 'results'
    outdir.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    path = outdir / f'bench_loop_{stamp}.json'
    path.write_text(json.dumps({'mode': args.mode, 'duration_s': args.duration,
                                'cpus': os.cpu_count(), 'results': results,
                                'rclpy_executor': rclpy_ex, 'table': table,
                                'executor_table': executor_table}, indent=2))
    print(f'JSON: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
