"""The topic contract: names and field layouts of every ndsmc topic.

This module is the single source of truth for what each std_msgs/Float64MultiArray
carries. Every publisher, subscriber, recorder, replay and analysis reads the layouts
from here (never by guessing indices). It has no ROS import: the ROS layer
(`ndsmc.messages`) turns a layout into `layout.dim[0]`, whose `label` is the
comma-separated field list and whose `size` and `stride` are the field count.

Conventions
-----------
- Element 0 of every message is ``t``, the step time in seconds of the plant state the
  message belongs to (Float64MultiArray has no header). For the plant simulator t is
  k * dt; a hardware driver stamps its own sampling time.
- ``/controller/command`` stamped t is the plant input v for the state stamped t.
- ``/controller/internals`` has extra LTRO fields in ``dsmc_ltro`` mode only; its label
  always says which fields are present.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, List, Mapping, Sequence, Tuple

import numpy as np

__all__ = [
    'Layout', 'STATE', 'UNCERTAINTY', 'ESTIMATE', 'WEIGHTS', 'COMMAND', 'INTERNALS',
    'INTERNALS_LTRO', 'PLANT_TIMING', 'PLANT_TIMING_ONSET', 'LAYOUTS', 'internals_layout',
    'layouts_of', 'layout_for_label', 'LayoutError',
]


class LayoutError(ValueError):
    """A message does not fit the layout it claims or is expected to have."""


@dataclass(frozen=True)
class Layout:
    """Field layout of one topic.

    Parameters
    ----------
    topic : str
        Absolute topic name.
    fields : tuple of str
        Field names in message order; ``fields[0]`` is always ``'t'``.
    description : str
        What the topic carries and who publishes it.
    """

    topic: str
    fields: Tuple[str, ...]
    description: str = ''

    def __post_init__(self):
        if not self.fields or self.fields[0] != 't':
            raise ValueError(f'layout of {self.topic}: first field must be "t"')
        if len(set(self.fields)) != len(self.fields):
            raise ValueError(f'layout of {self.topic}: duplicate field names')

    @property
    def size(self) -> int:
        return len(self.fields)

    @property
    def label(self) -> str:
        """Return the string put in ``layout.dim[0].label``."""
        return ','.join(self.fields)

    def index(self, name: str) -> int:
        try:
            return self.fields.index(name)
        except ValueError:
            raise KeyError(f'{self.topic} has no field {name!r}; fields: {self.label}') from None

    def pack(self, values: Mapping[str, float]) -> list:
        """Return the message data list for a mapping of field name to value."""
        missing = [f for f in self.fields if f not in values]
        if missing:
            raise LayoutError(f'{self.topic}: missing fields {missing}')
        return [float(values[f]) for f in self.fields]

    def unpack(self, data: Sequence[float]) -> Dict[str, float]:
        """Return a dict of field name to value, checking size and finiteness."""
        self.check(data)
        return {f: float(v) for f, v in zip(self.fields, data)}

    def check(self, data: Sequence[float]) -> None:
        """Raise LayoutError unless data has this layout's size and is all finite."""
        if len(data) != self.size:
            raise LayoutError(
                f'{self.topic}: expected {self.size} values ({self.label}), got {len(data)}')
        try:       # a plain loop: a message has a handful of values (numpy costs 10x)
            finite = all(map(math.isfinite, data))
        except TypeError:
            finite = bool(np.all(np.isfinite(np.asarray(data, dtype=float))))
        if not finite:
            arr = np.asarray(data, dtype=float)
            bad = [self.fields[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise LayoutError(f'{self.topic}: non-finite value in {bad}')

    def columns(self, rows: np.ndarray) -> Dict[str, np.ndarray]:
        """Split an (n, size) array of messages into named columns."""
        rows = np.asarray(rows, dtype=float).reshape(-1, self.size)
        return {f: rows[:, i] for i, f in enumerate(self.fields)}


STATE = Layout(
    '/plant/state', ('t', 'x1', 'x2'),
    'Measured plant state, from plant_sim or a hardware driver.')

UNCERTAINTY = Layout(
    '/plant/uncertainty', ('t', 'g1', 'g2'),
    'True uncertainties g1 (mismatched) and g2 (matched); simulator only.')

ESTIMATE = Layout(
    '/observer/estimate',
    ('t', 'x1hat', 'x2hat', 'g1hat', 'g2hat',
     'g1hat_dot', 'g2hat_dot', 'g1hat_ddot', 'g2hat_ddot'),
    'Neural observer: state estimate, ghat = W sigma and its first two time derivatives.')

WEIGHTS = Layout(
    '/observer/weights', ('t', 'W11', 'W12', 'W13', 'W21', 'W22', 'W23'),
    'Neural observer weights W (2x3), row-major.')

COMMAND = Layout(
    '/controller/command', ('t', 'v'),
    'Plant input v for the state stamped t.')

_INTERNALS_FIELDS = ('t', 'u', 'udot', 'xd2', 'xd2_dot', 'xd2_ddot', 's1', 's2')

INTERNALS = Layout(
    '/controller/internals', _INTERNALS_FIELDS,
    'Controller internals the paper plots (smc and dsmc modes).')

INTERNALS_LTRO = Layout(
    '/controller/internals',
    _INTERNALS_FIELDS + ('X1hat0', 'X1hat1', 'X1hat2', 'X2hat0', 'X2hat1'),
    "Controller internals plus the LTRO estimates X1hat = [x1, x1', x1''] and "
    "X2hat = [x2, x2'] (dsmc_ltro mode).")

PLANT_TIMING = Layout(
    '/plant/timing', ('t', 'state_pub_wall', 'command_arrival_wall', 'command_stamp'),
    'Simulator wall-clock bookkeeping, one message per completed step: when the state '
    'stamped t was published and when its command arrived (seconds since the epoch; '
    'command_arrival_wall is -1 and command_stamp the stamp of the command held instead '
    'when the command had not arrived by the next step, -1 when none was held and v = 0 '
    'applied). The neural observer integrates with the command it names.')

PLANT_TIMING_ONSET = Layout(
    '/plant/timing', PLANT_TIMING.fields + ('applied_from',),
    "As the simulator's /plant/timing, from a driver that applies each command on its "
    'arrival: applied_from is when, in s after the sample t, the command named by '
    'command_stamp began to hold (0: over the whole interval; before it, the command '
    'of the previous interval held). The neural observer integrates the interval with '
    'that piecewise input.')

#: Every fixed layout by topic. /controller/internals has two layouts; see
#: internals_layout() and layout_for_label().
LAYOUTS: Dict[str, Layout] = {
    lay.topic: lay for lay in (STATE, UNCERTAINTY, ESTIMATE, WEIGHTS, COMMAND, INTERNALS,
                               PLANT_TIMING)
}


def internals_layout(mode: str) -> Layout:
    """Layout of /controller/internals for a controller mode."""
    return INTERNALS_LTRO if mode == 'dsmc_ltro' else INTERNALS


def layouts_of(topic: str) -> List[Layout]:
    """Return every known layout of ``topic`` (more than one where it follows the run)."""
    return [lay for lay in (*LAYOUTS.values(), INTERNALS_LTRO, PLANT_TIMING_ONSET)
            if lay.topic == topic]


def layout_for_label(topic: str, label: str) -> Layout:
    """Return the known layout of ``topic`` whose label equals ``label``.

    Raises
    ------
    LayoutError
        If the topic is unknown or the label matches none of its layouts.
    """
    candidates = layouts_of(topic)
    if not candidates:
        raise LayoutError(f'{topic} is not an ndsmc topic')
    for lay in candidates:
        if lay.label == label:
            return lay
    raise LayoutError(
        f'{topic}: label {label!r} matches no known layout '
        f'({" | ".join(c.label for c in candidates)})')
