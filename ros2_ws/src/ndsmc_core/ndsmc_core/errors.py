"""Exceptions shared by the ndsmc_core modules."""

from __future__ import annotations

import math
from typing import Any, Dict, Iterable, Mapping, Sequence

__all__ = ['NonFiniteError', 'check_finite', 'atomic_step', 'checked_state',
           'load_checked_state']


class NonFiniteError(ValueError):
    """A step produced a NaN or an infinity; the message names the quantity."""


def check_finite(where: str, names: Iterable[str], values: Iterable[float]) -> None:
    """Raise NonFiniteError naming the first non-finite value.

    Parameters
    ----------
    where : str
        The component and time, for the message (e.g. ``'observer at t=1.23'``).
    names, values : iterables of equal length
        Quantity names and their float values.
    """
    for name, value in zip(names, values):
        if not math.isfinite(value):
            raise NonFiniteError(f'{where}: {name} is {value!r}')


def atomic_step(step):
    """Decorate a ``step`` method so that a step that raises leaves the object as it was.

    A refused input (NaN, a stamp that does not increase) or a step that goes
    non-finite must lose nothing that was already good: the learned weights, the
    integrator states and the previous stamp stay those of the last good step, so the
    next valid input continues from there. The snapshot is a shallow copy of the
    instance dict, which is enough because the steps rebind their state attributes
    (floats, tuples, fresh lists) and never mutate them in place.
    """
    def wrapper(self, *args, **kwargs):
        saved = self.__dict__.copy()
        try:
            return step(self, *args, **kwargs)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise
    wrapper.__name__ = step.__name__
    wrapper.__qualname__ = step.__qualname__
    wrapper.__doc__ = step.__doc__
    wrapper.__wrapped__ = step
    return wrapper


def checked_state(where: str, obj: Any, attrs: Sequence[str], state: Mapping[str, Any],
                  skip: Sequence[str] = ('t',), nullable: Sequence[str] = ()
                  ) -> Dict[str, Any]:
    """Return the attributes of ``obj`` that ``state`` (a checkpoint) sets, checked.

    The observer's and the controllers' ``load_state``: each entry is named as in
    ``attrs`` without its leading underscore, takes the kind of the value it replaces
    (a float, or a list or tuple of the same length) and must be finite. Nothing is set
    here, so that a refused checkpoint changes nothing.

    Parameters
    ----------
    where : str
        The component, for the messages (e.g. ``'neural observer'``).
    obj : object
        Holds the current values.
    attrs : sequence of str
        The state attributes of ``obj``.
    state : mapping
        Entry name -> value.
    skip : sequence of str
        Entries that are not attributes (the stamp ``t``).
    nullable : sequence of str
        Entries that may be None.

    Raises
    ------
    ValueError
        An unknown entry, a None where a value is needed, a wrong length or a
        non-finite value (:class:`NonFiniteError`).
    """
    names = {n.lstrip('_'): n for n in attrs}
    new = {}
    for key, value in state.items():
        if key in skip:
            continue
        if key not in names:
            raise ValueError(f'{where}: unknown state entry {key!r} '
                             f'(expected {", ".join(sorted(names))})')
        old = getattr(obj, names[key])
        if value is None:
            if key not in nullable:
                raise ValueError(f'{where}: state {key!r} cannot be None')
            new[names[key]] = None
            continue
        if isinstance(old, (list, tuple)):
            vals = [float(v) for v in value]
            if len(vals) != len(old):
                raise ValueError(f'{where}: state {key!r} needs {len(old)} values, got '
                                 f'{len(vals)}')
            value = type(old)(vals)
        else:
            vals = [float(value)]
            value = vals[0]
        check_finite(f'{where} state', [key] * len(vals), vals)
        new[names[key]] = value
    return new


def load_checked_state(where: str, obj: Any, attrs: Sequence[str], state: Mapping[str, Any],
                       skip: Sequence[str] = ('t',), nullable: Sequence[str] = ()) -> None:
    """Set the checkpoint ``state`` on ``obj``: checked by :func:`checked_state` first.

    Its stamp ``t`` (kept where ``state`` has none) goes to ``obj._t``; a refused
    checkpoint sets nothing.
    """
    new = checked_state(where, obj, attrs, state, skip, nullable)
    t = state.get('t', obj._t)
    obj._t = None if t is None else float(t)
    for name, value in new.items():
        setattr(obj, name, value)
