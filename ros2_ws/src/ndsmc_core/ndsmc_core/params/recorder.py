"""The recorder's settings, as specs (the recorder has no math and no common parameters).

The recorder (ndsmc.recorder_node, docs/bags.md) is a node of the graph like the
others: its settings are specs, declared with descriptors from them, validated by
node_settings('recorder', ...) and listed in the docs/nodes.md table. It has no math
parameters and no common ('/**') ones.
"""

from __future__ import annotations

import pathlib
import re
from typing import Tuple

from .engine import ParamSpec

RECORDER = 'recorder'
_WHY_RECORDER = ('the recorder takes its settings at start-up, like ros2 bag record; '
                 'restart it to change them')


def _check_regex(value, _source):
    if value:
        try:
            re.compile(value)
        except re.error as exc:
            raise ValueError(f'not a regular expression ({exc})') from None


def _check_key_values(items, _source):
    for item in items:
        key, sep, _value = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f"entry {item!r} is not 'key=value'")


def _check_files(items, _source):
    for item in items:
        if not pathlib.Path(item).is_file():
            raise ValueError(f'entry {item!r} is not a readable file')


RECORDER_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('output', 'str', '',
              'Bag directory to create (e.g. bags/<run name>); empty: '
              'bags/rosbag2_<UTC date_time>.',
              'a path that does not exist yet, or empty', read_only=True,
              reason=_WHY_RECORDER),
    ParamSpec('topics', 'str_array', [],
              'Record exactly these topics (plus the regex matches); with an empty regex '
              'and no topics: every topic (ros2 bag record -a).',
              'a list of topic names', read_only=True, reason=_WHY_RECORDER),
    ParamSpec('regex', 'str', '',
              'Record the topics matching this regular expression (re.search).',
              'a Python regular expression, or empty', read_only=True,
              reason=_WHY_RECORDER, check=_check_regex),
    ParamSpec('exclude', 'str', '',
              'Leave out the topics matching this regular expression (re.search).',
              'a Python regular expression, or empty', read_only=True,
              reason=_WHY_RECORDER, check=_check_regex),
    ParamSpec('include_hidden', 'bool', False,
              'Also record hidden topics (a name part starting with _).',
              'true or false', read_only=True, reason=_WHY_RECORDER),
    ParamSpec('custom_data', 'str_array', [],
              "'key=value' strings stored in the bag's custom_data (e.g. mode=dsmc).",
              "a list of 'key=value' strings with a non-empty key", read_only=True,
              reason=_WHY_RECORDER, check=_check_key_values),
    ParamSpec('params_files', 'str_array', [],
              "The run's parameter files; each file's text goes into custom_data as "
              "'params:<path>'.", 'a list of readable files', read_only=True,
              reason=_WHY_RECORDER, check=_check_files),
    ParamSpec('rotate_s', 'float', 5.0,
              'Finish the open part and start the next one every rotate_s wall seconds '
              '[s]; 0: one part only.', 'finite and >= 0', nonnegative=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('discovery_s', 'float', 0.5,
              'Period of topic discovery [s, wall clock].', 'finite and > 0', positive=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('period_s', 'float', 0.01,
              "Nominal period of the periodic topics for the gap report [s] (the run's dt: "
              'run_loop.sh passes it; the recorder has no dt of its own).',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_RECORDER,
              periods=1),
    ParamSpec('depth', 'int', 1000,
              'Subscription history depth (keep last N).', 'an integer > 0', positive=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('start_paused', 'bool', False,
              'Start without writing until ~/resume is called.', 'true or false',
              read_only=True, reason=_WHY_RECORDER),
)


def qos_overrides_refusal(origin: str, name: str, node_name: str) -> str:
    """Return the refusal of a ``qos_overrides.*`` parameter (rclpy's QosOverridingOptions).

    The nodes do not take them: their QoS is set by their own specs. The same text for
    the node and the pre-flight check.
    """
    if node_name == RECORDER:
        instead = ("its subscriptions take the publishers' QoS (as rosbag2's recorder) with "
                   'the history depth of depth')
    else:
        instead = 'set qos_depth, qos_publisher_depth or qos_reliability instead'
    return (f"{origin}: parameter '{name}' is refused: qos_overrides (QosOverridingOptions) "
            f'are not supported by the ndsmc nodes; {instead} (docs/nodes.md)')
