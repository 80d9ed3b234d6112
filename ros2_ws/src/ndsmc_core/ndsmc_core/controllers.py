"""The three control laws: SMC (Eq. 31-39), DSMC (Eq. 45-55), DSMC with LTRO (Eq. 61-77).

Each controller is a small class with explicit state (x_d2, and for the dynamic laws
x_d2', u, and the LTRO estimates) and one :meth:`Controller.step` per stamp. A step
first advances the states by forward Euler over the actual interval h = t_k - t_{k-1}
with the derivatives computed at the previous step, then evaluates the laws at t_k
(docs/design.md, "3. The sample path", step 3). Every law outputs the plant input of
Eq. 4, v = -a1 x1 - a2 x2 + u, with the measured x.

The reaching laws are s' = -h1 s - h2 sw(s) with sw = sign (the paper) or, by
parameter, sat(s / boundary_layer) or tanh(s / boundary_layer).

With ``predict.model: observer`` (smc, dsmc) the laws are evaluated at the state
predicted for the command's expected arrival t_k + tau (tau = ``predict.latency_s``): the
measured x and the estimate xhat are integrated over tau with the observer's model, ghat
held, under the commands in force, each assumed to arrive tau after its own stamp
(:func:`kernels.predict_state`; docs/method.md, "A predictor for the command latency").
Off by default: then nothing of the step changes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from . import kernels, topics
from .errors import atomic_step, check_finite, load_checked_state, NonFiniteError
from .ltro import ltro_gains, LTRO_MATRICES
from .params import CommonParams, ControllerParams

__all__ = ['Output', 'Controller', 'SMC', 'DSMC', 'DSMCLTRO', 'make_controller',
           'ltro_gains', 'LTRO_MATRICES', 'NonFiniteError', 'SwitchingController',
           'switch_jump_bound', 'bumpless_state', 'PREDICT_MAX_SUBSTEPS', 'PREDICT_LIMIT',
           'PREDICT_HISTORY']

#: At most this many Euler sub-steps per piece of the predictor's horizon (a piece: an
#: interval with one command in force; n = ceil(length / h), h the measured interval).
PREDICT_MAX_SUBSTEPS = 4
#: The controller's last commands kept with their stamps (what the predictor assumes in
#: flight): enough for tau up to PREDICT_HISTORY - 1 periods.
PREDICT_HISTORY = 8
#: The stamp of the commands "sent" before the first one (v = 0, what the plant holds):
#: long before any stamp, finite so that a checkpoint holds it.
_LONG_AGO = -1e300
#: A predicted component beyond this magnitude (or not finite) is not used: the step
#: falls back to the unpredicted state and counts it (``Controller.predict_fallbacks``).
PREDICT_LIMIT = 1e6


@dataclass
class Output:
    """What a controller step gives: the plant input and the internals the paper plots.

    Attributes
    ----------
    v : float
        Plant input v (Eq. 4), after the optional saturation v_max.
    internals : dict
        ``topics.internals_layout(mode)`` fields except ``t``.
    mode : str
    """

    v: float
    internals: Dict[str, float]
    mode: str

    def command_message(self, t: float) -> list:
        """Return the data list of /controller/command: [t, v]."""
        return [float(t), float(self.v)]

    def internals_message(self, t: float) -> list:
        """Return the data list of /controller/internals in the layout of this mode."""
        return topics.internals_layout(self.mode).pack(dict(self.internals, t=t))


def _no_switching(s: float) -> float:
    """Return 0 for every s: the laws without their switching terms (SMC.continuous_u)."""
    return 0.0


class Controller:
    """Base class: common parameters, the switching function, saturation, stamps."""

    mode = ''
    _fields = topics.INTERNALS.fields[1:]

    #: Attributes that make the law's state (besides the previous stamp ``_t``).
    _state_attrs: Tuple[str, ...] = ()

    def __init__(self, controller_params: ControllerParams = ControllerParams(),
                 common_params: CommonParams = CommonParams()):
        self.common = common_params
        self._a1, self._a2 = common_params.a1, common_params.a2
        self._set_params(controller_params)
        self.reset()

    def _set_params(self, p: ControllerParams) -> None:
        self.params = p
        self._h1, self._h2 = p.h1, p.h2
        self._sw = kernels.switch_function(p.switching, p.boundary_layer, kernels.SCALAR)
        self._vmax = p.v_max
        self._tau = p.predict_latency_s if p.predict_model == 'observer' else 0.0

    def retune(self, controller_params: ControllerParams) -> None:
        """Take new gains (same mode) from the next step on; the states are kept.

        Call it between steps (the :class:`SwitchingController` does, at a step
        boundary). Everything derived from the gains is computed before anything is
        assigned, so a failure leaves the law as it was.

        Raises
        ------
        ValueError
            If ``controller_params.mode`` is another law (switch with
            :class:`SwitchingController`).
        """
        if controller_params.mode != self.mode:
            raise ValueError(f'{self.mode} controller cannot retune to mode '
                             f'{controller_params.mode!r}; use SwitchingController')
        self._set_params(controller_params)

    def state(self) -> Dict[str, object]:
        """Return the law's state: previous stamp, integrator states and held derivatives.

        Returns
        -------
        dict
            ``mode``, ``t`` (None before the first step) and the state attributes
            (floats; lists for the LTRO vectors); :meth:`load_state` takes it back.
        """
        out: Dict[str, object] = {'mode': self.mode, 't': self._t}
        for name in self._state_attrs:
            v = getattr(self, name)
            out[name.lstrip('_')] = list(v) if isinstance(v, (list, tuple)) else float(v)
        return out

    def load_state(self, state: Mapping[str, object]) -> None:
        """Set the state from :meth:`state` (missing entries keep their value).

        ``t = None`` makes the next step a first step: it evaluates the laws at its
        stamp with the loaded states and does not integrate (the bumpless switch uses
        this to start a law at the stamp of the switch).

        Raises
        ------
        ValueError
            On another mode, an unknown entry or a non-finite value.
        """
        if state.get('mode', self.mode) != self.mode:
            raise ValueError(f'{self.mode} controller: state of mode {state["mode"]!r}')
        load_checked_state(f'{self.mode} controller', self, self._state_attrs, state,
                           skip=('mode', 't'))

    def reset(self) -> None:
        """Back to the initial controller state (all zero), no previous stamp."""
        self._t: Optional[float] = None
        #: The last PREDICT_HISTORY commands and their stamps, oldest first (before the
        #: first command: v = 0 at _LONG_AGO). The predictor assumes command j in force
        #: from t_j + tau on.
        self._t_sent = [_LONG_AGO] * PREDICT_HISTORY
        self._v_sent = [0.0] * PREDICT_HISTORY
        #: Steps whose prediction was not finite or beyond PREDICT_LIMIT (unpredicted).
        self.predict_fallbacks = 0
        #: (t + tau, x1, x2, xhat1, xhat2) the last predicting step used, or None.
        self.prediction: Optional[Tuple[float, float, float, float, float]] = None

    def reinitialize(self, v0: Optional[float] = None,
                     x: Optional[Sequence[float]] = None) -> None:
        """Clean restart after an outage (watchdog, long gap, re-synchronisation).

        All states back to their initial values and no previous stamp, so the next
        step integrates nothing. With ``v0`` and the measured ``x``, the integrated
        input of dsmc and dsmc_ltro starts at u = v0 + a1 x1 + a2 x2, so that the first
        command after the outage equals v0 (bumpless, Eq. 4); smc's u is algebraic
        (Eq. 39) and resumes from its law.
        """
        self.reset()
        if v0 is not None and math.isfinite(float(v0)):
            self._v_sent = [float(v0)] * PREDICT_HISTORY
        if v0 is not None and x is not None and hasattr(self, 'u'):
            u0 = float(v0) + self._a1 * float(x[0]) + self._a2 * float(x[1])
            if math.isfinite(u0):
                self.u = u0

    def _clamp_u(self, x1: float, x2: float) -> None:
        """Anti-windup of the integrated u (dsmc, dsmc_ltro) under v_max, part 1.

        Right after u is integrated, clamp it to the band where v = -a1 x1 - a2 x2 + u
        is within +-v_max (Eq. 4 with the measured x): beyond it u only winds up, the
        saturated v does not change. Inactive while |v| <= v_max, so unsaturated runs
        are unchanged bit for bit.
        """
        if self._vmax <= 0.0:
            return
        if not (math.isfinite(x1) and math.isfinite(x2)):
            return   # the finiteness check of the step reports it
        self.u, self._u_hi, self._u_lo = kernels.clamp_u(
            self.u, x1, x2, self._a1, self._a2, self._vmax, kernels.SCALAR)

    def _freeze_udot(self) -> None:
        """Anti-windup, part 2: at the band's edge, stop integrating u' outwards."""
        if self._vmax <= 0.0 or not hasattr(self, '_u_hi'):
            return
        self._udot = kernels.freeze_udot(self.u, self._udot, self._u_hi, self._u_lo,
                                         kernels.SCALAR)

    def _predicted(self, t: float, h: Optional[float], x1: float, x2: float, xh1: float,
                   xh2: float, est) -> Tuple[float, float, float, float]:
        """Return x and xhat predicted tau ahead (``predict.model: observer``, module doc).

        Over [t, t + tau] the plant holds the last command j with t_j + tau <= t, then
        each later one from t_j + tau on. Each piece with one command in force is
        integrated by :func:`kernels.predict_state` (ghat of ``est`` held) in
        n = min(ceil(length / h), PREDICT_MAX_SUBSTEPS) sub-steps (h the measured
        interval, dt at a first step). A prediction that is not finite or beyond
        PREDICT_LIMIT is not used: the inputs come back unchanged and
        :attr:`predict_fallbacks` counts the step.
        """
        tau = self._tau
        hs = self.common.dt if h is None else h
        g1, g2 = float(est.ghat[0]), float(est.ghat[1])
        a1, a2 = self._a1, self._a2
        ts, vs = self._t_sent, self._v_sent
        i = 0
        while i + 1 < len(ts) and ts[i + 1] + tau <= t:
            i += 1
        s, v, end = t, vs[i], t + tau
        p1, p2, q1, q2 = x1, x2, xh1, xh2
        for j in range(i + 1, len(ts) + 1):
            a = end if j == len(ts) else min(ts[j] + tau, end)
            if a > s:
                n = min(PREDICT_MAX_SUBSTEPS, max(1, math.ceil((a - s) / hs)))
                p1, p2 = kernels.predict_state(p1, p2, v, g1, g2, a - s, n, a1, a2)
                q1, q2 = kernels.predict_state(q1, q2, v, g1, g2, a - s, n, a1, a2)
                s = a
            if j == len(ts) or a >= end:
                break
            v = vs[j]
        if not all(math.isfinite(w) and abs(w) <= PREDICT_LIMIT for w in (p1, p2, q1, q2)):
            self.predict_fallbacks += 1
            self.prediction = None
            return x1, x2, xh1, xh2
        self.prediction = (end, p1, p2, q1, q2)
        return p1, p2, q1, q2

    def _interval(self, t: float) -> Optional[float]:
        if self._t is None:
            self._t = t
            return None
        h = t - self._t
        if not h > 0.0:
            raise ValueError(f'{self.mode} controller at t={t!r}: stamp does not increase '
                             f'(previous {self._t!r})')
        self._t = t
        return h

    def _output(self, t: float, x1: float, x2: float, u: float, internals: Dict[str, float],
                extra_names=(), extra=()) -> Output:
        v = kernels.plant_input(x1, x2, u, self._a1, self._a2)
        vals = tuple(internals.values())
        # Checked before the saturation: v_max must never turn an inf into a command.
        if not math.isfinite(v) or not all(map(math.isfinite, vals)):
            check_finite(f'{self.mode} controller at t={t!r}', ('v',) + tuple(internals),
                         (v,) + vals)
        if self._vmax > 0.0:   # kernels.SCALAR.clip written out (a call less per step)
            m = self._vmax
            v = m if v > m else (-m if v < -m else v)
        self._t_sent = self._t_sent[1:] + [t]
        self._v_sent = self._v_sent[1:] + [v]
        return Output(v, internals, self.mode)

    @atomic_step
    def step(self, t: float, x: Sequence[float], est) -> Output:
        """Advance the controller states to t, then evaluate the laws.

        Parameters
        ----------
        t : float
            Stamp [s]; must increase.
        x : sequence of 2 floats
            Measured state (used in v = -a1 x1 - a2 x2 + u and by the LTRO).
        est : observer.Estimate or None
            The neural observer's estimate at t (ignored by dsmc_ltro).

        Raises
        ------
        NonFiniteError
            If v or an internal is not finite.
        """
        raise NotImplementedError


class SMC(Controller):
    """Sliding mode control with x2 as virtual input (Eq. 31-39, :func:`kernels.smc_law`).

    u is algebraic here; the ``udot`` and ``xd2_ddot`` internals are one-step
    differences (0 at the first step), for plotting only.
    """

    mode = 'smc'
    _state_attrs = ('xd2', '_xd2_dot', '_u', '_t_sent', '_v_sent')

    def reset(self) -> None:
        super().reset()
        self.xd2 = 0.0
        self._xd2_dot = 0.0
        self._u = 0.0

    def continuous_u(self, xd2: float, est) -> float:
        """Return u of Eq. 39 at x_d2 = ``xd2`` without the switching terms (sw = 0).

        u = c0 - (k1/k2) x_d2 + (switching terms), and the switching terms are bounded
        by h2 (1/k2 + 1/lam1); :class:`SwitchingController` uses this to start SMC with
        the x_d2 that continues the previous law's u.
        """
        k1, k2 = self.params.smc_k
        lam1 = self.params.smc_lam[0]
        h1, a1, a2 = self._h1, self._a1, self._a2
        xh1, xh2 = float(est.xhat[0]), float(est.xhat[1])
        g1, g2 = float(est.ghat[0]), float(est.ghat[1])
        g1d = float(est.ghat_dot[0])
        return kernels.smc_law(xh1, xh2, g1, g2, g1d, xd2, k1, k2, lam1, h1, 0.0, a1, a2,
                               _no_switching)[3]

    @atomic_step
    def step(self, t: float, x: Sequence[float], est) -> Output:
        t = float(t)
        h = self._interval(t)
        if h is not None:
            self.xd2 += h * self._xd2_dot
        k1, k2 = self.params.smc_k
        lam1 = self.params.smc_lam[0]
        h1, h2, sw, a1, a2 = self._h1, self._h2, self._sw, self._a1, self._a2
        xh1, xh2 = float(est.xhat[0]), float(est.xhat[1])
        g1, g2 = float(est.ghat[0]), float(est.ghat[1])
        g1d = float(est.ghat_dot[0])
        x1, x2 = float(x[0]), float(x[1])
        if self._tau > 0.0:
            x1, x2, xh1, xh2 = self._predicted(t, h, x1, x2, xh1, xh2, est)
        xd2 = self.xd2
        s1, xd2_dot, s2, u = kernels.smc_law(xh1, xh2, g1, g2, g1d, xd2, k1, k2, lam1, h1, h2,
                                             a1, a2, sw)
        if h is None:
            udot = xd2_ddot = 0.0
        else:
            udot = (u - self._u) / h
            xd2_ddot = (xd2_dot - self._xd2_dot) / h
        self._xd2_dot, self._u = xd2_dot, u
        return self._output(t, x1, x2, u, {
            'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2_dot, 'xd2_ddot': xd2_ddot,
            's1': s1, 's2': s2})


class DSMC(Controller):
    """Dynamic sliding mode control (Eq. 45-55): u' is the law, u an integrator state.

    The law: :func:`kernels.dsmc_law`. States x_d2, x_d2', u start at 0.
    """

    mode = 'dsmc'
    _state_attrs = ('xd2', 'xd2_dot', 'u', '_xd2_ddot', '_udot', '_t_sent', '_v_sent')

    def reset(self) -> None:
        super().reset()
        self.xd2 = self.xd2_dot = self.u = 0.0
        self._xd2_ddot = self._udot = 0.0

    @atomic_step
    def step(self, t: float, x: Sequence[float], est) -> Output:
        t = float(t)
        h = self._interval(t)
        if h is not None:
            self.xd2 += h * self.xd2_dot
            self.xd2_dot += h * self._xd2_ddot
            self.u += h * self._udot
        x1, x2 = float(x[0]), float(x[1])
        xh1, xh2 = float(est.xhat[0]), float(est.xhat[1])
        if self._tau > 0.0:
            x1, x2, xh1, xh2 = self._predicted(t, h, x1, x2, xh1, xh2, est)
        self._clamp_u(x1, x2)
        k1, k2, k3 = self.params.dsmc_k
        lam1, lam2 = self.params.dsmc_lam
        h1, h2, sw, a1, a2 = self._h1, self._h2, self._sw, self._a1, self._a2
        g1, g2 = float(est.ghat[0]), float(est.ghat[1])
        g1d, g2d = float(est.ghat_dot[0]), float(est.ghat_dot[1])
        g1dd = float(est.ghat_ddot[0])
        xd2, xd2d, u = self.xd2, self.xd2_dot, self.u
        _, s1, xd2dd, s2, udot = kernels.dsmc_law(xh1, xh2, g1, g2, g1d, g2d, g1dd, xd2, xd2d,
                                                  u, k1, k2, k3, lam1, lam2, h1, h2, a1, a2,
                                                  sw)
        self._xd2_ddot, self._udot = xd2dd, udot
        self._freeze_udot()
        return self._output(t, x1, x2, u, {
            'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2d, 'xd2_ddot': xd2dd,
            's1': s1, 's2': s2})


class DSMCLTRO(Controller):
    """DSMC with the loop transfer recovery observer as its own observer (Eq. 61-77).

    X1 = [x1, x1', x1''], X2 = [x2, x2'] are estimated by the LTRO; the law and the
    estimates' derivatives: :func:`kernels.ltro_law`.
    L_i = P_i G_i^T / mu from :func:`ltro_gains`. X1hat, X2hat, x_d2, x_d2', u start
    at 0 and advance by forward Euler like the other states (the LTRO poles are at
    most ~11 rad/s for the paper's phi, mu: h |lambda| ~ 0.1 at 100 Hz).
    """

    mode = 'dsmc_ltro'
    _fields = topics.INTERNALS_LTRO.fields[1:]
    _state_attrs = ('xd2', 'xd2_dot', 'u', '_xd2_ddot', '_udot', 'X1hat', 'X2hat', '_X1d',
                    '_X2d', '_t_sent', '_v_sent')

    def _set_params(self, p: ControllerParams) -> None:
        if p.predict_model != 'none':
            raise ValueError(f"dsmc_ltro controller: parameter 'predict.model' = "
                             f"{p.predict_model!r} is refused: the LTRO's model is driven by "
                             "the law's u', not by the command in force (rule: "
                             'predict.model observer only with mode smc or dsmc)')
        old = getattr(self, 'params', None)
        if old is None or (old.ltro_phi, old.ltro_mu) != (p.ltro_phi, p.ltro_mu):
            # Riccati first: if it has no solution, nothing has changed yet.
            gains = ltro_gains(p.ltro_phi, p.ltro_mu)
            self.P1, self.L1 = gains['P1'], gains['L1']
            self.P2, self.L2 = gains['P2'], gains['L2']
            self._L1 = tuple(float(v) for v in self.L1)
            self._L2 = tuple(float(v) for v in self.L2)
        super()._set_params(p)

    def reset(self) -> None:
        super().reset()
        self.xd2 = self.xd2_dot = self.u = 0.0
        self.X1hat = [0.0, 0.0, 0.0]
        self.X2hat = [0.0, 0.0]
        self._xd2_ddot = self._udot = 0.0
        self._X1d = (0.0, 0.0, 0.0)
        self._X2d = (0.0, 0.0)

    @atomic_step
    def step(self, t: float, x: Sequence[float], est=None) -> Output:
        t = float(t)
        h = self._interval(t)
        if h is not None:
            self.xd2 += h * self.xd2_dot
            self.xd2_dot += h * self._xd2_ddot
            self.u += h * self._udot
            X1, X2, d1, d2 = self.X1hat, self.X2hat, self._X1d, self._X2d
            self.X1hat = [X1[0] + h * d1[0], X1[1] + h * d1[1], X1[2] + h * d1[2]]
            self.X2hat = [X2[0] + h * d2[0], X2[1] + h * d2[1]]
        x1, x2 = float(x[0]), float(x[1])
        self._clamp_u(x1, x2)
        k1, k2, k3 = self.params.dsmc_k
        lam1, lam2 = self.params.dsmc_lam
        h1, h2, sw, a1, a2 = self._h1, self._h2, self._sw, self._a1, self._a2
        if not (math.isfinite(x1) and math.isfinite(x2)):
            check_finite(f'dsmc_ltro controller at t={t!r}', ('x1', 'x2'), (x1, x2))
        X10, X11, X12 = self.X1hat
        X20, X21 = self.X2hat
        xd2, xd2d, u = self.xd2, self.xd2_dot, self.u
        s1, xd2dd, s2, udot, self._X1d, self._X2d = kernels.ltro_law(
            x1, x2, self.X1hat, self.X2hat, xd2, xd2d, u, k1, k2, k3, lam1, lam2, self._L1,
            self._L2, h1, h2, a1, a2, sw)
        self._xd2_ddot, self._udot = xd2dd, udot
        self._freeze_udot()
        return self._output(t, x1, x2, u, {
            'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2d, 'xd2_ddot': xd2dd,
            's1': s1, 's2': s2, 'X1hat0': X10, 'X1hat1': X11, 'X1hat2': X12,
            'X2hat0': X20, 'X2hat1': X21})


_CLASSES = {'smc': SMC, 'dsmc': DSMC, 'dsmc_ltro': DSMCLTRO}


def make_controller(controller_params: ControllerParams = ControllerParams(),
                    common_params: CommonParams = CommonParams()) -> Controller:
    """Return the controller of ``controller_params.mode``."""
    return _CLASSES[controller_params.mode](controller_params, common_params)


def switch_jump_bound(controller_params: ControllerParams) -> float:
    """Bound on |v_new - v_old| at a bumpless switch *into* ``controller_params.mode``.

    v_old is what the previous law commands at the switch stamp t_k, v_new what the new
    law commands at t_k (both with the same x, the same state feedback and the same
    saturation, which is 1-Lipschitz). Into ``dsmc`` and ``dsmc_ltro`` u is an
    integrator state and starts at the previous law's u: the bound is 0. Into ``smc`` u
    is algebraic (Eq. 39); x_d2 is chosen so that the continuous part of u equals the
    previous u, and what is left are the switching terms,
    |(h2/k2) sw(s1) + (h2/lam1) sw(s2)| <= h2 (1/k2 + 1/lam1) (|sw| <= 1 for sign, sat
    and tanh): 5.5 for the paper's gains, the amplitude SMC chatters with anyway.
    """
    if controller_params.mode != 'smc':
        return 0.0
    k2 = controller_params.smc_k[1]
    lam1 = controller_params.smc_lam[0]
    return controller_params.h2 * (1.0 / k2 + 1.0 / lam1)


def bumpless_state(new: Controller, old_out: Output, x: Sequence[float], est,
                   common: CommonParams) -> Dict[str, Any]:
    """Return the state that starts law ``new`` at the switch stamp continuing ``old_out``.

    From the signals of the switch stamp: the previous law's u, x_d2, x_d2' (its
    ``old_out`` at t_k), the measured x and the neural observer's estimate ``est``.

    - dsmc: x_d2, x_d2', u carried over (v continuous exactly).
    - dsmc_ltro: the same, and the LTRO estimates from the model with the estimate,
      X1hat = [x1, x2 + ghat1, x2' + ghat1'], X2hat = [x2, x2'] with
      x2' = u + ghat2 - a1 x1 - a2 x2 (Eq. 61-65; ghat = 0 without an estimate).
    - smc: x_d2 solving continuous_u(x_d2) = u_old (affine in x_d2 with slope
      -k1/k2), see :func:`switch_jump_bound`.

    Returns
    -------
    dict
        For ``new.load_state``, with ``t = None`` (the new law's first step evaluates
        at t_k without integrating).
    """
    it = old_out.internals
    u, xd2, xd2_dot = float(it['u']), float(it['xd2']), float(it['xd2_dot'])
    if new.mode == 'smc':
        if est is None:
            raise ValueError('switch to smc needs the neural observer estimate at the '
                             'switch stamp')
        k1, k2 = new.params.smc_k
        c0 = new.continuous_u(0.0, est)
        z = (c0 - u) * k2 / k1
        return {'t': None, 'xd2': z, 'xd2_dot': 0.0, 'u': u}
    state: Dict[str, Any] = {'t': None, 'xd2': xd2, 'xd2_dot': xd2_dot, 'u': u,
                             'xd2_ddot': float(it['xd2_ddot']), 'udot': float(it['udot'])}
    if new.mode == 'dsmc_ltro':
        x1, x2 = float(x[0]), float(x[1])
        if est is None:
            g1 = g2 = g1d = 0.0
        else:
            g1, g2 = float(est.ghat[0]), float(est.ghat[1])
            g1d = float(est.ghat_dot[0])
        x2d = u + g2 - common.a1 * x1 - common.a2 * x2
        state['X1hat'] = [x1, x2 + g1, x2d + g1d]
        state['X2hat'] = [x2, x2d]
        state['X1d'] = [0.0, 0.0, 0.0]
        state['X2d'] = [0.0, 0.0]
    elif new.mode != 'dsmc':
        raise ValueError(f'unknown mode {new.mode!r}')
    return state


class SwitchingController:
    """The controller of a live loop: one active law, retuned or switched bumplessly.

    Changes are queued with :meth:`change` (validated like at start-up, cross-field
    rules included; a refused change raises ``ParameterError`` and queues nothing) and
    applied atomically at the start of the next :meth:`step`, never inside one. Heavy
    work (a new law's LTRO Riccati gains) is done when the change is queued.

    A change of ``mode`` switches the law at that step t_k: the old law steps to t_k,
    the new one starts from :func:`bumpless_state` of the old one's output and the
    signals at t_k, and its command at t_k is the output. |v_new - v_old| at t_k is at
    most :func:`switch_jump_bound` (0 into dsmc and dsmc_ltro). Every applied change is
    appended to :attr:`events`.

    Parameters
    ----------
    controller_params, common_params
        Of the initial law. :meth:`reset` returns to them.
    """

    def __init__(self, controller_params: ControllerParams = ControllerParams(),
                 common_params: CommonParams = CommonParams()):
        self.common = common_params
        self.initial_params = controller_params
        self.law = make_controller(controller_params, common_params)
        self._pending: Optional[tuple] = None
        self.events: List[Dict[str, Any]] = []

    @classmethod
    def wrap(cls, law: Controller) -> 'SwitchingController':
        """Return a SwitchingController around an existing law object (kept as is)."""
        obj = cls.__new__(cls)
        obj.common = law.common
        obj.initial_params = law.params
        obj.law = law
        obj._pending = None
        obj.events = []
        return obj

    @property
    def mode(self) -> str:
        return self.law.mode

    @property
    def params(self) -> ControllerParams:
        """Return the parameters in force (a queued change not yet applied is not included)."""
        return self.law.params

    @property
    def pending(self) -> Optional[ControllerParams]:
        """Return the parameters queued for the next step, or None."""
        return None if self._pending is None else self._pending[0]

    def needs_estimate(self) -> bool:
        """Return True if the next step needs the neural observer's estimate.

        That is when the law in force is not dsmc_ltro, or a queued switch goes to or from
        a law that uses it.
        """
        if self.law.mode != 'dsmc_ltro':
            return True
        return self._pending is not None and self._pending[0].mode != 'dsmc_ltro'

    def reinitialize(self, v0: Optional[float] = None,
                     x: Optional[Sequence[float]] = None) -> None:
        """Restart the law in force cleanly (see ``Controller.reinitialize``).

        The live parameters and anything queued are kept.
        """
        self.law.reinitialize(v0, x)

    def reset(self) -> None:
        """Back to the initial law and parameters, nothing queued, no events."""
        if self.law.params != self.initial_params:
            self.law = make_controller(self.initial_params, self.common)
        self.law.reset()
        self._pending = None
        self.events = []

    def validate_change(self, changes: Mapping[str, Any],
                        source: str = '<live change>') -> ControllerParams:
        """Return the parameters :meth:`change` would queue for ``changes``; queue nothing.

        Validated on top of what is queued already, like at start-up (cross-field rules
        included).

        Raises
        ------
        ParameterError
            The change is refused (the reason names parameter and rule).
        """
        from .params import apply_changes
        base = self.pending if self._pending is not None else self.params
        return apply_changes(base, changes, source, self.common)

    def change(self, changes: Mapping[str, Any], source: str = '<live change>',
               at: Optional[float] = None) -> ControllerParams:
        """Validate ``changes`` (ROS name -> value) and queue them for the next step.

        Changes queued before the next step accumulate (each validated on top of the
        previous ones). With ``at`` (a schedule's time) they wait for the first step
        whose stamp reaches it (t >= at - 1e-9).

        Returns
        -------
        ControllerParams
            What will be in force from the next step on.

        Raises
        ------
        ParameterError
            The change is refused (nothing queued; the reason names parameter and rule).
        """
        new = self.validate_change(changes, source)
        merged = dict(self._pending[2]) if self._pending is not None else {}
        merged.update(changes)
        self.request(new, merged, source, at)
        return new

    def request(self, new_params: ControllerParams, changes: Optional[Mapping] = None,
                source: str = '', at: Optional[float] = None) -> None:
        """Queue already validated parameters for the next step."""
        law = None
        if new_params.mode != self.law.mode:
            law = make_controller(new_params, self.common)
        elif new_params.mode == 'dsmc_ltro':
            # retune computes the Riccati gains; do it now, on a copy, not in the step
            law = DSMCLTRO.__new__(DSMCLTRO)
            law.__dict__.update(self.law.__dict__)
            law.retune(new_params)
        self._pending = (new_params, law, dict(changes or {}), source, at)

    def step(self, t: float, x: Sequence[float], est) -> Output:
        """Apply what is queued, then one step of the law in force (see the class doc).

        Raises
        ------
        NonFiniteError, ValueError
            As the law's step; then nothing queued is applied (it stays queued) and the
            law in force is as after the last good step.
        """
        if self._pending is None or (self._pending[4] is not None
                                     and float(t) < self._pending[4] - 1e-9):
            return self.law.step(t, x, est)
        new_params, prepared, changes, source, _at = self._pending
        old = self.law
        saved = old.__dict__.copy()
        try:
            if prepared is not None and prepared.mode != old.mode:
                sent = old._t_sent, old._v_sent     # the commands before this step's
                old_out = old.step(t, x, est)
                prepared.reset()
                prepared.load_state(bumpless_state(prepared, old_out, x, est, self.common))
                prepared._t_sent, prepared._v_sent = sent
                out = prepared.step(t, x, est)
                law = prepared
                event = {'kind': 'switch', 'from_mode': old.mode, 'to_mode': law.mode,
                         'v_old': float(old_out.v), 'v_new': float(out.v),
                         'jump': float(out.v - old_out.v),
                         'jump_bound': switch_jump_bound(new_params)}
            else:
                if prepared is not None:   # dsmc_ltro retuned on a copy: take the state
                    prepared.load_state(old.state())
                    law = prepared
                else:
                    old.retune(new_params)
                    law = old
                out = law.step(t, x, est)
                event = {'kind': 'retune', 'from_mode': old.mode, 'to_mode': law.mode}
        except BaseException:
            old.__dict__.clear()
            old.__dict__.update(saved)
            raise
        self.law = law
        self._pending = None
        event.update(t=float(t), node='controller', changes=dict(changes), source=source)
        self.events.append(event)
        return out
