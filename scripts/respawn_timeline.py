"""Print the respawn timeline of a ``run_loop.sh --respawn`` run whose controller was killed.

    python scripts/respawn_timeline.py BAGS/NAME

For each death and restart of the controller (``BAGS/NAME.logs/events.json``): the
restart delay, the restarted process's configure and activate (its log), when each of
its inputs began to flow (its ``first message on`` lines), its first command at the
plant (``/plant/timing``: the wall time each command arrived), and the outage, the time
the plant went without a new command. Lab note: docs/notes/respawn-discovery-2026-12.md.
"""

import json
import pathlib
import re
import sys

from ndsmc_bag import bagread

_STAMP = r'\[(\d+\.\d+)\] \[controller\]: '


def timeline(bag: pathlib.Path) -> list:
    """Return one dict of wall-time intervals [s] per restart of the controller."""
    logs = pathlib.Path(str(bag) + '.logs')
    events = json.loads((logs / 'events.json').read_text())['events']
    arrived = bagread.read_bag(bag, ['/plant/timing']).topics['/plant/timing'].rows[:, 2]
    parts = (logs / 'controller.log').read_text().split('=== run_loop: controller restarted')
    died = [e['wall_time'] for e in events if e['node'] == 'controller' and e['event'] == 'died']
    back = [e['wall_time'] for e in events
            if e['node'] == 'controller' and e['event'] == 'restarted']
    out = []
    for d, r, part in zip(died, back, parts[1:]):
        def at(pattern):
            m = re.search(_STAMP + pattern, part)
            return float(m.group(1)) if m else float('nan')
        flows = [at(f'first message on {re.escape(t)} ')
                 for t in ('/plant/state', '/observer/estimate')]
        last = arrived[(arrived > 0) & (arrived < d)].max()
        first = arrived[arrived > r].min()
        lifecycle = r'lifecycle at t=\S+: controller: '
        out.append({'delay': r - d, 'configure': at(lifecycle + 'configure') - r,
                    'activate': at(lifecycle + 'activate') - r,
                    'inputs_flow': [f - r for f in flows], 'first_command': first - r,
                    'served_after_inputs': first - max(flows), 'outage': first - last})
    return out


def main(argv=None) -> int:
    """Print the timeline of the bag named on the command line."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    for row in timeline(pathlib.Path(args[0])):
        print(f"restart {row['delay']:.2f} s after the death; then configure "
              f"+{row['configure']:.2f} s, activate +{row['activate']:.2f} s, inputs flowing "
              f"+{row['inputs_flow'][0]:.2f} s (/plant/state) and "
              f"+{row['inputs_flow'][1]:.2f} s (/observer/estimate), first command "
              f"+{row['first_command']:.2f} s ({row['served_after_inputs']:.3f} s after both "
              f"inputs flowed); outage {row['outage']:.2f} s")
    return 0


if __name__ == '__main__':
    sys.exit(main())
