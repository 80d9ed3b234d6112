"""Benchmark of the ROS loop (not a test): ndsmc against a bare rclpy relay.

Measured in the same run, each on its own ROS domain, localhost only:

- ndsmc: plant_sim, neural_observer and controller (mode dsmc, config/ parameters), no
  recorder; the figures come from /plant/timing (wall time a state was published, wall
  time its command arrived at the plant).
- baseline: three bare rclpy processes passing Float64MultiArray over the same three
  hops (plant -> /plant/state -> observer -> /observer/estimate -> controller ->
  /controller/command -> plant) with no math and no validation, the same QoS (reliable,
  keep last 10), the same 100 Hz steady-clock timer and the same bookkeeping, spun by
  the same executor as the nodes, the same way (``ndsmc.executor``: ``NDSMC_EXECUTOR``,
  one ``spin_step`` at a time).
- both again in real time on rclpy's SingleThreadedExecutor (``NDSMC_EXECUTOR=rclpy``):
  each executor's ratio against its own relay, and a second table of the nodes on the
  EventsExecutor (their default) against the nodes on rclpy's executor.

Figures: loop latency (state published to command received) p50/p99, period jitter p99
(|actual state period - 10 ms|) and deadline misses (command not in by the next tick) in
real time, lockstep speed (simulated s per wall s), and in real time the CPU of the
three processes while the loop steps (user + system, per cent of one core, from their
psutil times sampled every 0.2 s, over the stepping from 1 s after its first state on):
the mean of the three and the busiest. The table prints ndsmc, the
baseline and their ratio; JSON goes to bench/results/bench_loop_<UTC time>.json.

- ndsmc composed (``--composed``): plant_sim, the observer and the controller as nodes of
  one process and one executor, against the separate processes of the same run.
- a second bare relay with the nodes' topology (``--role ROLE --fanout``): every topic
  the loop nodes publish and take, in the nodes' order, sizes, labels and QoS depths,
  still no math and no validation. The nodes against it leave only their own per-message work;
  it against the three-hop relay is what the topology costs.

``--dt 0.001`` runs everything (nodes, relay, figures) at 1 kHz.

    python bench/bench_loop.py [--duration 10] [--mode dsmc] [--dt 0.01]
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
def relay(role: str, timing: str, duration: float, out: str, fanout: bool = False) -> int:
    """One process of the bare relay (run as ``bench_loop.py --role ROLE [--fanout]``).

    ``fanout``: the nodes' own topology instead of three hops: every topic the loop
    nodes publish and subscribe (the plant's /plant/timing before and /plant/uncertainty
    after each state, the observer's /observer/weights, the controller's
    /controller/internals; the controller also takes /plant/state, the observer
    /controller/command and /plant/timing), with the nodes' message sizes and QoS
    depths (``config/``), and still no math and no validation. What is left between it
    and the nodes is their Python.
    """
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from ndsmc import messages
    from ndsmc.executor import make_executor, spin_step
    from ndsmc_core import topics
    rclpy.init()
    if fanout:      # the nodes' depths (config/*.yaml: qos_publisher_depth, qos_depth)
        qos_pub = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    else:
        qos_pub = qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = Node(f'relay_{role}')
    ex = make_executor()           # NDSMC_EXECUTOR, as the nodes
    ex.add_node(node)
    # as the nodes: a steady poll timer bounds the untimed waits of rclpy's executor
    node.create_timer(0.1, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def msg_of(values, layout=None):
        if fanout and layout is not None:    # labelled, as the nodes send them
            return messages.to_msg(layout, values)
        m = Float64MultiArray()
        m.data = values
        return m

    def publisher(layout):
        return node.create_publisher(Float64MultiArray, layout.topic, qos_pub)

    def sink(layout):   # a subscription that only takes the message, as a node must
        node.create_subscription(Float64MultiArray, layout.topic, lambda m: None, qos)

    if role == 'observer':
        pub = publisher(topics.ESTIMATE)
        extra = publisher(topics.WEIGHTS) if fanout else None

        def on_state(m):
            pub.publish(msg_of([m.data[0], m.data[1], m.data[2]]
                               + [0.0] * (topics.ESTIMATE.size - 3), topics.ESTIMATE))
            if extra is not None:
                extra.publish(msg_of([m.data[0]] + [0.0] * (topics.WEIGHTS.size - 1),
                                     topics.WEIGHTS))
        node.create_subscription(Float64MultiArray, topics.STATE.topic, on_state, qos)
        if fanout:
            sink(topics.COMMAND)
            sink(topics.PLANT_TIMING)
    elif role == 'controller':
        pub = publisher(topics.COMMAND)
        extra = publisher(topics.INTERNALS) if fanout else None

        def on_estimate(m):
            pub.publish(msg_of([m.data[0], 0.0], topics.COMMAND))
            if extra is not None:
                extra.publish(msg_of([m.data[0]] + [0.0] * (topics.INTERNALS.size - 1),
                                     topics.INTERNALS))
        node.create_subscription(Float64MultiArray, topics.ESTIMATE.topic, on_estimate, qos)
        if fanout:
            sink(topics.STATE)
    else:
        n = int(round(duration / DT))
        pub = publisher(topics.STATE)
        timing_pub = publisher(topics.PLANT_TIMING) if fanout else None
        unc_pub = publisher(topics.UNCERTAINTY) if fanout else None
        st = {'k': -1, 'pub': [], 'arr': [], 'started': False, 'done': False}
        wall = Clock(clock_type=ClockType.STEADY_TIME)

        def publish_next():
            if timing_pub is not None and st['k'] >= 0:     # step k's echo, as the plant
                timing_pub.publish(msg_of([st['k'] * DT, 0.0, 0.0, st['k'] * DT],
                                          topics.PLANT_TIMING))
            st['k'] += 1
            st['arr'].append(-1.0)
            st['pub'].append(time.time())
            pub.publish(msg_of([st['k'] * DT, 0.0, 0.0], topics.STATE))
            if unc_pub is not None:
                unc_pub.publish(msg_of([st['k'] * DT, 0.0, 0.0], topics.UNCERTAINTY))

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

        node.create_subscription(Float64MultiArray, topics.COMMAND.topic, on_command, qos)
        t0 = time.monotonic()
        subscribers = 2 if fanout else 1
        while (pub.get_subscription_count() < subscribers
               or node.count_publishers(topics.COMMAND.topic) < 1
               or time.monotonic() - t0 < 1.0):
            ex.spin_once(timeout_sec=0.05)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            ex.spin_once(timeout_sec=0.05)
        if timing == 'lockstep':
            publish_next()
        else:
            node.create_timer(DT, tick, clock=wall)
            publish_next()
        while not st['done']:
            spin_step(ex)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        pathlib.Path(out).write_text(json.dumps({'pub': st['pub'], 'arr': st['arr']}))
        node.destroy_node()
        rclpy.try_shutdown()
        return 0
    try:
        while rclpy.ok():
            spin_step(ex)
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


def run_baseline(timing: str, duration: float, tmp: pathlib.Path, executor: str = 'events',
                 fanout: bool = False):
    import graph_util
    import rosgraph
    out = tmp / f'relay_{timing}_{executor}_{fanout}.json'
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        env['NDSMC_EXECUTOR'] = executor
        log = open(tmp / f'relay_{timing}_{executor}_{fanout}.log', 'w')
        me = [sys.executable, __file__, '--timing', timing, '--duration', str(duration),
              '--dt', repr(DT), '--out', str(out), *(['--fanout'] if fanout else []),
              '--role']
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
              executor: str = 'events', composed: bool = False, beside=None):
    """One run of the nodes; ``beside(did, env, tmp)``: a context manager around it.

    ``beside`` starts whatever runs beside the loop on its domain (bench/bench_viewer.py:
    the viewer and a client) before the nodes and stops it after them.
    """
    import contextlib

    import graph_util
    import rosgraph
    from ndsmc_core import topics
    with rosgraph.domain_id() as did:
        env = rosgraph.ros_env(did)
        env['NDSMC_EXECUTOR'] = executor       # ndsmc.executor.make_executor
        side = contextlib.ExitStack()
        if beside is not None:
            side.enter_context(beside(did, env, tmp))
        lst = graph_util.Listener(did, name='bench_listener', topics=[topics.PLANT_TIMING.topic])
        log = open(tmp / f'ndsmc_{timing}_{executor}_{composed}.log', 'w')
        sim = ['-p', 'use_sim_time:=true'] if timing == 'lockstep' else []
        extra = ([] if mode != 'dsmc_ltro' or timing != 'lockstep' else
                 ['-p', "plant_sim:lockstep_sync:=['/controller/command','/observer/estimate']"])
        dts = {n: ['-p', f'{n}:dt:={DT!r}'] for n in ('plant_sim', 'neural_observer',
                                                        'controller')}
        ctrl = ['-p', f'controller:mode:={mode}', *sim, *dts['controller']]
        obs = [*sim, *dts['neural_observer']]
        plant_args = ['-p', f'plant_sim:timing:={timing}',
                      '-p', f'plant_sim:duration:={float(duration)}', *sim, *extra,
                      *dts['plant_sim']]
        if composed:
            files = [a for n in ('common', 'plant_sim', 'neural_observer', 'controller')
                     for a in ('--params-file', str(graph_util.CONFIG / f'{n}.yaml'))]
            procs = []
            plant = _spawn([graph_util.PREFIX / 'composed', '--ros-args', *files, *ctrl, *obs,
                            *plant_args], env, log)
        else:
            procs = [_spawn(graph_util.node_cmd('controller', *ctrl), env, log),
                     _spawn(graph_util.node_cmd('neural_observer', *obs), env, log)]
            plant = _spawn(graph_util.node_cmd('plant_sim', *plant_args), env, log)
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
            side.close()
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
        if not ok.any():            # every command late: no latency to report
            lat = np.array([np.nan])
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
            out.update(cpu_percent_mean=float(np.mean(busy)), cpu_percent_max=max(busy),
                       cpu_percent_sum=float(np.sum(busy)), cpu_percent_each=busy)
    else:
        wall = float(arr[ok].max() - pub[0])
        out.update(lockstep_sim_s_per_wall_s=pub.size * DT / wall, wall_s=wall,
                   latency_ms_p50=float(np.percentile(lat, 50)))
    return out


def compare(title: str, names, a_figs: dict, b_figs: dict, keys) -> list:
    """Print and return the figures ``keys`` of two runs side by side with their ratio."""
    print(f'\n{title}')
    print(f'{"figure":<28} {names[0]:>10} {names[1]:>10} {"ratio":>8}')
    rows = []
    for key in keys:
        a, b = a_figs.get(key), b_figs.get(key)
        if a is None or b is None:          # too short a run to sample the CPU
            continue
        ratio = (a / b) if b else None
        rows.append({'figure': key, names[0]: a, names[1]: b, 'ratio': ratio})
        rs = f'{ratio:8.2f}' if ratio is not None else f'{"-":>8}'
        print(f'{key:<28} {a:10.3f} {b:10.3f} {rs}')
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description='ndsmc loop benchmark against a bare relay')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--mode', default='dsmc')
    ap.add_argument('--role', choices=('plant', 'observer', 'controller'))
    ap.add_argument('--timing', default='real_time')
    ap.add_argument('--dt', type=float, default=0.01, help='sampling period [s]')
    ap.add_argument('--out')
    ap.add_argument('--fanout', action='store_true',
                    help="with --role: the relay with the nodes' topology")
    args = ap.parse_args(argv)
    global DT
    DT = args.dt
    if args.role:
        return relay(args.role, args.timing, args.duration, args.out, args.fanout)

    results = {}
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmpd:
        tmp = pathlib.Path(tmpd)
        # each executor against a relay on the same executor, in the same run
        for ex, timing in (('events', 'real_time'), ('events', 'lockstep'),
                           ('rclpy', 'real_time')):
            results[f'{ex}/{timing}'] = {
                'ndsmc': figures(*run_ndsmc(timing, args.duration, args.mode, tmp, ex),
                                 timing),
                'baseline': figures(*run_baseline(timing, args.duration, tmp, ex), timing)}
        composed = figures(*run_ndsmc('real_time', args.duration, args.mode, tmp, 'events',
                                      composed=True), 'real_time')
        fanout = figures(*run_baseline('real_time', args.duration, tmp, 'events',
                                       fanout=True), 'real_time')
    rows = [('real_time', 'latency_ms_p50'), ('real_time', 'latency_ms_p99'),
            ('real_time', 'period_jitter_ms_p99'), ('real_time', 'deadline_misses'),
            ('real_time', 'cpu_percent_mean'), ('real_time', 'cpu_percent_max'),
            ('lockstep', 'lockstep_sim_s_per_wall_s'), ('lockstep', 'latency_ms_p50')]
    print(f'ndsmc loop ({args.mode}, {args.duration:g} s runs, dt {DT:g} s) vs bare rclpy '
          'relay on the '
          f'same executor, {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}')
    print(f'{"executor":<9} {"timing":<10} {"figure":<28} {"ndsmc":>10} {"relay":>10} '
          f'{"ratio":>8}')
    table = []
    for ex in ('events', 'rclpy'):
        for timing, key in rows:
            res = results.get(f'{ex}/{timing}')
            if res is None:
                continue
            a, b = res['ndsmc'].get(key), res['baseline'].get(key)
            if a is None or b is None:          # too short a run to sample the CPU
                continue
            ratio = (a / b) if b else None
            table.append({'executor': ex, 'timing': timing, 'figure': key, 'ndsmc': a,
                          'baseline': b, 'ratio': ratio})
            rs = f'{ratio:8.2f}' if ratio is not None else f'{"-":>8}'
            print(f'{ex:<9} {timing:<10} {key:<28} {a:10.3f} {b:10.3f} {rs}')
    executor_table = compare(
        "ndsmc on rclpy's EventsExecutor (the default) vs on its SingleThreadedExecutor "
        '(real time)', ('events', 'rclpy'),
        results['events/real_time']['ndsmc'], results['rclpy/real_time']['ndsmc'],
        ('cpu_percent_mean', 'cpu_percent_max', 'latency_ms_p50', 'latency_ms_p99',
         'deadline_misses'))
    composed_table = compare(
        'ndsmc composed (one process, one EventsExecutor) vs separate processes '
        '(real time; CPU: all the loop processes together)', ('composed', 'separate'),
        composed, results['events/real_time']['ndsmc'],
        ('cpu_percent_sum', 'latency_ms_p50', 'latency_ms_p99', 'period_jitter_ms_p99',
         'deadline_misses'))
    fanout_table = compare(
        "ndsmc vs a bare relay with the nodes' topology (every topic, size and QoS depth "
        'of the loop nodes, no math; EventsExecutor, real time)', ('ndsmc', 'fanout'),
        results['events/real_time']['ndsmc'], fanout,
        ('latency_ms_p50', 'latency_ms_p99', 'period_jitter_ms_p99', 'deadline_misses',
         'cpu_percent_mean', 'cpu_percent_max'))
    hops_table = compare(
        "the relay with the nodes' topology vs the three-hop relay (EventsExecutor, real "
        'time): what the topology itself costs', ('fanout', 'relay'),
        fanout, results['events/real_time']['baseline'],
        ('latency_ms_p50', 'latency_ms_p99', 'period_jitter_ms_p99', 'deadline_misses',
         'cpu_percent_mean', 'cpu_percent_max'))
    outdir = ROOT / 'bench' / 'results'
    outdir.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    path = outdir / f'bench_loop_{stamp}.json'
    path.write_text(json.dumps({'mode': args.mode, 'duration_s': args.duration,
                                'cpus': os.cpu_count(), 'results': results,
                                'dt': DT, 'table': table, 'composed': composed,
                                'composed_table': composed_table,
                                'fanout': fanout, 'fanout_table': fanout_table,
                                'fanout_vs_relay_table': hops_table,
                                'executor_table': executor_table}, indent=2))
    print(f'JSON: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
