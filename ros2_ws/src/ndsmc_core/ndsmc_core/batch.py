"""The closed loop in array form: N runs advance together over a leading batch axis.

The update functions are pure, in the manner of python-control's ``nlsys``
``updfcn(t, x, u, params)``: they take the time, a state (a dict of arrays of shape
(N, ...)), the inputs and the per-member parameters (a :class:`Members`) and return
the next state and the outputs, without touching their arguments. They perform the
same floating point operations in the same order as the scalar classes
(:mod:`.plant`, :mod:`.observer`, :mod:`.controllers`), so member i of a batch equals
``loop.ClosedLoop`` run with member i's parameters to rounding (tests/test_core_batch.py
pins it to 1e-9 for every mode). The scalar classes stay the nodes' implementation:
they cost ~14 us per step against ~160 us for a batch of one (numpy's per-call overhead
on length-1 arrays; bench/bench_core.py, docs/sweep.md), so the equality test is what
keeps the two one.

Divergence: a member whose step gives a non-finite value (where the scalar loop raises
NonFiniteError) is marked diverged at that step and frozen at its last finite state; the
other members are not affected (every operation is element-wise).

Metrics are accumulated while stepping (:class:`MetricsAccumulator`) so a batch of
10,000 runs of 1000 steps needs O(N) memory; ``record=True`` also returns every
samples.csv column as an (N, steps) array.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import functools
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from . import kernels
from .controllers import ltro_gains
from .loop import columns_for
from .metrics import KEYS, REACH_BAND, true_surfaces
from .observer import law_gain
from .params import CommonParams, ControllerParams, ObserverParams, PlantParams

__all__ = ['Members', 'members', 'plant_rhs', 'plant_step', 'observer_init',
           'observer_update', 'controller_init', 'controller_update', 'simulate',
           'BatchResult', 'MetricsAccumulator', 'METRIC_KEYS']

#: The metrics the engine computes (the offline subset of metrics.KEYS, same definitions).
METRIC_KEYS = tuple(k for k in KEYS if not k.startswith(('loop_latency', 'period_jitter',
                                                         'deadline', 'messages', 'mode')))


@dataclass(frozen=True)
class Members:
    """Per-member parameters of a batch, as arrays with a leading axis of length N.

    Build it with :func:`members` from the params dataclasses. One batch has one
    controller mode, one switching function and one dt (the members step together).
    """

    n: int
    mode: str
    switching: str
    dt: float
    a1: np.ndarray
    a2: np.ndarray
    x0: np.ndarray          # (N, 2)
    g1_on: np.ndarray       # (N,) bool: mismatched g1 (improved model and switch on)
    g2_on: np.ndarray       # (N,) bool
    g1_amp: np.ndarray      # (N,) amplitude of g1 (mismatched_scale)
    g2_amp: np.ndarray      # (N,) amplitude of g2 (matched_scale)
    K: np.ndarray           # (N, 4) column factor of the weight law, row-major 2x2
    rho: np.ndarray
    xhat0: np.ndarray       # (N, 2)
    h1: np.ndarray
    h2: np.ndarray
    k: np.ndarray           # (N, 3) dsmc.k or (N, 2) smc.k
    lam: np.ndarray         # (N, 2) dsmc.lam or (N, 1) smc.lam
    width: np.ndarray       # boundary layer
    v_max: np.ndarray
    L1: np.ndarray          # (N, 3) LTRO gains
    L2: np.ndarray          # (N, 2)
    inj: np.ndarray = None      # (N,) output injection gain l (L = l I), 0 = off
    w_max: np.ndarray = None    # (N,) bound on the Frobenius norm of W, 0 = off
    gd_max: np.ndarray = None   # (N,) bound on |ghat'| fed to the controller, 0 = off
    gdd_max: np.ndarray = None  # (N,) bound on |ghat''|, 0 = off
    init_meas: np.ndarray = None  # (N,) bool: xhat starts at the first measured x

    @functools.cached_property
    def g1_on_all(self):
        """Return True / False if every member has g1 on / off, else None."""
        return bool(self.g1_on[0]) if (self.g1_on == self.g1_on[0]).all() else None

    @functools.cached_property
    def g2_on_all(self):
        return bool(self.g2_on[0]) if (self.g2_on == self.g2_on[0]).all() else None


def _observer_K(o: ObserverParams, c: CommonParams) -> Tuple[float, ...]:
    return tuple(float(v) for v in law_gain(o, c).reshape(-1))


def members(plants: Sequence[PlantParams], observers: Sequence[ObserverParams],
            controllers: Sequence[ControllerParams],
            commons: Optional[Sequence[CommonParams]] = None) -> Members:
    """Stack N parameter sets into a :class:`Members`.

    Parameters
    ----------
    plants, observers, controllers : sequences of length N of the params dataclasses
    commons : sequence of CommonParams, optional
        Default: the paper's for every member. All must share dt.

    Raises
    ------
    ValueError
        If the lengths differ or the members do not share mode, switching and dt.
    """
    n = len(plants)
    commons = [CommonParams()] * n if commons is None else list(commons)
    if not (len(observers) == len(controllers) == len(commons) == n) or n == 0:
        raise ValueError('members: plants, observers, controllers and commons need the same '
                         f'length > 0 (got {n}, {len(observers)}, {len(controllers)}, '
                         f'{len(commons)})')
    for what, vals in (('mode', [c.mode for c in controllers]),
                       ('switching', [c.switching for c in controllers]),
                       ('dt', [c.dt for c in commons])):
        if len(set(vals)) != 1:
            raise ValueError(f'members: one batch needs one {what} (got {sorted(set(vals))})')
    mode = controllers[0].mode
    kcache: Dict[tuple, tuple] = {}
    gcache: Dict[tuple, tuple] = {}
    K, L1, L2 = [], [], []
    for o, c, ct in zip(observers, commons, controllers):
        key = (o.law, o.eta, tuple(o.Q), c.a1, c.a2, _opt(o, 'injection'))
        if key not in kcache:
            kcache[key] = _observer_K(o, c)
        K.append(kcache[key])
        gkey = (ct.ltro_phi, ct.ltro_mu)
        if mode == 'dsmc_ltro':
            if gkey not in gcache:
                g = ltro_gains(*gkey)
                gcache[gkey] = (tuple(g['L1']), tuple(g['L2']))
            L1.append(gcache[gkey][0])
            L2.append(gcache[gkey][1])
        else:
            L1.append((0.0, 0.0, 0.0))
            L2.append((0.0, 0.0))
    smc = mode == 'smc'

    def arr(vals):
        return np.array(vals, dtype=float)

    return Members(
        n=n, mode=mode, switching=controllers[0].switching, dt=float(commons[0].dt),
        a1=arr([c.a1 for c in commons]), a2=arr([c.a2 for c in commons]),
        x0=arr([p.x0 for p in plants]).reshape(n, 2),
        g1_on=np.array([p.mismatched and p.model == 'improved' for p in plants]),
        g2_on=np.array([p.matched for p in plants]),
        g1_amp=arr([p.mismatched_scale for p in plants]),
        g2_amp=arr([p.matched_scale for p in plants]),
        K=arr(K).reshape(n, 4), rho=arr([o.rho for o in observers]),
        xhat0=arr([o.xhat0 for o in observers]).reshape(n, 2),
        h1=arr([c.h1 for c in controllers]), h2=arr([c.h2 for c in controllers]),
        k=arr([c.smc_k if smc else c.dsmc_k for c in controllers]).reshape(n, 2 if smc else 3),
        lam=arr([c.smc_lam if smc else c.dsmc_lam for c in controllers]).reshape(
            n, 1 if smc else 2),
        width=arr([c.boundary_layer for c in controllers]),
        v_max=arr([c.v_max for c in controllers]),
        L1=arr(L1).reshape(n, 3), L2=arr(L2).reshape(n, 2),
        inj=arr([_opt(o, 'injection') for o in observers]),
        w_max=arr([_opt(o, 'w_max') for o in observers]),
        gd_max=arr([_opt(o, 'ghat_dot_max') for o in observers]),
        gdd_max=arr([_opt(o, 'ghat_ddot_max') for o in observers]),
        init_meas=np.array([_opt(o, 'start', 'fixed') == 'measured'
                            for o in observers]))


def _opt(o, name, default=0.0):
    # getattr: also takes an ObserverParams-like object of a study script
    return getattr(o, name, default)


# ------------------------------------------------------------------------------ plant

OPS = kernels.ARRAY


def _g(t, x1, x2, p: Members):
    """Return the true (g1, g2) of each member: Eq. 79 with its switches and scales."""
    r1, r2 = kernels.duffing_holmes_g(t, x1, x2, OPS)
    # the common cases (a switch on or off for every member) without np.where
    on1, on2 = p.g1_on_all, p.g2_on_all
    if on1 is None:
        g1 = np.where(p.g1_on, p.g1_amp * r1, 0.0)
    else:
        g1 = p.g1_amp * r1 if on1 else np.zeros_like(x1)
    if on2 is None:
        g2 = np.where(p.g2_on, p.g2_amp * r2, 0.0)
    else:
        g2 = p.g2_amp * r2 if on2 else np.zeros_like(x1)
    return g1, g2


def plant_rhs(t: float, x1: np.ndarray, x2: np.ndarray, v: np.ndarray, p: Members):
    """Evaluate x' = f(t, x, v) of Eq. 1 with Eq. 79 (g1 per member on or off): (x1', x2')."""
    g1, g2 = _g(t, x1, x2, p)
    return x2 + g1, v + g2


def plant_step(t: float, x1: np.ndarray, x2: np.ndarray, v: np.ndarray, dt: float,
               p: Members):
    """One classical RK4 step with v held (as ``DuffingHolmes.step_floats``)."""
    return kernels.rk4(lambda *a: plant_rhs(*a, p), t, x1, x2, v, dt)


# --------------------------------------------------------------------------- observer

def observer_init(p: Members) -> Dict[str, np.ndarray]:
    """Observer state after ``reset``: xhat = xhat0, W = 0 (Eq. 13)."""
    n = p.n
    z = np.zeros(n)
    return {'xh1': p.xhat0[:, 0].copy(), 'xh2': p.xhat0[:, 1].copy(),
            'W': [z] * 6, 'Wd': [z] * 6, 's0': z, 's1': z, 's2': z,
            'xp1': z, 'xp2': z, 'vprev': z, 'hprev': z}


def _on(a: np.ndarray):
    """Return ``a`` if any member has the option on (a > 0), else None (off for all)."""
    return a if a.any() else None


def observer_update(k: int, t: float, h: Optional[float], z: Dict[str, np.ndarray],
                    x1: np.ndarray, x2: np.ndarray, vp: np.ndarray, p: Members):
    """One step of the neural observer (``NeuralObserver.step``, the kernels of observer.py).

    Parameters
    ----------
    k : int
        Step index (0: first stamp, no prediction; 1: no v' yet).
    t, h : float
        Stamp and interval to the previous stamp (None at k = 0).
    z : dict
        Observer state (:func:`observer_init`).
    x1, x2, vp : ndarray (N,)
        Measured state at t and the command held since the previous stamp.

    Returns
    -------
    (dict, dict)
        New state and the estimate: ``xh1, xh2, g1, g2, g1d, g2d, g1dd, g2dd, W``
        (W a list of the six weights, row-major).
    """
    a1, a2 = p.a1, p.a2
    W = z['W']
    xh1, xh2 = z['xh1'], z['xh2']
    vdot = 0.0
    if h is None and p.init_meas.any():
        xh1 = np.where(p.init_meas, x1, xh1)
        xh2 = np.where(p.init_meas, x2, xh2)
    if h is not None:
        u = vp + a1 * z['xp1'] + a2 * z['xp2']
        sig = (z['s0'], z['s1'], z['s2'])
        inj = _on(p.inj)
        if inj is None:
            xh1, xh2 = kernels.observer_predict(xh1, xh2, W, sig, u, h, a1, a2)
        else:
            xh1, xh2 = kernels.observer_predict(xh1, xh2, W, sig, u, h, a1, a2, inj,
                                                z['xp1'], z['xp2'])
        if k >= 2:
            vdot = (vp - z['vprev']) / z['hprev']
    sig = kernels.sigma(x1, x2, t, OPS)
    K = tuple(p.K[:, i] for i in range(4))
    Wd = kernels.weight_rate(x1 - xh1, x2 - xh2, sig, W, K, p.rho, OPS)
    if h is not None:
        W = kernels.weight_step(W, Wd, h, _on(p.w_max), OPS)
        Wdd = kernels.weight_rate_diff(Wd, z['Wd'], h)
    else:
        Wdd = [np.zeros(p.n)] * 6
    g1, g2, g1d, g2d, g1dd, g2dd = kernels.ghat_derivatives(W, Wd, Wdd, sig, x2, vp, vdot)
    if p.gd_max.any():
        g1d, g2d = kernels.bound(g1d, p.gd_max, OPS), kernels.bound(g2d, p.gd_max, OPS)
    if p.gdd_max.any():
        g1dd, g2dd = kernels.bound(g1dd, p.gdd_max, OPS), kernels.bound(g2dd, p.gdd_max, OPS)
    new = {'xh1': xh1, 'xh2': xh2, 'W': W, 'Wd': Wd, 's0': sig[0], 's1': sig[1],
           's2': np.full(p.n, sig[2]), 'xp1': x1, 'xp2': x2,
           'vprev': vp if h is not None else z['vprev'],
           'hprev': np.full(p.n, h) if h is not None else z['hprev']}
    est = {'xh1': xh1, 'xh2': xh2, 'g1': g1, 'g2': g2, 'g1d': g1d, 'g2d': g2d,
           'g1dd': g1dd, 'g2dd': g2dd, 'W': W}
    return new, est


# -------------------------------------------------------------------------- controller

def controller_init(p: Members) -> Dict[str, np.ndarray]:
    """Return the controller states after ``reset`` (all zero): x_d2, x_d2', u, LTRO estimates."""
    n = p.n
    z = {name: np.zeros(n) for name in ('xd2', 'xd2d', 'u', 'xd2dd', 'udot')}
    if p.mode == 'dsmc_ltro':
        z.update({'X1': [np.zeros(n)] * 3, 'X2': [np.zeros(n)] * 2,
                  'X1d': [np.zeros(n)] * 3, 'X2d': [np.zeros(n)] * 2})
    return z


def controller_update(t: float, h: Optional[float], z: Dict[str, np.ndarray],
                      x1: np.ndarray, x2: np.ndarray, est: Optional[Dict[str, np.ndarray]],
                      p: Members):
    """One controller step of ``p.mode`` (``Controller.step``, the kernels of the laws).

    Returns
    -------
    (dict, dict)
        New state and the outputs ``v`` and the internals of ``topics.internals_layout``
        (``u, udot, xd2, xd2_dot, xd2_ddot, s1, s2`` and in dsmc_ltro the X-hats).
    """
    a1, a2, h1, h2 = p.a1, p.a2, p.h1, p.h2
    sw = kernels.switch_function(p.switching, p.width, OPS)
    new = dict(z)
    if p.mode == 'smc':
        xd2 = z['xd2'] + h * z['xd2d'] if h is not None else z['xd2']
        s1, xd2_dot, s2, u = kernels.smc_law(
            est['xh1'], est['xh2'], est['g1'], est['g2'], est['g1d'], xd2, p.k[:, 0],
            p.k[:, 1], p.lam[:, 0], h1, h2, a1, a2, sw)
        if h is None:
            udot = xd2_ddot = np.zeros(p.n)
        else:
            udot = (u - z['u']) / h
            xd2_ddot = (xd2_dot - z['xd2d']) / h
        new.update(xd2=xd2, xd2d=xd2_dot, u=u)
        out = {'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2_dot, 'xd2_ddot': xd2_ddot,
               's1': s1, 's2': s2}
    else:
        if h is not None:
            xd2 = z['xd2'] + h * z['xd2d']
            xd2d = z['xd2d'] + h * z['xd2dd']
            u = z['u'] + h * z['udot']
        else:
            xd2, xd2d, u = z['xd2'], z['xd2d'], z['u']
        aw = p.v_max > 0.0
        if aw.any():
            u, u_hi, u_lo = kernels.clamp_u(u, x1, x2, a1, a2, p.v_max, aw, OPS)
        k1, k2, k3 = p.k[:, 0], p.k[:, 1], p.k[:, 2]
        lam1, lam2 = p.lam[:, 0], p.lam[:, 1]
        if p.mode == 'dsmc':
            _, s1, xd2dd, s2, udot = kernels.dsmc_law(
                est['xh1'], est['xh2'], est['g1'], est['g2'], est['g1d'], est['g2d'],
                est['g1dd'], xd2, xd2d, u, k1, k2, k3, lam1, lam2, h1, h2, a1, a2, sw)
            out = {}
        else:
            X1, X2 = z['X1'], z['X2']
            if h is not None:
                X1 = [X1[i] + h * z['X1d'][i] for i in range(3)]
                X2 = [X2[i] + h * z['X2d'][i] for i in range(2)]
            s1, xd2dd, s2, udot, X1d, X2d = kernels.ltro_law(
                x1, x2, X1, X2, xd2, xd2d, u, k1, k2, k3, lam1, lam2,
                tuple(p.L1[:, i] for i in range(3)), tuple(p.L2[:, i] for i in range(2)),
                h1, h2, a1, a2, sw)
            new.update(X1=X1, X2=X2, X1d=list(X1d), X2d=list(X2d))
            out = {'X1hat0': X1[0], 'X1hat1': X1[1], 'X1hat2': X1[2], 'X2hat0': X2[0],
                   'X2hat1': X2[1]}
        udot_state = udot
        if aw.any():
            udot_state = kernels.freeze_udot(u, udot, u_hi, u_lo, aw, OPS)
        new.update(xd2=xd2, xd2d=xd2d, u=u, xd2dd=xd2dd, udot=udot_state)
        out = dict({'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2d, 'xd2_ddot': xd2dd,
                    's1': s1, 's2': s2}, **out)
    v = kernels.plant_input(x1, x2, u, a1, a2)
    # finiteness is judged before the saturation (Controller._output): v_max must not
    # turn an inf into a command
    out['v_unsaturated'] = v
    out['v'] = kernels.bound(v, p.v_max, OPS)
    return new, out


# ----------------------------------------------------------------------------- metrics

class MetricsAccumulator:
    """The offline metrics of metrics.md (:data:`METRIC_KEYS`), accumulated per step.

    Same definitions as :func:`metrics.compute_metrics` on the full columns (the tail is
    t >= t0 + T/2, reach times use the band |s| <= REACH_BAND); sums are accumulated in
    step order, so they differ from compute_metrics' pairwise sums by rounding only.
    The true surfaces (``s1_true_tail_max``, ``s2_true_tail_max``) need g1' at a sample,
    a central difference of the recorded g1 (one-sided at the ends, as numpy.gradient),
    so they are evaluated one step late.
    """

    def __init__(self, p: Members, t: np.ndarray, duration: float):
        n = p.n
        self.p = p
        self.t = t
        self.steps = t.size
        self.duration = duration
        self.t_tail = float(t[0]) + 0.5 * duration
        self.ltro = p.mode == 'dsmc_ltro'
        self.edges = np.append(t, t[0] + duration)
        z = np.zeros(n)
        self.y_tail_max = np.full(n, -np.inf)
        self.y_iae = z.copy()
        self.s1_tail = np.full(n, -np.inf)
        self.s2_tail = np.full(n, -np.inf)
        self.s1_out = np.full(n, -1)
        self.s2_out = np.full(n, -1)
        self.v_tv = z.copy()
        self.u_tv = z.copy()
        self.v_max = np.full(n, -np.inf)
        self.obs_err = np.full(n, -np.inf)
        self.gsq = z.copy()
        self.ntail = 0
        self.s1t = np.full(n, -np.inf)
        self.s2t = np.full(n, -np.inf)
        self._prev = None       # previous sample's v, u (tail total variation)
        self._hist = []         # the last two samples for the true surfaces

    def add(self, k: int, row: Dict[str, np.ndarray]) -> None:
        """Account for sample k (``row``: the samples.csv columns at t_k)."""
        t = self.t[k]
        x1, x2, v, u = row['x1'], row['x2'], row['v'], row['u']
        a1 = np.abs(x1)
        self.y_iae += a1 * (self.edges[k + 1] - self.edges[k])
        self.v_max = np.maximum(self.v_max, np.abs(v))
        for name, acc in (('s1', self.s1_out), ('s2', self.s2_out)):
            out = ~(np.abs(row[name]) <= REACH_BAND)
            acc[out] = k
        tail = t >= self.t_tail
        if tail:
            self.y_tail_max = np.maximum(self.y_tail_max, a1)
            self.s1_tail = np.maximum(self.s1_tail, np.abs(row['s1']))
            self.s2_tail = np.maximum(self.s2_tail, np.abs(row['s2']))
            if self._prev is not None:
                self.v_tv += np.abs(v - self._prev[0])
                self.u_tv += np.abs(u - self._prev[1])
            self._prev = (v, u)
            if self.ltro:
                xh1, xh2 = row['X1hat0'], row['X2hat0']
                gh1, gh2 = row['X1hat1'] - x2, row['X2hat1'] - v
            else:
                xh1, xh2, gh1, gh2 = row['x1hat'], row['x2hat'], row['g1hat'], row['g2hat']
            err = np.maximum(np.abs(x1 - xh1), np.abs(x2 - xh2))
            self.obs_err = np.maximum(self.obs_err, err)
            e1, e2 = row['g1'] - gh1, row['g2'] - gh2
            self.gsq += e1 * e1 + e2 * e2
            self.ntail += 1
        keep = {c: row[c] for c in ('x1', 'x2', 'g1', 'g2', 'v', 'xd2', 'xd2_dot')}
        self._hist.append((k, keep))
        if len(self._hist) == 3:
            self._true(1)
            self._hist.pop(0)
        elif k == 1:
            self._true(0)

    def _true(self, i: int) -> None:
        """Compute true surfaces at the sample self._hist[i] (g1' by numpy.gradient's formula)."""
        k, r = self._hist[i]
        t = self.t
        g1 = r['g1']
        if i == 0 and k == 0:
            g1d = (self._hist[1][1]['g1'] - g1) / (t[1] - t[0])
        elif i == len(self._hist) - 1:
            g1d = (g1 - self._hist[i - 1][1]['g1']) / (t[k] - t[k - 1])
        else:
            d1, d2 = t[k] - t[k - 1], t[k + 1] - t[k]
            a = -d2 / (d1 * (d1 + d2))
            b = (d2 - d1) / (d1 * d2)
            c = d1 / (d2 * (d1 + d2))
            g1d = a * self._hist[i - 1][1]['g1'] + b * g1 + c * self._hist[i + 1][1]['g1']
        s1, s2 = true_surfaces(self.p.mode, self.p.k, self.p.lam, r['x1'], r['x2'], g1,
                               r['g2'], g1d, r['v'], r['xd2'], r['xd2_dot'])
        if t[k] >= self.t_tail:
            self.s1t = np.maximum(self.s1t, np.abs(s1))
            self.s2t = np.maximum(self.s2t, np.abs(s2))

    def result(self, freeze: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
        """Metric arrays (N,) keyed as :data:`METRIC_KEYS` (NaN where undefined)."""
        if len(self._hist) >= 2:
            self._true(len(self._hist) - 1)
            self._hist = []
        n, t = self.p.n, self.t

        def fin(a):
            return np.where(np.isfinite(a), a, np.nan)

        def reach(last):
            idx = np.minimum(last + 1, self.steps - 1)
            r = np.where(last < 0, t[0], t[idx])
            return np.where(last + 1 < self.steps, r, np.nan)

        m = {
            'duration_s': np.full(n, float(self.duration)),
            'samples': np.full(n, float(self.steps)),
            'y_tail_max': fin(self.y_tail_max), 'y_iae': self.y_iae,
            's1_tail_max': fin(self.s1_tail), 's2_tail_max': fin(self.s2_tail),
            'reach_time_s1': reach(self.s1_out), 'reach_time_s2': reach(self.s2_out),
            'v_tail_tv': self.v_tv if self.ntail >= 2 else np.full(n, np.nan),
            'u_tail_tv': self.u_tv if self.ntail >= 2 else np.full(n, np.nan),
            'v_max_abs': fin(self.v_max), 'obs_err_tail_max': fin(self.obs_err),
            'ghat_err_tail_rms': (np.sqrt(self.gsq / (2 * self.ntail)) if self.ntail
                                  else np.full(n, np.nan)),
            's1_true_tail_max': fin(self.s1t), 's2_true_tail_max': fin(self.s2t),
        }
        return {k: m[k] for k in METRIC_KEYS}


# --------------------------------------------------------------------------- the loop

@dataclass
class BatchResult:
    """What :func:`simulate` returns.

    Attributes
    ----------
    metrics : dict of str -> ndarray (N,)
        :data:`METRIC_KEYS`; NaN for a diverged member (its metrics are meaningless).
    diverged : ndarray (N,) bool
    diverged_step : ndarray (N,) int
        First step whose values went non-finite (where the scalar loop raises), -1 if none.
    signals : dict of str -> ndarray (N, steps), or None
        samples.csv columns (``record=True``); a diverged member's rows from
        ``diverged_step`` on repeat its frozen state and are not meaningful.
    """

    metrics: Dict[str, np.ndarray]
    diverged: np.ndarray
    diverged_step: np.ndarray
    signals: Optional[Dict[str, np.ndarray]] = None


def _where_tree(mask, a, b):
    """Element-wise select mask ? a : b over dicts of arrays and lists of arrays."""
    def pick(x, y):
        if isinstance(x, list):
            return [np.where(mask, xi, yi) for xi, yi in zip(x, y)]
        return np.where(mask, x, y)
    return {key: pick(a[key], b[key]) for key in a}


def simulate(p: Members, duration: float, *, record: bool = False,
             progress=None) -> BatchResult:
    """Run the batch for round(duration / dt) steps: ``loop.ClosedLoop.run`` per member.

    Parameters
    ----------
    p : Members
    duration : float
        Seconds.
    record : bool
        Also return every samples.csv column (memory N x steps x 27 floats).
    progress : callable, optional
        Called as ``progress(steps_done, steps)`` every 50 steps.
    """
    dt = p.dt
    n_steps = int(round(duration / dt))
    t_arr = np.array([k * dt for k in range(n_steps)])
    acc = MetricsAccumulator(p, t_arr, duration)
    x1, x2 = p.x0[:, 0].copy(), p.x0[:, 1].copy()
    zo, zc = observer_init(p), controller_init(p)
    vp = np.zeros(p.n)
    alive = np.ones(p.n, dtype=bool)
    dstep = np.full(p.n, -1)
    cols = columns_for(p.mode)
    rec = {c: np.empty((p.n, n_steps)) for c in cols} if record else None
    with np.errstate(all='ignore'):
        for k in range(n_steps):
            t = t_arr[k]
            h = None if k == 0 else t - t_arr[k - 1]
            g1, g2 = _g(t, x1, x2, p)
            zo_new, est = observer_update(k, t, h, zo, x1, x2, vp, p)
            zc_new, out = controller_update(t, h, zc, x1, x2, est, p)
            v = out['v']
            n1, n2 = plant_step(t, x1, x2, v, dt, p)
            ok = (np.isfinite(n1) & np.isfinite(n2) & np.isfinite(v)
                  & np.isfinite(est['W']).all(axis=0))
            for key in ('xh1', 'xh2', 'g1', 'g2', 'g1d', 'g2d', 'g1dd', 'g2dd'):
                ok &= np.isfinite(est[key])
            for val in out.values():
                ok &= np.isfinite(val)
            fresh = alive & ~ok
            dstep[fresh] = k
            alive &= ok
            row = {'t': np.full(p.n, t), 'x1': x1, 'x2': x2, 'x1hat': est['xh1'],
                   'x2hat': est['xh2'], 'g1': g1, 'g2': g2, 'g1hat': est['g1'],
                   'g2hat': est['g2'], 'g1hat_dot': est['g1d'], 'g2hat_dot': est['g2d'],
                   'g1hat_ddot': est['g1dd'], 'g2hat_ddot': est['g2dd']}
            for i, c in enumerate(('W11', 'W12', 'W13', 'W21', 'W22', 'W23')):
                row[c] = est['W'][i]
            row.update(out)
            acc.add(k, row)
            if rec is not None:
                for c in cols:
                    rec[c][:, k] = row[c]
            if alive.all():
                zo, zc, x1, x2, vp = zo_new, zc_new, n1, n2, v
            else:
                zo = _where_tree(alive, zo_new, zo)
                zc = _where_tree(alive, zc_new, zc)
                x1 = np.where(alive, n1, x1)
                x2 = np.where(alive, n2, x2)
                vp = np.where(alive, v, vp)
            if progress is not None and (k % 50 == 49 or k == n_steps - 1):
                progress(k + 1, n_steps)
        m = acc.result()
    diverged = dstep >= 0
    for key in m:
        m[key] = np.where(diverged, np.nan, m[key])
    return BatchResult(m, diverged, dstep, rec)


def replace_all(seq, **changes):
    """[dataclasses.replace(s, **changes) for s in seq] (a helper for building batches)."""
    return [dataclasses.replace(s, **changes) for s in seq]
