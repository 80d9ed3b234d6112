"""A stand-in for a hardware driver: an independent Duffing-Holmes "rig" on the topics.

Its own process and its own physics (NOT plant_sim, NOT ndsmc_core.plant): the plant of
method.md integrated in wall-clock time with a fixed-step RK4 of 1 ms sub-steps, the
input held from the moment each command *arrives* (as a DAC would), and the state
sampled roughly every 10 ms with jitter. Each sample is published on /plant/state as
[t, x1, x2] stamped with the driver's own sampling time t (seconds since its start),
like a driver stamping its ADC reads. No /plant/uncertainty: real hardware has no truth.

It waits until /plant/state has ``--subscribers`` subscribers and /controller/command a
publisher, lets the graph settle, then runs ``--duration`` seconds and exits 0.

    python tests/hardware_standin.py --duration 10 --jitter-ms 3 --subscribers 3

``--restart-clock-at S`` restarts the stamp clock at 0 (then advancing again) S seconds
into the run, as a driver that was restarted does; the physics goes on.
``--stall-at S --stall-for D`` publishes no sample from S to S + D seconds into the run
(a driver process descheduled or blocked), while the physics goes on under the held
input; sampling then resumes on the same clock.
``--latency-ms LO,HI`` applies each command a further U(LO, HI) ms after it arrives (in
order: a rig with a slow actuator path or link), ``--late P,LO,HI`` a share P of them
a further U(LO, HI) ms later still (a descheduled process, another host), and
``--echo`` publishes /plant/timing with ``applied_from`` as examples/hardware_driver.py
does (its ``AppliedEcho``), with the times at which the rig applied each command.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


def f(t, x1, x2, v):
    """x1' = x2 + x1 sin x2, x2' = v + x1 - x1^3 - 0.5 x2 + 1.3 cos t (method.md)."""
    return (x2 + x1 * math.sin(x2),
            v + x1 - x1 ** 3 - 0.5 * x2 + 1.3 * math.cos(t))


class Rig:
    """The physical plant: integrates in 1 ms RK4 sub-steps up to any time."""

    def __init__(self, x0, h=1e-3):
        self.t = 0.0
        self.x1, self.x2 = x0
        self.h = h

    def advance_to(self, t_end, v):
        while self.t < t_end - 1e-12:
            h = min(self.h, t_end - self.t)
            t, a, b = self.t, self.x1, self.x2
            k1 = f(t, a, b, v)
            k2 = f(t + h / 2, a + h / 2 * k1[0], b + h / 2 * k1[1], v)
            k3 = f(t + h / 2, a + h / 2 * k2[0], b + h / 2 * k2[1], v)
            k4 = f(t + h, a + h * k3[0], b + h * k3[1], v)
            self.x1 = a + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.x2 = b + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            self.t = t + h


TIMING_LABEL = 't,state_pub_wall,command_arrival_wall,command_stamp,applied_from'


def _array(label, data):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg.data = [float(x) for x in data]
    return msg


def _applied_echo():
    """The example driver's AppliedEcho (safe output 0: the stand-in starts at v = 0)."""
    import importlib.util
    import pathlib
    path = pathlib.Path(__file__).resolve().parent.parent / 'examples' / 'hardware_driver.py'
    spec = importlib.util.spec_from_file_location('hardware_driver', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.TIMING_LABEL == TIMING_LABEL, mod.TIMING_LABEL
    return mod.AppliedEcho(safe_output=0.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--period', type=float, default=0.01)
    ap.add_argument('--jitter-ms', type=float, default=3.0,
                    help='uniform jitter of each sampling instant, +- ms')
    ap.add_argument('--subscribers', type=int, default=2,
                    help='/plant/state subscribers to wait for (observer, controller, '
                         'recorder)')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--wait-timeout', type=float, default=60.0)
    ap.add_argument('--restart-clock-at', type=float, default=None, metavar='S',
                    help='S seconds into the run, restart the stamp clock at 0 (as a '
                         'restarted driver does); the physics goes on')
    ap.add_argument('--stall-at', type=float, default=None, metavar='S',
                    help='S seconds into the run, publish nothing for --stall-for seconds')
    ap.add_argument('--stall-for', type=float, default=0.3, metavar='D')
    ap.add_argument('--latency-ms', default='0,0', metavar='LO,HI',
                    help='apply each command U(LO, HI) ms after its arrival (default 0,0)')
    ap.add_argument('--late', default='0,0,0', metavar='P,LO,HI',
                    help='a share P of the commands a further U(LO, HI) ms later still, '
                         'in order (default none)')
    ap.add_argument('--echo', action='store_true',
                    help='publish /plant/timing with applied_from (the applied-command echo)')
    args = ap.parse_args(argv)
    try:
        lat_lo, lat_hi = (float(v) * 1e-3 for v in args.latency_ms.split(','))
    except ValueError:
        ap.error(f'--latency-ms {args.latency_ms!r}: expected LO,HI in ms')
    if not 0.0 <= lat_lo <= lat_hi:
        ap.error(f'--latency-ms {args.latency_ms!r}: expected 0 <= LO <= HI')
    try:
        late_p, late_lo, late_hi = (float(v) for v in args.late.split(','))
    except ValueError:
        ap.error(f'--late {args.late!r}: expected P,LO,HI (a share, then ms)')
    if not (0.0 <= late_p <= 1.0 and 0.0 <= late_lo <= late_hi):
        ap.error(f'--late {args.late!r}: expected 0 <= P <= 1 and 0 <= LO <= HI')
    late_lo, late_hi = late_lo * 1e-3, late_hi * 1e-3
    if args.echo and args.restart_clock_at is not None:
        ap.error('--echo with --restart-clock-at: the echo names stamps of one clock')
    rng = random.Random(args.seed)
    lat_rng = random.Random(args.seed + 1)
    late_rng = random.Random(args.seed + 2)     # drawn only with --late

    rclpy.init()
    node = Node('hardware_standin')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64MultiArray, '/plant/state', qos)
    pub_timing = node.create_publisher(Float64MultiArray, '/plant/timing', qos)
    rig = Rig((-1.0, 3.0))
    state = {'v': 0.0, 't0': None, 'wall0': None, 'commands': 0}
    queue = []                  # (time to apply, stamp, v), in order
    echo = _applied_echo() if args.echo else None

    def now():
        return time.monotonic() - state['t0']

    def apply_due(t):
        while queue and queue[0][0] <= t:
            t_apply, stamp, v = queue.pop(0)
            rig.advance_to(max(t_apply, rig.t), state['v'])  # the old input up to then
            state['v'] = v
            if echo is not None:
                echo.command(stamp, state['wall0'] + rig.t)

    def on_command(msg):
        if state['t0'] is None or len(msg.data) != 2 or not all(map(math.isfinite, msg.data)):
            return
        t_apply = now() + lat_rng.uniform(lat_lo, lat_hi)
        if late_p > 0.0 and late_rng.random() < late_p:
            t_apply += late_rng.uniform(late_lo, late_hi)
        queue.append((max(t_apply, queue[-1][0] if queue else 0.0), float(msg.data[0]),
                      float(msg.data[1])))
        state['commands'] += 1
        apply_due(now())

    node.create_subscription(Float64MultiArray, '/controller/command', on_command, qos)

    t_wait = time.monotonic()
    while (pub.get_subscription_count() < args.subscribers
           or node.count_publishers('/controller/command') < 1):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - t_wait > args.wait_timeout:
            print('hardware_standin: graph not ready', file=sys.stderr)
            return 1
    settle = time.monotonic() + 1.5
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)

    label = 't,x1,x2'
    state['t0'] = time.monotonic()
    state['wall0'] = time.time()
    k = 0
    n = int(round(args.duration / args.period))
    offset = 0.0     # stamp = rig time - offset; a clock restart sets it to the rig time
    while k < n:
        due = k * args.period + rng.uniform(-args.jitter_ms, args.jitter_ms) * 1e-3
        due = max(due, rig.t)
        while now() < due:
            rclpy.spin_once(node, timeout_sec=max(0.0, min(0.002, due - now())))
            apply_due(min(now(), due))
        apply_due(due)
        if (args.stall_at is not None
                and args.stall_at <= k * args.period < args.stall_at + args.stall_for):
            if k * args.period < args.stall_at + args.period:
                print(f'hardware_standin: stalled at t={now():.3f} for {args.stall_for} s',
                      file=sys.stderr, flush=True)
            k += 1
            continue
        t = now()
        rig.advance_to(t, state['v'])
        if args.restart_clock_at is not None and offset == 0.0 and t >= args.restart_clock_at:
            offset = rig.t - args.period
            print(f'hardware_standin: clock restarted at 0 at t={rig.t:.3f}', file=sys.stderr,
                  flush=True)
        if echo is not None:
            row = echo.sampled(rig.t, state['wall0'] + rig.t)
            if row is not None:
                pub_timing.publish(_array(TIMING_LABEL, row))
        pub.publish(_array(label, [rig.t - offset, rig.x1, rig.x2]))
        k += 1
    # Let the last command come back (and be recorded) before leaving.
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'hardware_standin: {n} samples, {state["commands"]} commands, '
          f'final x = ({rig.x1:.4g}, {rig.x2:.4g})', file=sys.stderr)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
