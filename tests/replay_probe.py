"""Drive a paused replay through its controls over DDS and report what arrived, as JSON.

``python tests/replay_probe.py TOPIC``: subscribes to TOPIC (Float64MultiArray, its
element 0 is the stamp t) and, against a replay started with ``--start-paused``:
waits 1 s (nothing may arrive), calls ``~/play_next`` three times, asks ``~/is_paused``,
sets the parameter ``rate`` to a bad value, ``seek`` outside the bag, then ``rate`` 4
and ``seek`` 5 s, ``~/resume``, ``~/pause`` after 50 more messages (nothing may arrive
while paused), ``~/toggle_paused``, and collects until 2 s pass without a message.
Prints one JSON object with the stamps received in each phase and the replies.
"""

import json
import sys
import time

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger


def main():
    topic = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node('replay_probe')
    got = []
    node.create_subscription(Float64MultiArray, topic, lambda m: got.append(m.data[0]),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)

    def call(srv_type, name, request):
        cli = node.create_client(srv_type, name)
        if not cli.wait_for_service(timeout_sec=20.0):
            raise SystemExit(f'{name} unavailable')
        fut = cli.call_async(request)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
        return fut.result()

    def trigger(name):
        res = call(Trigger, f'/replay/{name}', Trigger.Request())
        return [res.success, res.message]

    def set_param(name, value):
        req = SetParameters.Request()
        req.parameters = [Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))]
        res = call(SetParameters, '/replay/set_parameters', req).results[0]
        return [res.successful, res.reason]

    out = {}
    trigger('is_paused')                 # the services are up
    spin(1.0)
    out['while_paused'] = list(got)
    out['play_next'] = [trigger('play_next') for _ in range(3)]
    spin(1.0)
    out['stepped'] = list(got)
    out['is_paused'] = trigger('is_paused')
    out['bad_rate'] = set_param('rate', -1.0)
    out['bad_seek'] = set_param('seek', 1e300)
    out['rate'] = set_param('rate', 4.0)
    out['seek'] = set_param('seek', 5.0)
    n0 = len(got)
    out['resume'] = trigger('resume')
    deadline = time.monotonic() + 30.0
    while len(got) < n0 + 50 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)
    out['pause'] = trigger('pause')
    spin(0.3)                            # what was on the wire when it paused
    at_pause = len(got)
    spin(1.0)
    out['during_pause'] = got[at_pause:]
    out['toggle'] = trigger('toggle_paused')
    last, count = time.monotonic(), len(got)
    while time.monotonic() - last < 2.0:
        rclpy.spin_once(node, timeout_sec=0.05)
        if len(got) != count:
            last, count = time.monotonic(), len(got)
    out['after_seek'] = got[n0:]
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
