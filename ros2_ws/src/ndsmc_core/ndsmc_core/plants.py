"""Plants: the class of systems the method is for, the built-in ones, and plug-ins.

The method (docs/method.md) is for second-order systems in normal form with matched and
mismatched uncertainty::

    x1' = x2 + g1(t, x)        (mismatched: not in the input channel)
    x2' = v  + g2(t, x)        (matched)

A plant is a class whose :meth:`Plant.g` returns (g1, g2) at (t, x1, x2). It is written
with numpy functions (``np.sin``, ``np.tanh``, ...) or the plant's ``self.ops``, so that
the same code serves floats (the scalar loop and the nodes) and arrays of one shape (the
batch engine: one element per run). The parameters ``mismatched`` / ``matched`` switch
g1 / g2 off and ``mismatched_scale`` / ``matched_scale`` multiply them, for every plant.

``model`` in the plant parameters names the plant: a built-in short name
(:data:`BUILTIN`), a name registered under the entry-point group ``ndsmc.plants`` by an
installed package, or ``package.module:ClassName`` for a class on the Python path.
docs/plants.md has the contract and a worked example.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import math
from typing import Dict, Optional, Tuple, Type

import numpy as np

from .kernels import ARRAY

__all__ = ['Plant', 'DuffingHolmes', 'DuffingHolmesOriginal', 'InvertedPendulum',
           'VanDerPol', 'BUILTIN', 'ENTRY_POINT_GROUP', 'resolve', 'PlantError']

#: The entry-point group under which a package registers its plants by short name.
ENTRY_POINT_GROUP = 'ndsmc.plants'


class PlantError(ValueError):
    """A ``model`` that does not name a plant, or a class that breaks the contract."""


class Plant:
    """Base class of a plant: x1' = x2 + g1(t, x), x2' = v + g2(t, x).

    Subclass it and define :meth:`g`. Optional class attributes: ``description`` (one
    line, shown by the tools), ``x0`` (a suggested initial state, for the docs),
    ``params`` (the plant's own parameters). The optional :meth:`g_derivatives` gives the
    exact g' and g'' the oracle observer needs.

    Parameters
    ----------
    ops : namespace, optional
        ``ndsmc_core.kernels.SCALAR`` (floats) or ``ARRAY`` (numpy, the default). A
        plant may use ``self.ops.sin`` etc. for the fast float path of the nodes; a
        plant written with numpy functions works on both and can ignore it.
    **values
        The plant's own parameters by name, validated by the caller
        (``ndsmc_core.params.PlantParams.model_params``); each becomes an attribute, the
        ones not given take their spec's default. In the batch engine a value may be an
        array (N,) of one value per run.
    """

    #: One line on what the plant is.
    description = ''
    #: A suggested initial state [x1, x2], or None.
    x0: Optional[Tuple[float, float]] = None
    #: The plant's own parameters: ``ndsmc_core.params.ParamSpec`` of type float, int or
    #: bool, read-only, set on plant_sim as ``plant.NAME`` (in YAML ``plant: {NAME: v}``)
    #: and read in :meth:`g` as ``self.NAME``.
    params: Tuple = ()

    def __init__(self, ops=None, **values):
        self.ops = ARRAY if ops is None else ops
        names = [spec.name for spec in self.params]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise PlantError(f'{type(self).__name__}: unknown parameter(s) '
                             f'{", ".join(unknown)} (its parameters: '
                             f'{", ".join(names) if names else "none"})')
        for spec in self.params:
            setattr(self, spec.name, values.get(spec.name, spec.default))

    @property
    def name(self) -> str:
        """Return the plant's name as ``model`` gives it (the class path if not built-in)."""
        for key, cls in BUILTIN.items():
            if type(self) is cls:
                return key
        return f'{type(self).__module__}:{type(self).__qualname__}'

    def g(self, t, x1, x2):
        """Return the uncertainties (g1, g2) at time t and state (x1, x2)."""
        raise NotImplementedError(f'{type(self).__name__} must define g(self, t, x1, x2)')

    #: Set by a plant that defines g_derivatives (the oracle observer asks for it).
    g_derivatives = None


class DuffingHolmes(Plant):
    """The improved Duffing-Holmes plant of Section 7 (Eq. 79).

    g1 = x1 sin(x2) (mismatched), g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos(t) (matched).
    """

    description = 'Duffing-Holmes with mismatched g1 = x1 sin x2 (Eq. 79)'
    x0 = (-1.0, 3.0)

    def g(self, t, x1, x2):
        """Return g1, g2 of Eq. 79."""
        ops = self.ops
        return x1 * ops.sin(x2), x1 - x1 * x1 * x1 - 0.5 * x2 + 1.3 * ops.cos(t)

    def g_derivatives(self, t, x1, x2, d1, d2, dd1, dd2):
        """Return ((g1', g2'), (g1'', g2'')) along x' = (d1, d2), x'' = (dd1, dd2)."""
        s, c = math.sin(x2), math.cos(x2)
        g1d = d1 * s + x1 * c * d2
        g1dd = dd1 * s + 2.0 * d1 * c * d2 - x1 * s * d2 * d2 + x1 * c * dd2
        g2d = d1 - 3.0 * x1 * x1 * d1 - 0.5 * d2 - 1.3 * math.sin(t)
        g2dd = dd1 - 6.0 * x1 * d1 * d1 - 3.0 * x1 * x1 * dd1 - 0.5 * dd2 - 1.3 * math.cos(t)
        return (g1d, g2d), (g1dd, g2dd)


class DuffingHolmesOriginal(DuffingHolmes):
    """The original Duffing-Holmes plant (Eq. 78): Eq. 79 without the mismatched g1.

    Read as the classical forced oscillator x1'' = x1 - x1^3 - 0.5 x1' + 1.3 cos t + v
    (docs/method.md gives only Eq. 79 explicitly).
    """

    description = 'Duffing-Holmes without g1 (Eq. 78)'

    def g(self, t, x1, x2):
        """Return g1 = 0, g2 of Eq. 78 (that of Eq. 79)."""
        return 0.0, DuffingHolmes.g(self, t, x1, x2)[1]

    def g_derivatives(self, t, x1, x2, d1, d2, dd1, dd2):
        """Return the derivatives of Eq. 78's g (g1 = 0)."""
        (_, g2d), (_, g2dd) = DuffingHolmes.g_derivatives(self, t, x1, x2, d1, d2, dd1, dd2)
        return (0.0, g2d), (0.0, g2dd)


class InvertedPendulum(Plant):
    """An inverted pendulum with viscous and Coulomb friction on a vibrating base.

    x1 the angle from upright [rad], x2 its rate; v the normalised torque (u / (m l^2))::

        g2 = (grav / l) sin(x1) - b x2 - c tanh(x2 / 0.05)      (matched: gravity and the
                                                                  friction of the joint)
        g1 = 0.3 sin(x1) cos(2 t)                               (mismatched: the base's
                                                                  vibration seen by the
                                                                  angle sensor's kinematics)

    grav / l = 9.81 (a 1 m pendulum), b = 0.5, c = 0.8 (Coulomb friction smoothed over
    0.05 rad/s, so that g is differentiable as the observer assumes).
    """

    description = 'inverted pendulum with viscous and Coulomb friction, vibrating base'
    x0 = (0.8, 0.0)

    def g(self, t, x1, x2):
        """Return g1, g2 of the pendulum."""
        ops = self.ops
        return (0.3 * ops.sin(x1) * ops.cos(2.0 * t),
                9.81 * ops.sin(x1) - 0.5 * x2 - 0.8 * ops.tanh(x2 / 0.05))


class VanDerPol(Plant):
    """A forced Van der Pol oscillator with a mismatched state coupling.

    ::

        g2 = mu (1 - x1^2) x2 - x1 + 0.5 sin(t)       (matched, mu = 1)
        g1 = 0.2 x1 cos(x2)                           (mismatched)
    """

    description = 'forced Van der Pol oscillator (mu = 1) with g1 = 0.2 x1 cos x2'
    x0 = (1.5, -1.0)

    def g(self, t, x1, x2):
        """Return g1, g2 of the oscillator."""
        ops = self.ops
        return 0.2 * x1 * ops.cos(x2), (1.0 - x1 * x1) * x2 - x1 + 0.5 * ops.sin(t)


#: The built-in plants by short name.
BUILTIN: Dict[str, Type[Plant]] = {
    'improved': DuffingHolmes,
    'original': DuffingHolmesOriginal,
    'pendulum': InvertedPendulum,
    'van_der_pol': VanDerPol,
}

_EXPECTED = ('a built-in plant (' + ', '.join(BUILTIN) + '), a name registered under the '
             f'entry-point group {ENTRY_POINT_GROUP!r}, or package.module:ClassName of a '
             'Plant subclass on the Python path')


def _registered() -> Dict[str, object]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def resolve(model: str) -> Type[Plant]:
    """Return the plant class that ``model`` names.

    Raises
    ------
    PlantError
        If it names nothing, cannot be imported, or is not a :class:`Plant` with ``g``;
        the message names the model and what was expected.
    """
    if not isinstance(model, str) or not model:
        raise PlantError(f'plant model {model!r}: expected {_EXPECTED}')
    if model in BUILTIN:
        return BUILTIN[model]
    if ':' in model:
        mod_name, _, attr = model.partition(':')
        try:
            obj = importlib.import_module(mod_name)
            for part in attr.split('.'):
                obj = getattr(obj, part)
        except Exception as exc:    # noqa: B902 - whatever the import raised, say it
            raise PlantError(f'plant model {model!r} cannot be loaded '
                             f'({type(exc).__name__}: {exc}); expected {_EXPECTED}') from None
    else:
        eps = _registered()
        if model not in eps:
            raise PlantError(f'unknown plant model {model!r}: expected {_EXPECTED}'
                             + (f' (registered: {", ".join(sorted(eps))})' if eps else ''))
        try:
            obj = eps[model].load()
        except Exception as exc:    # noqa: B902
            raise PlantError(f'plant model {model!r} (entry point {eps[model].value}) cannot '
                             f'be loaded ({type(exc).__name__}: {exc})') from None
    if not (isinstance(obj, type) and issubclass(obj, Plant)):
        raise PlantError(f'plant model {model!r} is {obj!r}, not a subclass of '
                         'ndsmc_core.plants.Plant')
    if obj.g is Plant.g:
        raise PlantError(f'plant model {model!r}: {obj.__name__} does not define '
                         'g(self, t, x1, x2)')
    return obj


def check_model(value: str, source: str = '') -> None:
    """Parameter rule of ``model``: it names a plant, and its g gives two finite numbers.

    Raises
    ------
    ValueError
        Saying what is wrong (the parameter engine quotes file, parameter and value).
    """
    cls = resolve(value)
    try:
        g = cls().g(0.0, np.float64(0.1), np.float64(-0.2))
        g1, g2 = (float(v) for v in g)
    except Exception as exc:   # noqa: B902 - a plug-in's own failure, reported as such
        raise PlantError(f'plant model {value!r}: g(0, 0.1, -0.2) failed '
                         f'({type(exc).__name__}: {exc}); it must return two numbers '
                         '(g1, g2)') from None
    if not (math.isfinite(g1) and math.isfinite(g2)):
        raise PlantError(f'plant model {value!r}: g(0, 0.1, -0.2) = ({g1!r}, {g2!r}) is not '
                         'finite')
