"""The simulated plant: any plant of :mod:`.plants` in normal form, integrated with RK4.

    x1' = x2 + g1(t, x)        (mismatched)
    x2' = v  + g2(t, x)        (matched)

``model`` (the plant parameters) names the plant: ``improved`` is the Duffing-Holmes
plant of Eq. 79 (g1 = x1 sin x2, g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos t), ``original``
(Eq. 78) is Eq. 79 without g1, and docs/plants.md lists the others and how to bring
your own. The switches ``mismatched`` / ``matched`` remove g1 / g2 independently;
``mismatched_scale`` / ``matched_scale`` multiply them (1 in Eq. 79; robustness
studies, docs/robustness.md).

The state feedback v = -a1 x1 - a2 x2 + u of Eq. 4 is not part of the plant: the plant
input is v, and the controllers output v.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from . import plants
from .errors import check_finite, NonFiniteError
from .kernels import plant_functions, rk4, SCALAR
from .params import PlantParams

__all__ = ['PlantModel', 'NonFiniteError', 'PlantFailed']


class PlantFailed(NonFiniteError):
    """The plant's own code raised: the run stops like on a non-finite state."""


class PlantModel:
    """The plant ``plant_params.model`` with its switches and scales, on floats.

    Parameters
    ----------
    plant_params : PlantParams
        Model, initial state and switches.
    """

    def __init__(self, plant_params: PlantParams = PlantParams()):
        self.params = plant_params
        self.plant = plants.resolve(plant_params.model)(SCALAR,
                                                        **dict(plant_params.model_params))
        self.name = plant_params.model
        # amplitudes of g1, g2, None where switched off (1.0 * g is exact, so the paper
        # plant is unchanged to the bit)
        self._amp1 = plant_params.mismatched_scale if plant_params.mismatched else None
        self._amp2 = plant_params.matched_scale if plant_params.matched else None
        self._g, self._f = plant_functions(self.plant.g, self._amp1, self._amp2)

    @property
    def x0(self) -> np.ndarray:
        """Return the initial state x(0)."""
        return np.array(self.params.x0, dtype=float)

    def uncertainty(self, t: float, x: Sequence[float]) -> np.ndarray:
        """Return the true g = [g1, g2] at (t, x), switched and scaled."""
        return np.array([float(v) for v in self._g(t, float(x[0]), float(x[1]))])

    def uncertainty_derivs(self, t: float, x: Sequence[float], xdot: Sequence[float],
                           xddot: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        """Exact g' and g'' along a trajectory with the given x' and x''.

        Used to feed the controllers the true uncertainty (tests, the oracle observer).

        Raises
        ------
        plants.PlantError
            If the plant defines no ``g_derivatives``.
        """
        if self.plant.g_derivatives is None:
            raise plants.PlantError(f'plant model {self.name!r} has no exact derivatives '
                                    '(g_derivatives), which the oracle observer needs')
        (g1d, g2d), (g1dd, g2dd) = self.plant.g_derivatives(
            float(t), float(x[0]), float(x[1]), float(xdot[0]), float(xdot[1]),
            float(xddot[0]), float(xddot[1]))
        a1, a2 = self._amp1, self._amp2
        if a1 is None:
            g1d = g1dd = 0.0
        else:
            g1d, g1dd = a1 * g1d, a1 * g1dd
        if a2 is None:
            g2d = g2dd = 0.0
        else:
            g2d, g2dd = a2 * g2d, a2 * g2dd
        return np.array([g1d, g2d]), np.array([g1dd, g2dd])

    def deriv(self, t: float, x: Sequence[float], v: float) -> np.ndarray:
        """Return x' = f(t, x, v) (Eq. 1)."""
        return np.array([float(d) for d in self._f(t, float(x[0]), float(x[1]), float(v))])

    def updfcn(self, t, x, u, params=None) -> np.ndarray:
        """python-control ``nlsys`` form: u = [v]."""
        return self.deriv(t, x, float(np.asarray(u).reshape(-1)[0]))

    def step_floats(self, t: float, x1: float, x2: float, v: float,
                    dt: float) -> Tuple[float, float]:
        """One RK4 step on plain floats (the fast path used by the closed loop).

        Raises
        ------
        NonFiniteError
            If the new state is not finite (the message names the plant and the state).
        PlantFailed
            If the plant's g raised (a plug-in's error, named with the plant and state).
        """
        try:
            n1, n2 = rk4(self._f, t, x1, x2, v, dt)
        except (ValueError, OverflowError, ZeroDivisionError):
            n1 = n2 = math.nan      # sin/cos of inf inside a diverging step
        except Exception as exc:    # noqa: B902 - a plug-in's own failure
            raise PlantFailed(f'plant {self.name!r} at t={t!r}, x1={x1!r}, x2={x2!r}, '
                              f'v={v!r}: g raised {type(exc).__name__}: {exc}') from exc
        if not (math.isfinite(n1) and math.isfinite(n2)):
            check_finite(f'plant {self.name!r} at t={t!r}',
                         ('x1', 'x2', 'v', 'x1(t+dt)', 'x2(t+dt)'), (x1, x2, v, n1, n2))
        return n1, n2

    def step(self, t: float, x: Sequence[float], v: float, dt: float) -> np.ndarray:
        """Advance x from t to t + dt by classical RK4 with v held over the step.

        Raises
        ------
        NonFiniteError
            If the new state is not finite.
        """
        return np.array(self.step_floats(float(t), float(x[0]), float(x[1]), float(v),
                                         float(dt)))
