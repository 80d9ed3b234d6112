"""The Duffing-Holmes plants of Section 7 (Eq. 78, 79), integrated with fixed-step RK4.

    x1' = x2 + g1(x, t)        g1 = x1 sin(x2)                          (mismatched)
    x2' = v  + g2(x, t)        g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos(t)     (matched)

``improved`` is Eq. 79 as above. ``original`` (Eq. 78) is read as the classical forced
Duffing-Holmes oscillator x1'' = x1 - x1^3 - 0.5 x1' + 1.3 cos t + v, that is Eq. 79
without the mismatched g1: docs/method.md gives only Eq. 79 explicitly, and Eq. 79 is
described as Eq. 78 "improved" by adding the mismatched term. The switches
``mismatched`` / ``matched`` remove g1 / g2 independently; ``mismatched_scale`` /
``matched_scale`` multiply them (1 in Eq. 79; robustness studies, docs/robustness.md).

The state feedback v = -a1 x1 - a2 x2 + u of Eq. 4 is not part of the plant: the plant
input is v, and the controllers output v.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from .errors import check_finite, NonFiniteError
from .kernels import duffing_holmes_g, normal_form, rk4, SCALAR
from .params import PlantParams

__all__ = ['DuffingHolmes', 'NonFiniteError']


class DuffingHolmes:
    """Duffing-Holmes plant with switchable uncertainties.

    Parameters
    ----------
    plant_params : PlantParams
        Model, initial state and switches.
    """

    def __init__(self, plant_params: PlantParams = PlantParams()):
        self.params = plant_params
        self._g1_on = plant_params.mismatched and plant_params.model == 'improved'
        self._g2_on = plant_params.matched
        # amplitudes of g1, g2 (1 in Eq. 79; 1.0 * g is exact, so the paper plant is
        # unchanged to the bit)
        self._amp1 = plant_params.mismatched_scale
        self._amp2 = plant_params.matched_scale
        self._g, self._f = self._functions()

    @property
    def x0(self) -> np.ndarray:
        """Return the initial state x(0)."""
        return np.array(self.params.x0, dtype=float)

    def _functions(self):
        """Return g(t, x1, x2) with the switches and scales, and f(t, x1, x2, v) (Eq. 1)."""
        amp1 = self._amp1 if self._g1_on else None
        amp2 = self._amp2 if self._g2_on else None

        def g(t: float, x1: float, x2: float) -> Tuple[float, float]:
            return duffing_holmes_g(t, x1, x2, SCALAR, amp1, amp2)
        return g, normal_form(duffing_holmes_g, SCALAR, amp1, amp2)

    def uncertainty(self, t: float, x: Sequence[float]) -> np.ndarray:
        """Return the true g = [g1, g2] at (t, x) (Eq. 79)."""
        return np.array(self._g(t, float(x[0]), float(x[1])))

    def uncertainty_derivs(self, t: float, x: Sequence[float], xdot: Sequence[float],
                           xddot: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        """Exact g' and g'' along a trajectory with the given x' and x''.

        Used to feed the controllers the true uncertainty (tests, the oracle observer).
        """
        x1, x2 = float(x[0]), float(x[1])
        d1, d2 = float(xdot[0]), float(xdot[1])
        dd1, dd2 = float(xddot[0]), float(xddot[1])
        s, c = math.sin(x2), math.cos(x2)
        if self._g1_on:
            g1d = self._amp1 * (d1 * s + x1 * c * d2)
            g1dd = self._amp1 * (dd1 * s + 2.0 * d1 * c * d2 - x1 * s * d2 * d2 + x1 * c * dd2)
        else:
            g1d = g1dd = 0.0
        if self._g2_on:
            g2d = self._amp2 * (d1 - 3.0 * x1 * x1 * d1 - 0.5 * d2 - 1.3 * math.sin(t))
            g2dd = self._amp2 * (dd1 - 6.0 * x1 * d1 * d1 - 3.0 * x1 * x1 * dd1
                                 - 0.5 * dd2 - 1.3 * math.cos(t))
        else:
            g2d = g2dd = 0.0
        return np.array([g1d, g2d]), np.array([g1dd, g2dd])

    def deriv(self, t: float, x: Sequence[float], v: float) -> np.ndarray:
        """Return x' = f(t, x, v) (Eq. 1 with Eq. 79)."""
        return np.array(self._f(t, float(x[0]), float(x[1]), float(v)))

    def updfcn(self, t, x, u, params=None) -> np.ndarray:
        """python-control ``nlsys`` form: u = [v]."""
        return self.deriv(t, x, float(np.asarray(u).reshape(-1)[0]))

    def step_floats(self, t: float, x1: float, x2: float, v: float,
                    dt: float) -> Tuple[float, float]:
        """One RK4 step on plain floats (the fast path used by the closed loop)."""
        try:
            n1, n2 = rk4(self._f, t, x1, x2, v, dt)
        except (ValueError, OverflowError):  # sin/cos of inf inside a diverging step
            n1 = n2 = math.nan
        if not (math.isfinite(n1) and math.isfinite(n2)):
            check_finite(f'plant at t={t!r}', ('x1', 'x2', 'v', 'x1(t+dt)', 'x2(t+dt)'),
                         (x1, x2, v, n1, n2))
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
