"""Neural observer (Eq. 8-17) and an oracle that reports the true uncertainty.

Continuous model (docs/method.md)::

    sigma(xbar) = tanh(xbar),  xbar = [x1, x2, t]                          (Eq. 10)
    xhat' = A xhat + B u + W sigma(xbar),  W in R^{2x3}, xhat(0) = xhat0, W(0) = 0
    xtil = x - xhat,  ghat = W sigma                                       (Eq. 13)
    lyapunov law:  W' = +eta P xtil sigma^T - rho |xtil| W,  A^T P + P A = -Q (Eq. 7)
    paper law:     W' = -eta A^-T xtil sigma^T - rho |xtil| W              (Eq. 17)

Discretisation (what :meth:`NeuralObserver.step` does at a stamp t_k), semi-implicit
(symplectic) Euler over the actual interval h = t_k - t_{k-1}:

1. *Predict* xhat from t_{k-1} to t_k by forward Euler with the input held as the
   plant held it, u_{k-1} = v_{k-1} + a1 x1_{k-1} + a2 x2_{k-1}, and ghat_{k-1}; where
   the plant's input changed within the interval (a command applied on its arrival)
   and the mean of what it held is known, v_{k-1} is that mean (``v_mean``).
2. *Correct* with the measured x_k: xtil_k, sigma_k = sigma(x_k, t_k), the law
   W'_k = law(xtil_k, sigma_k, W_{k-1}), then W_k = W_{k-1} + h W'_k and
   ghat_k = W_k sigma_k.

Updating W with the error at the new stamp (rather than the previous one, plain
forward Euler) takes one step of delay out of the adaptation loop. Measured on the
paper loop (see config/neural_observer.yaml): both schemes meet the thresholds at the
chosen eta, rho, the semi-implicit one over a wider range of eta and rho.

Derivatives of ghat for the controllers (docs/method.md, "Estimated uncertainty"):

- x' is not measured. It is taken from the model with the measured state,
  x' ~ A x + B u + ghat = [x2 + ghat1, v + ghat2] with v the command still held at t_k
  (v_{k-1}; 0 at the first step). Then xbar' = [x1', x2', 1] and
  sigma' = (1 - sigma^2) xbar'.
- ghat' = W' sigma + W sigma', with W' the law at t_k.
- W'' is the one-step difference (W'_k - W'_{k-1}) / h (0 at the first step). The
  law's analytic derivative needs xtil' = x' - xhat', whose unknown part g - ghat
  does not cancel; with the model-based x' it is dropped and the analytic W'' was
  measured to be as large as its own error (tail RMS of ghat1'' 5.3 against a
  difference-consistency error of 5.5, eta = 1, rho = 3): DSMC then fails to hold
  s1 in the band for eta >= 2. The difference is consistent with the W that
  the next step actually uses. With ``derivative: levant`` W'' is instead the z1 of
  Levant's first-order robust exact differentiator of W' (z0 -> W', z1 -> W''),
  discretised by implicit Euler over the measured h (``kernels.levant_step``): on a
  line it is the difference, and a jittered step or noise moves its W'' by at most
  h lam0 L per step instead of by noise / h.
- sigma'' = -2 sigma sigma' xbar' + (1 - sigma^2) xbar'' with
  x1'' = x2' + ghat1' and x2'' = v' + ghat2', where v' is the one-step difference of
  the two last applied commands (the observer does not know the control law). In SMC
  v chatters and so does this term, but SMC uses only ghat'; the DSMC laws that use
  ghat'' have a smooth v.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

from . import kernels, linalg, topics
from .errors import atomic_step, check_finite, load_checked_state, NonFiniteError
from .params import CommonParams, ObserverParams

__all__ = ['Estimate', 'NeuralObserver', 'OracleObserver', 'NonFiniteError', 'sigma',
           'lyapunov_P']


def sigma(xbar: Sequence[float]) -> np.ndarray:
    """Eq. 10: sigma_i = 2 / (1 + exp(-2 xbar_i)) - 1, evaluated as tanh(xbar_i).

    ``xbar`` = [x1, x2, t] (:func:`ndsmc_core.kernels.sigma`, what the observer steps with).
    """
    x1, x2, t = (float(v) for v in xbar)
    return np.array(kernels.sigma(x1, x2, t, kernels.SCALAR))


def lyapunov_P(common: CommonParams, Q_diag: Sequence[float],
               injection: float = 0.0) -> np.ndarray:
    """P of Eq. 7: A_L^T P + P A_L = -Q with A_L = A - l I (l = ``injection``, 0: A).

    Solved in plain float arithmetic (:func:`ndsmc_core.linalg.lyap`), so P has the
    same bits on every machine whatever BLAS it has.
    """
    A = [[float(v) for v in row] for row in common.A]
    AL = [[A[r][c] - (injection if r == c else 0.0) for c in range(2)] for r in range(2)]
    Q = [[float(Q_diag[r]) if r == c else 0.0 for c in range(2)] for r in range(2)]
    return np.array(linalg.lyap(linalg.transpose(AL), Q))


def law_gain(observer_params: ObserverParams, common: CommonParams) -> np.ndarray:
    """K (2x2) of the weight law's gradient term m sigma^T with m = K xtil (Eq. 7, 17).

    ``lyapunov``: K = eta P with P from A_L^T P + P A_L = -Q, A_L = A - l I the error
    dynamics under the output injection l (``injection``; l = 0 is the paper's A).
    ``paper``: K = -eta A^-T (Eq. 17). Both in plain float arithmetic (``linalg``).
    """
    eta = observer_params.eta
    if observer_params.law == 'lyapunov':
        inj = float(getattr(observer_params, 'injection', 0.0))
        return eta * lyapunov_P(common, observer_params.Q, inj if inj > 0.0 else 0.0)
    return -eta * np.array(linalg.transpose(linalg.inv(common.A)))


@dataclass
class Estimate:
    """What the observer gives the controller at one stamp.

    Attributes
    ----------
    xhat, ghat, ghat_dot, ghat_ddot : ndarray (2,)
        State estimate, ghat = W sigma and its first two time derivatives.
    W : ndarray (2, 3)
        Weights (zeros when the estimate came from a message without weights).
    """

    xhat: np.ndarray
    ghat: np.ndarray
    ghat_dot: np.ndarray
    ghat_ddot: np.ndarray
    W: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))

    def to_message(self, t: float) -> list:
        """Return the data list of /observer/estimate (topics.ESTIMATE order)."""
        return [float(t), float(self.xhat[0]), float(self.xhat[1]), float(self.ghat[0]),
                float(self.ghat[1]), float(self.ghat_dot[0]), float(self.ghat_dot[1]),
                float(self.ghat_ddot[0]), float(self.ghat_ddot[1])]

    @classmethod
    def from_message(cls, data: Sequence[float]) -> 'Estimate':
        """Inverse of :meth:`to_message` (checks size and finiteness; W is zeros)."""
        d = topics.ESTIMATE.unpack(data)
        return cls(np.array([d['x1hat'], d['x2hat']]), np.array([d['g1hat'], d['g2hat']]),
                   np.array([d['g1hat_dot'], d['g2hat_dot']]),
                   np.array([d['g1hat_ddot'], d['g2hat_ddot']]))

    def weights_message(self, t: float) -> list:
        """Return the data list of /observer/weights (topics.WEIGHTS order, W row-major)."""
        return [float(t)] + [float(w) for w in np.asarray(self.W).reshape(-1)]


class NeuralObserver:
    """The neural observer of Eq. 13 with the update law of Eq. 17 (see module doc).

    Parameters
    ----------
    observer_params : ObserverParams
    common_params : CommonParams
        dt is not used (the actual interval between stamps is); a1, a2 give A and u.
    """

    #: The observer's state (attribute names); :meth:`state` drops the underscore.
    #: ``lz0``, ``lz1``: the levant differentiator's estimates of W' and W'' (zeros with
    #: ``derivative: difference``).
    _state_attrs = ('_xh', '_W', '_Wd', '_sig', '_xprev', '_vprev', '_hprev', '_lz0', '_lz1')

    def __init__(self, observer_params: ObserverParams = ObserverParams(),
                 common_params: CommonParams = CommonParams()):
        self.common = common_params
        self.A = np.array(common_params.A)
        self._a1, self._a2 = common_params.a1, common_params.a2
        self._set_params(observer_params)
        self.initial_params = observer_params
        self._pending = None
        #: Applied live changes, one dict per change (``ndsmc_core.events``).
        self.events: list = []
        self.reset()

    def _set_params(self, p: ObserverParams) -> None:
        # Everything is computed before anything is assigned (a solve may fail).
        P = lyapunov_P(self.common, p.Q)
        K = law_gain(p, self.common)
        # m = K xtil is the column factor of the law's gradient term m sigma^T.
        self.P = P
        self._K = tuple(float(v) for v in K.reshape(-1))
        self._inj = p.injection
        self._wmax = p.w_max
        self._gdmax = p.ghat_dot_max
        self._gddmax = p.ghat_ddot_max
        self._measured_start = p.start == 'measured'
        self._levant = p.derivative == 'levant'
        self._levL = p.levant_L
        self._rho = p.rho
        self.params = p

    def retune(self, observer_params: ObserverParams) -> None:
        """Take a new law, eta, rho or Q (P recomputed) from the next step on.

        xhat and W are kept: the estimate continues, the adaptation changes. Call it
        between steps; on a failure nothing has changed. ``xhat0`` only matters at
        :meth:`reset`.
        """
        self._set_params(observer_params)

    @property
    def pending(self) -> Optional[ObserverParams]:
        """Parameters queued for a coming step, or None."""
        return None if self._pending is None else self._pending[0]

    def validate_change(self, changes, source: str = '<live change>') -> ObserverParams:
        """Return what :meth:`change` would queue for ``changes``; queue nothing.

        The change is validated on top of what is queued already, and P of the new Q is
        solved, so that a failure is a refusal here.

        Raises
        ------
        ParameterError
            Refused: unknown, read-only or breaking its rule.
        """
        from .params import apply_changes
        base = self.pending if self._pending is not None else self.params
        new = apply_changes(base, changes, source, self.common)
        lyapunov_P(self.common, new.Q)
        return new

    def change(self, changes, source: str = '<live change>',
               at: Optional[float] = None) -> ObserverParams:
        """Validate a live change of parameters (ROS name -> value) and queue it.

        It is applied at the start of the first :meth:`step` whose stamp reaches ``at``
        (the next step without ``at``), never inside a step (:meth:`validate_change`
        for the checks). Changes queued before that step accumulate, in order, and are
        applied together as one event.

        Raises
        ------
        ParameterError
            Refused (nothing queued): unknown, read-only or breaking its rule.
        """
        new = self.validate_change(changes, source)
        merged = dict(self._pending[1]) if self._pending is not None else {}
        merged.update(changes)
        self._pending = (new, merged, source, at)
        return new

    def restore_initial(self) -> None:
        """Back to the start-up parameters, nothing queued, no events (a new run)."""
        if self.params != self.initial_params:
            self._set_params(self.initial_params)
        self._pending = None
        self.events = []

    def _apply_pending(self, t: float) -> None:
        new, changes, source, at = self._pending
        if at is not None and t < at - 1e-9:
            return
        self._set_params(new)
        self._pending = None
        # rebound, not appended: a failing step (atomic_step) must not keep the event
        self.events = self.events + [{'kind': 'retune', 'node': 'neural_observer', 't': t,
                                      'changes': dict(changes), 'source': source}]

    def state(self) -> dict:
        """Previous stamp, xhat, W, W' and the held values (lists and floats)."""
        out = {'t': self._t}
        for name in self._state_attrs:
            v = getattr(self, name)
            out[name.lstrip('_')] = list(v) if isinstance(v, (list, tuple)) else v
        return out

    def load_state(self, state) -> None:
        """Set the state from :meth:`state` (missing entries keep their value).

        Raises
        ------
        ValueError
            On an unknown entry, a wrong length or a non-finite value.
        """
        load_checked_state('neural observer', self, self._state_attrs, state,
                           nullable=('vprev', 'hprev'))

    def reset(self) -> None:
        """Back to xhat = xhat0, W = 0, no previous stamp."""
        self._t: Optional[float] = None
        self._xh = list(self.params.xhat0)
        self._W = [0.0] * 6
        self._Wd = [0.0] * 6
        self._sig = (0.0, 0.0, 0.0)
        self._xprev = (0.0, 0.0)
        self._vprev: Optional[float] = None
        self._hprev: Optional[float] = None
        self._lz0 = [0.0] * 6
        self._lz1 = [0.0] * 6

    def reinitialize(self, x: Optional[Sequence[float]] = None,
                     keep_weights: bool = False) -> None:
        """Clean restart after an outage: no previous stamp, nothing to integrate.

        Parameters
        ----------
        x : sequence of 2 floats, optional
            Measured state to start xhat from (else xhat0): after a long gap the old
            xhat is stale, and starting at the measurement avoids a transient of xtil.
        keep_weights : bool
            Keep W (the learnt uncertainty model of Eq. 13, still valid after a stalled
            driver); False: W = 0 as at the start (a re-synchronised clock).
        """
        W = list(self._W)
        self.reset()
        if x is not None and all(math.isfinite(float(v)) for v in x):
            self._xh = [float(x[0]), float(x[1])]
        if keep_weights:
            self._W = W

    @atomic_step
    def step(self, t: float, x: Sequence[float], v_prev: Optional[float],
             v_mean: Optional[float] = None) -> Estimate:
        """Predict to stamp t with the command held since the previous stamp, correct with x.

        Parameters
        ----------
        t : float
            Stamp of the measured state [s]; must increase from call to call.
        x : sequence of 2 floats
            Measured state [x1, x2] at t.
        v_prev : float or None
            Plant input v applied since the previous stamp (None at the first step):
            the one in force at t.
        v_mean : float, optional
            The mean of the input the plant held over the interval, when it changed
            within it (a command applied on its arrival: the old one until then, the
            new one after): (1/h) * integral of v. The prediction integrates with it,
            which for a piecewise-constant input is exact in the input term; x' and v'
            keep ``v_prev``. None: ``v_prev`` held over the whole interval.

        Returns
        -------
        Estimate

        Raises
        ------
        NonFiniteError
            If an input or any estimate is not finite.
        ValueError
            If t does not increase.
        """
        t = float(t)
        if self._pending is not None:   # a live change, at the step boundary
            self._apply_pending(t)
        x1, x2 = float(x[0]), float(x[1])
        where = f'neural observer at t={t!r}'
        if not (math.isfinite(t) and math.isfinite(x1) and math.isfinite(x2)):
            check_finite(where, ('t', 'x1', 'x2'), (t, x1, x2))
        a1, a2 = self._a1, self._a2
        W = self._W
        vdot = 0.0
        h = None
        if self._t is not None:
            h = t - self._t
            if not h > 0.0:
                raise ValueError(f'{where}: stamp does not increase (previous {self._t!r})')
            vp = 0.0 if v_prev is None else float(v_prev)
            vm = vp if v_mean is None else float(v_mean)
            if not (math.isfinite(vp) and math.isfinite(vm)):
                check_finite(where, ('v_prev', 'v_mean'), (vp, vm))
            u = vm + a1 * self._xprev[0] + a2 * self._xprev[1]
            xh1, xh2 = self._xh
            if self._inj > 0.0:
                self._xh = kernels.observer_predict(xh1, xh2, W, self._sig, u, h, a1, a2,
                                                    self._inj, *self._xprev)
            else:
                self._xh = kernels.observer_predict(xh1, xh2, W, self._sig, u, h, a1, a2)
            if self._vprev is not None and self._hprev is not None:
                vdot = (vp - self._vprev) / self._hprev
            self._vprev = vp
            self._hprev = h
        else:
            vp = 0.0 if v_prev is None else float(v_prev)
            if self._measured_start:
                self._xh = [x1, x2]
        self._t = t
        self._xprev = (x1, x2)

        # correct at t with the measured x
        ops = kernels.SCALAR
        sig = self._sig = kernels.sigma(x1, x2, t, ops)
        xh1, xh2 = self._xh
        Wd = kernels.weight_rate(x1 - xh1, x2 - xh2, sig, W, self._K, self._rho, ops)
        if h is not None:
            W = kernels.weight_step(W, Wd, h, self._wmax if self._wmax > 0.0 else None, ops)
            self._W = W
            if self._levant:    # Levant's differentiator of W' (see module doc)
                z0, z1, L = self._lz0, self._lz1, self._levL
                z = [kernels.levant_step(z0[i], z1[i], Wd[i], h, L, ops) for i in range(6)]
                self._lz0 = [zi[0] for zi in z]
                Wdd = self._lz1 = [zi[1] for zi in z]
            else:
                # W'' is the one-step difference of W' (see module doc)
                Wdd = kernels.weight_rate_diff(Wd, self._Wd, h)
        else:
            Wdd = [0.0] * 6
            if self._levant:
                self._lz0, self._lz1 = list(Wd), [0.0] * 6
        self._Wd = Wd
        g1, g2, g1d, g2d, g1dd, g2dd = kernels.ghat_derivatives(W, Wd, Wdd, sig, x2, vp, vdot)
        # the clips of ops.clip, written out: four calls less per step on the nodes' path
        if self._gdmax > 0.0:
            m = self._gdmax
            g1d = m if g1d > m else (-m if g1d < -m else g1d)
            g2d = m if g2d > m else (-m if g2d < -m else g2d)
        if self._gddmax > 0.0:
            m = self._gddmax
            g1dd = m if g1dd > m else (-m if g1dd < -m else g1dd)
            g2dd = m if g2dd > m else (-m if g2dd < -m else g2dd)
        vals = (xh1, xh2, g1, g2, g1d, g2d, g1dd, g2dd)
        if not all(map(math.isfinite, vals)) or not all(map(math.isfinite, W)):
            check_finite(where, ('x1hat', 'x2hat', 'g1hat', 'g2hat', 'g1hat_dot', 'g2hat_dot',
                                 'g1hat_ddot', 'g2hat_ddot', 'W11', 'W12', 'W13', 'W21',
                                 'W22', 'W23'), vals + tuple(W))
        return Estimate(np.array((xh1, xh2)), np.array((g1, g2)), np.array((g1d, g2d)),
                        np.array((g1dd, g2dd)), np.array(W).reshape(2, 3))


class OracleObserver:
    """Reports the truth: xhat = x, ghat = g(t, x) and its exact derivatives.

    The derivatives follow the trajectory with x' = f(t, x, v_prev) and
    x'' = [x2' + g1', v' + g2'], where v' is the one-step difference of the applied
    commands. Used to test the control laws without estimation error.

    Parameters
    ----------
    plant : plant.PlantModel
    """

    def __init__(self, plant):
        self.plant = plant
        self.reset()

    def reset(self) -> None:
        self._t: Optional[float] = None
        self._vprev: Optional[float] = None
        self._hprev: Optional[float] = None

    def step(self, t: float, x: Sequence[float], v_prev: Optional[float],
             v_mean: Optional[float] = None) -> Estimate:
        """Step with the same interface as :meth:`NeuralObserver.step`.

        No prediction here: ``v_mean`` plays no part.
        """
        t = float(t)
        vp = 0.0 if v_prev is None else float(v_prev)
        vdot = 0.0
        h = None
        if self._t is not None:
            h = t - self._t
            if self._vprev is not None and self._hprev is not None:
                vdot = (vp - self._vprev) / self._hprev
            self._vprev, self._hprev = vp, h
        self._t = t
        x = np.asarray(x, dtype=float)
        g = self.plant.uncertainty(t, x)
        xd = self.plant.deriv(t, x, vp)
        gd, _ = self.plant.uncertainty_derivs(t, x, xd, (0.0, 0.0))
        xdd = np.array([xd[1] + gd[0], vdot + gd[1]])
        gd, gdd = self.plant.uncertainty_derivs(t, x, xd, xdd)
        return Estimate(x.copy(), g, gd, gdd)
