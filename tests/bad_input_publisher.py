"""A stray second publisher of bad input on /plant/state and /observer/estimate.

``python tests/bad_input_publisher.py --repeat N --after S [--hold S]``

Waits until the loop runs (a real /plant/state message has come), waits ``--after``
seconds more, then publishes every bad-input class of issue 10, ``--repeat`` times
each, one message every ``--spacing`` seconds, on both topics, as node ``bad_input``:

====================  =====================================  =============
class                 message (state; the estimate likewise)  dropped as
====================  =====================================  =============
empty                 ``[]``                                  size
short                 ``[t, 1.0]``                            size
too_long              ``[t, 1, 2, 3]``                        size
wrong_label           ``t,a,b`` labelled, 3 values            label
nan                   ``[t, nan, 0]``                         non_finite
inf                   ``[t, 0, inf]``                         non_finite
absurd                ``[1.0, 1e300, -1e300]``                magnitude
stamp_backwards       ``[t - 1, 0, 0]``                       old
stamp_far_future      ``[1e12, 0, 0]``                        jump
====================  =====================================  =============

t is the newest real stamp seen. Every message except the wrong-label one carries no
``layout.dim`` (as ``ros2 topic pub`` sends it), so the test can tell the injected
messages from the real, labelled ones in the bag. It prints ``sent <class> <topic> <n>``
per class and ``done`` at the end, then stays ``--hold`` seconds (the second publisher
is still in the graph) and exits 0.
"""

import argparse
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ndsmc_core import topics
from ndsmc_core.scenario import JUNK_KINDS

#: class -> (reason it is dropped for, builder(t, n) -> (data, label or None)): the one
#: list of bad-input classes, shared with the simulated graph's junk faults.
CLASSES = JUNK_KINDS
LAYOUTS = (topics.STATE, topics.ESTIMATE)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--after', type=float, default=1.0)
    ap.add_argument('--spacing', type=float, default=0.02)
    ap.add_argument('--hold', type=float, default=2.0)
    ap.add_argument('--timeout', type=float, default=90.0)
    a = ap.parse_args(rclpy.utilities.remove_ros_args(sys.argv)[1:])
    rclpy.init()
    node = rclpy.create_node('bad_input')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {lay.topic: node.create_publisher(Float64MultiArray, lay.topic, qos)
            for lay in LAYOUTS}
    newest = {'t': None}

    def on_state(msg):
        dims = msg.layout.dim
        if dims and dims[0].label == topics.STATE.label and len(msg.data) == 3:
            newest['t'] = float(msg.data[0])

    node.create_subscription(Float64MultiArray, topics.STATE.topic, on_state, qos)
    deadline = time.monotonic() + a.timeout
    while newest['t'] is None:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline:
            print('bad_input: the loop never ran', file=sys.stderr)
            return 3
    end = time.monotonic() + a.after
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    for name, (_reason, build) in CLASSES.items():
        for lay in LAYOUTS:
            for _ in range(a.repeat):
                rclpy.spin_once(node, timeout_sec=0.0)
                data, label = build(newest['t'], lay.size - 1)
                msg = Float64MultiArray()
                if label is not None:
                    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data),
                                                          stride=len(data))]
                msg.data = [float(v) for v in data]
                pubs[lay.topic].publish(msg)
                time.sleep(a.spacing)
            print(f'sent {name} {lay.topic} {a.repeat}', flush=True)
    for pub in pubs.values():
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    print('done', flush=True)
    end = time.monotonic() + a.hold
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
