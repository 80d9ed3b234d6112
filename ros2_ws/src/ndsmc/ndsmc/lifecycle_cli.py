"""``lifecycle NODE TRANSITION``: drive a managed node, like ``ros2 lifecycle set``.

    lifecycle NODE configure|activate|deactivate|cleanup|shutdown
    lifecycle NODE get

NODE is a managed node: ``controller``, ``neural_observer`` or ``plant_sim``.

Calls the node's ``~/change_state`` (``~/get_state``) service of lifecycle_msgs and
prints the state reached. Exit status 0 on success, 1 if the transition failed (the
node's log says why), 2 on bad usage or when the node's service does not appear within
``--timeout`` seconds. For the PyPI-wheel installs without ros2cli; with ros2cli,
``ros2 lifecycle set /controller configure`` does the same.
"""

from __future__ import annotations

import argparse
import sys

TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='lifecycle', description=__doc__.split('\n')[0])
    p.add_argument('node', help='node name: controller, neural_observer or plant_sim')
    p.add_argument('transition', choices=TRANSITIONS + ('get',))
    p.add_argument('--timeout', type=float, default=30.0)
    args = p.parse_args(argv)
    import rclpy
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    rclpy.init()
    node = rclpy.create_node('ndsmc_lifecycle_cli')
    name = '/' + args.node.strip('/')
    try:
        get = node.create_client(GetState, f'{name}/get_state')
        if not get.wait_for_service(timeout_sec=args.timeout):
            print(f'lifecycle: {name} has no get_state service (not running, or not a '
                  'managed node)', file=sys.stderr)
            return 2
        if args.transition != 'get':
            change = node.create_client(ChangeState, f'{name}/change_state')
            change.wait_for_service(timeout_sec=args.timeout)
            tid = {'configure': Transition.TRANSITION_CONFIGURE,
                   'activate': Transition.TRANSITION_ACTIVATE,
                   'deactivate': Transition.TRANSITION_DEACTIVATE,
                   'cleanup': Transition.TRANSITION_CLEANUP,
                   'shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}[args.transition]
            if args.transition == 'shutdown':
                state = _get(node, get, args.timeout)
                tid = {'inactive': Transition.TRANSITION_INACTIVE_SHUTDOWN,
                       'active': Transition.TRANSITION_ACTIVE_SHUTDOWN}.get(state, tid)
            fut = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=args.timeout)
            if not fut.done() or not fut.result().success:
                print(f'lifecycle: {name} {args.transition} failed (state '
                      f"{_get(node, get, args.timeout)}; see the node's log)", file=sys.stderr)
                return 1
        print(f'{name}: {_get(node, get, args.timeout)}')
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _get(node, client, timeout) -> str:
    import rclpy
    from lifecycle_msgs.srv import GetState
    fut = client.call_async(GetState.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
    return fut.result().current_state.label if fut.done() else 'unknown'


if __name__ == '__main__':
    sys.exit(main())
