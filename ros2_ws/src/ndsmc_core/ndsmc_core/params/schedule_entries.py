"""The text of the ``schedule`` parameter: its entries parsed and checked one by one.

Each entry ``'T: name=value[, ...]'`` is checked on its own (names, values, order). The
run-time side, a schedule checked against the start-up parameters and handed out step
by step, is :mod:`ndsmc_core.schedule`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import yaml

from .engine import ParameterError, ParamSpec

#: Nodes whose live parameters a schedule may change.
NODES = ('controller', 'neural_observer')


class _Loader(yaml.SafeLoader):
    """YAML as ROS reads a value: ``1e9`` is a float (PyYAML's YAML 1.1 wants ``1.0e9``)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
               |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
               |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
               |[-+]?\.(?:inf|Inf|INF)
               |\.(?:nan|NaN|NAN))$""", re.X),
    list('-+0123456789.'))


def read_value(text: str):
    """Return a value as written after ``name=`` (YAML, with ``1e9`` a float as in ROS)."""
    return yaml.load(text, Loader=_Loader)


@dataclass(frozen=True)
class Change:
    """One entry of a schedule.

    Attributes
    ----------
    t : float
        Time of the change [s].
    node : str
        ``controller`` or ``neural_observer``.
    values : tuple of (name, value)
        ROS names and canonical values (validated by their spec).
    text : str
        The entry as written (for logs, events and figure labels).
    index : int
        Position in the schedule.
    """

    t: float
    node: str
    values: Tuple[Tuple[str, Any], ...]
    text: str
    index: int

    def as_dict(self) -> Dict[str, Any]:
        """Return name -> value (lists for arrays, as ROS and JSON want them)."""
        return {n: (list(v) if isinstance(v, tuple) else v) for n, v in self.values}

    @property
    def label(self) -> str:
        """Short label for a figure marker: ``mode=smc``, ``h1=3``."""
        return ', '.join(f'{n}={format_value(v)}' for n, v in self.values)


def format_value(v) -> str:
    """Return a value as a label shows it: ``3``, ``[10, 2, 0.1]``, ``sat``."""
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(format_value(x) for x in v) + ']'
    if isinstance(v, float):
        return f'{v:g}'
    return str(v)


def _split_assignments(text: str) -> List[str]:
    """Split ``a=1, b=[1, 2]`` at the commas outside brackets."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in '[(':
            depth += 1
        elif ch in '])':
            depth -= 1
        if ch == ',' and depth == 0:
            parts.append(''.join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append(''.join(cur))
    return [p.strip() for p in parts]


def _live_specs(specs, common) -> Dict[str, Tuple[str, ParamSpec]]:
    out = {}
    for node in NODES:
        for spec in specs[node]:
            if spec not in common:
                out[spec.name] = (node, spec)
    return out


def parse(entries: Sequence[str], source: str, specs: Mapping[str, Sequence[ParamSpec]],
          common: Sequence[ParamSpec]) -> Tuple[Change, ...]:
    """Parse and validate the entries (each on its own) into changes.

    ``specs`` are the specs per node (:data:`ndsmc_core.params.SPECS`), ``common`` the
    common ones, which no schedule may change (:func:`ndsmc_core.params.parse_schedule`
    passes them).

    Raises
    ------
    ParameterError
        Naming the entry, what is wrong and the expected form.
    """
    if isinstance(entries, str):
        entries = [entries]
    live_specs = _live_specs(specs, common)
    out: List[Change] = []
    last_t = -math.inf
    form = "expected 'T: name=value[, name=value ...]', e.g. '5.0: mode=dsmc_ltro'"
    for i, entry in enumerate(entries):
        where = f"{source}: parameter 'schedule' entry {i} {entry!r} is refused"
        if not isinstance(entry, str):
            raise ParameterError(f'{where}: not a string ({form})')
        head, sep, rest = entry.partition(':')
        if not sep:
            raise ParameterError(f"{where}: no ':' after the time ({form})")
        try:
            t = float(head.strip())
        except ValueError:
            raise ParameterError(
                f'{where}: time {head.strip()!r} is not a number ({form})') from None
        if not (math.isfinite(t) and t >= 0.0):
            raise ParameterError(f'{where}: time {t!r} must be finite and >= 0')
        if t < last_t:
            raise ParameterError(
                f'{where}: time {t!r} is before the previous entry ({last_t!r}); entries '
                'must be in non-decreasing time')
        last_t = t
        values: List[Tuple[str, Any]] = []
        node: Optional[str] = None
        for part in _split_assignments(rest):
            name, eq, raw = part.partition('=')
            name = name.strip()
            if not eq or not name:
                raise ParameterError(f'{where}: {part!r} is not name=value ({form})')
            if name not in live_specs:
                ro = [s for n in specs.values() for s in n if s.name == name]
                why = f'read-only, {ro[0].reason}' if ro else 'unknown parameter'
                live = sorted(n for n, (_o, s) in live_specs.items() if s.live)
                raise ParameterError(
                    f"{where}: '{name}' cannot be scheduled: {why} (expected a live "
                    f"parameter: {', '.join(live)})")
            owner, spec = live_specs[name]
            if spec.read_only:
                raise ParameterError(
                    f"{where}: '{name}' cannot be scheduled: read-only, {spec.reason}")
            if node is not None and owner != node:
                raise ParameterError(
                    f'{where}: mixes parameters of {node} and {owner}; write one entry '
                    'per node')
            node = owner
            try:
                value = read_value(raw.strip())
            except yaml.YAMLError:
                raise ParameterError(f'{where}: value {raw.strip()!r} of '
                                     f"'{name}' is not valid YAML") from None
            values.append((name, spec.validate(value, where)))
        out.append(Change(t, node, tuple(values), entry.strip(), i))
    return tuple(out)
