"""The closed loop in array form: N runs advance together over a leading batch axis.

The update functions are pure, in the manner of python-control's ``nlsys``
``updfcn(t, x, u, params)``: they take the time, a state (a dict of arrays of shape
(N, ...)), the inputs and the per-member parameters (a :class:`Members`) and return
the next state and the outputs, without touching their arguments. The equations are
those of :mod:`.kernels`, the same functions the scalar classes (:mod:`.plant`,
:mod:`.observer`, :mod:`.controllers`) call with floats; here they get arrays and this
module keeps only the members' bookkeeping. Member i of a batch equals
``loop.ClosedLoop`` run with member i's parameters to rounding (tests/test_core_batch.py
pins it to 1e-9 for every mode). The scalar classes stay the nodes' implementation: they
cost ~14 us per step against ~160 us for a batch of one (numpy's per-call overhead on
length-1 arrays; bench/bench_core.py, docs/sweep.md).

Divergence: a member whose step gives a non-finite value (where the scalar loop raises
NonFiniteError) is marked diverged at that step and frozen at its last finite state; the
other members are not affected (every operation is element-wise).

Metrics are :func:`metrics.compute_metrics` along the members' axis of the recorded
columns; the members run in chunks whose columns fit :data:`CHUNK_BYTES`, so a batch of
any size needs bounded memory. ``record=True`` also returns every samples.csv column as
an (N, steps) array.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import functools
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from . import kernels, plants
from .controllers import ltro_gains
from .loop import columns_for
from .metrics import compute_metrics, OFFLINE_KEYS
from .observer import law_gain
from .params import CommonParams, ControllerParams, ObserverParams, PlantParams

__all__ = ['Members', 'members', 'plant_rhs', 'plant_step', 'observer_init',
           'observer_update', 'controller_init', 'controller_update', 'simulate',
           'BatchResult', 'METRIC_KEYS']

#: The metrics the engine computes: the offline keys of docs/metrics.md
#: (``metrics.compute_metrics`` along the runs' axis).
METRIC_KEYS = OFFLINE_KEYS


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
    g1_on: np.ndarray       # (N,) bool: mismatched g1 switched on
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
    lev_on: np.ndarray = None   # (N,) bool: derivative = levant (else difference)
    lev_L: np.ndarray = None    # (N,) levant.L
    model: np.ndarray = None    # (N,) the plant models (object array of str)
    model_params: np.ndarray = None  # (N,) each member's PlantParams.model_params (objects)

    @functools.cached_property
    def plants(self):
        """Return [(plant with array ops, mask (N,) bool or None when it is every member)].

        A plant's own parameter is a number where every member of its model has the same
        value, else an array (N,) of the members' values (the others' are its default).
        """
        names = ['improved'] if self.model is None else list(dict.fromkeys(self.model))
        parts = []
        for m in names:
            mask = None if len(names) == 1 else self.model == m
            cls = plants.resolve(m)
            values = {}
            for spec in cls.params:
                col = []
                for i in range(self.n):
                    own = self.model_params is not None and (mask is None or mask[i])
                    col.append(dict(self.model_params[i]).get(spec.name, spec.default)
                               if own else spec.default)
                values[spec.name] = col[0] if all(v == col[0] for v in col) else np.array(col)
            parts.append((cls(OPS, **values), mask))
        return parts

    def take(self, sl: slice) -> 'Members':
        """Return the members of the slice ``sl`` (same mode, switching and dt)."""
        arrays = {f.name: getattr(self, f.name)[sl] for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        return dataclasses.replace(self, n=len(range(*sl.indices(self.n))), **arrays)

    @functools.cached_property
    def functions(self):
        """Return the switched g(t, x1, x2) and f(t, x1, x2, v) of the members (kernels)."""
        on1, on2 = self.g1_on_all, self.g2_on_all
        # amplitude 0 where a member's switch is off: its g is then 0 (to the sign)
        amp1 = None if on1 is False else (
            self.g1_amp if on1 else np.where(self.g1_on, self.g1_amp, 0.0))
        amp2 = None if on2 is False else (
            self.g2_amp if on2 else np.where(self.g2_on, self.g2_amp, 0.0))
        switched, f = kernels.plant_functions(lambda t, x1, x2: _raw_g(t, x1, x2, self),
                                              amp1, amp2)

        def g(t, x1, x2):   # arrays (N,) also where a term is off for every member
            g1, g2 = switched(t, x1, x2)
            return _full(g1, x1), _full(g2, x1)
        return g, f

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
        If the lengths differ, the members do not share mode, switching and dt, or a
        member has ``predict.model`` observer (the batch has no latency predictor).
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
    for c in controllers:
        if c.predict_model != 'none':
            raise ValueError(f"members: parameter 'predict.model' = {c.predict_model!r} is "
                             'refused by the batch engine: it has no latency predictor (rule: '
                             'predict.model none; run the scalar loop with it)')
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
        g1_on=np.array([p.mismatched for p in plants]),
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
                            for o in observers]),
        lev_on=np.array([_opt(o, 'derivative', 'difference') == 'levant'
                         for o in observers]),
        lev_L=arr([_opt(o, 'levant_L', 1.0) for o in observers]),
        model=np.array([p.model for p in plants], dtype=object),
        model_params=_objects([p.model_params for p in plants]))


def _objects(items) -> np.ndarray:
    """Return an object array (N,) holding ``items`` as they are (tuples stay tuples)."""
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):
        out[i] = item
    return out


def _opt(o, name, default=0.0):
    # getattr: also takes an ObserverParams-like object of a study script
    return getattr(o, name, default)


# ------------------------------------------------------------------------------ plant

OPS = kernels.ARRAY


def _raw_g(t, x1, x2, p: Members):
    """Return each member's plant g (before the switches), arrays (N,)."""
    parts = p.plants
    if len(parts) == 1:
        g1, g2 = parts[0][0].g(t, x1, x2)
    else:   # several models in one batch: each evaluated on all, then selected
        g1 = g2 = 0.0
        for plant, mask in parts:
            a, b = plant.g(t, x1, x2)
            g1, g2 = np.where(mask, a, g1), np.where(mask, b, g2)
    return _full(g1, x1), _full(g2, x1)


def _full(a, like: np.ndarray) -> np.ndarray:
    """Return ``a`` as an array of the members' shape (a plant term may be a constant).

    Already such an array (the common case): ``a`` itself, no copy on the RK4 path.
    """
    if type(a) is np.ndarray and a.shape == like.shape:
        return a
    return a + np.zeros_like(like)


def _g(t, x1, x2, p: Members):
    """Return the true (g1, g2) of each member: its plant with its switches and scales."""
    return p.functions[0](t, x1, x2)


def plant_rhs(t: float, x1: np.ndarray, x2: np.ndarray, v: np.ndarray, p: Members):
    """Evaluate x' = f(t, x, v) of Eq. 1 with each member's plant: (x1', x2')."""
    return p.functions[1](t, x1, x2, v)


def plant_step(t: float, x1: np.ndarray, x2: np.ndarray, v: np.ndarray, dt: float,
               p: Members):
    """One classical RK4 step with v held (as ``PlantModel.step_floats``)."""
    return kernels.rk4(p.functions[1], t, x1, x2, v, dt)


# --------------------------------------------------------------------------- observer

def observer_init(p: Members) -> Dict[str, np.ndarray]:
    """Observer state after ``reset``: xhat = xhat0, W = 0 (Eq. 13)."""
    n = p.n
    z = np.zeros(n)
    return {'xh1': p.xhat0[:, 0].copy(), 'xh2': p.xhat0[:, 1].copy(),
            'W': [z] * 6, 'Wd': [z] * 6, 's0': z, 's1': z, 's2': z,
            'xp1': z, 'xp2': z, 'vprev': z, 'hprev': z, 'lz0': [z] * 6, 'lz1': [z] * 6}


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
        lz0, lz1 = z['lz0'], z['lz1']
        if p.lev_on is not None and p.lev_on.any():    # derivative: levant where it is on
            on = p.lev_on
            lev = [kernels.levant_step(lz0[i], lz1[i], Wd[i], h, p.lev_L, OPS)
                   for i in range(6)]
            lz0 = [np.where(on, lev[i][0], 0.0) for i in range(6)]
            lz1 = [np.where(on, lev[i][1], 0.0) for i in range(6)]
            Wdd = [np.where(on, lz1[i], Wdd[i]) for i in range(6)]
    else:
        Wdd = [np.zeros(p.n)] * 6
        lz0, lz1 = z['lz0'], z['lz1']
        if p.lev_on is not None and p.lev_on.any():
            lz0 = [np.where(p.lev_on, Wd[i], 0.0) for i in range(6)]
    g1, g2, g1d, g2d, g1dd, g2dd = kernels.ghat_derivatives(W, Wd, Wdd, sig, x2, vp, vdot)
    if p.gd_max.any():      # the bounds where they are on (> 0)
        on = p.gd_max > 0.0
        g1d = np.where(on, OPS.clip(g1d, -p.gd_max, p.gd_max), g1d)
        g2d = np.where(on, OPS.clip(g2d, -p.gd_max, p.gd_max), g2d)
    if p.gdd_max.any():
        on = p.gdd_max > 0.0
        g1dd = np.where(on, OPS.clip(g1dd, -p.gdd_max, p.gdd_max), g1dd)
        g2dd = np.where(on, OPS.clip(g2dd, -p.gdd_max, p.gdd_max), g2dd)
    new = {'xh1': xh1, 'xh2': xh2, 'W': W, 'Wd': Wd, 's0': sig[0], 's1': sig[1],
           's2': np.full(p.n, sig[2]), 'xp1': x1, 'xp2': x2,
           'vprev': vp if h is not None else z['vprev'],
           'hprev': np.full(p.n, h) if h is not None else z['hprev'], 'lz0': lz0, 'lz1': lz1}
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
            clamped, u_hi, u_lo = kernels.clamp_u(u, x1, x2, a1, a2, p.v_max, OPS)
            u = np.where(aw, clamped, u)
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
            udot_state = np.where(aw, kernels.freeze_udot(u, udot, u_hi, u_lo, OPS), udot)
        new.update(xd2=xd2, xd2d=xd2d, u=u, xd2dd=xd2dd, udot=udot_state)
        out = dict({'u': u, 'udot': udot, 'xd2': xd2, 'xd2_dot': xd2d, 'xd2_ddot': xd2dd,
                    's1': s1, 's2': s2}, **out)
    v = kernels.plant_input(x1, x2, u, a1, a2)
    # finiteness is judged before the saturation (Controller._output): v_max must not
    # turn an inf into a command
    out['v_unsaturated'] = v
    sat = p.v_max > 0.0
    out['v'] = np.where(sat, OPS.clip(v, -p.v_max, p.v_max), v) if sat.any() else v
    return new, out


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


#: The samples.csv columns :func:`compute_metrics` reads, per mode.
_METRIC_COLUMNS = ('x1', 'x2', 's1', 's2', 'u', 'v', 'g1', 'g2', 'xd2', 'xd2_dot')
_ESTIMATE_COLUMNS = {False: ('x1hat', 'x2hat', 'g1hat', 'g2hat'),
                     True: ('X1hat0', 'X2hat0', 'X1hat1', 'X2hat1')}

#: Memory for the recorded columns of one chunk of members (:func:`simulate`).
CHUNK_BYTES = 256 * 2 ** 20


def simulate(p: Members, duration: float, *, record: bool = False,
             progress=None) -> BatchResult:
    """Run the batch for round(duration / dt) steps: ``loop.ClosedLoop.run`` per member.

    The members advance in chunks whose recorded columns fit :data:`CHUNK_BYTES` (the
    metrics need every sample), so a batch of any size runs in bounded memory.

    Parameters
    ----------
    p : Members
    duration : float
        Seconds.
    record : bool
        Also return every samples.csv column (memory N x steps x 27 floats).
    progress : callable, optional
        Called as ``progress(member_steps_done, member_steps)`` every 50 steps
        (steps x chunks in all).
    """
    n_steps = int(round(duration / p.dt))
    cols = (columns_for(p.mode) if record else
            _METRIC_COLUMNS + _ESTIMATE_COLUMNS[p.mode == 'dsmc_ltro'])
    size = max(1, min(p.n, CHUNK_BYTES // max(1, n_steps * len(cols) * 8)))
    starts = range(0, p.n, size)
    parts = []
    for i, start in enumerate(starts):
        def step_progress(k, steps, i=i):
            progress(i * steps + k, len(starts) * steps)
        parts.append(_simulate_chunk(p.take(slice(start, start + size)), duration, n_steps,
                                     cols, step_progress if progress else None))
    signals = None
    if record:
        signals = ({c: np.concatenate([r.signals[c] for r in parts]) for c in cols}
                   if len(parts) > 1 else parts[0].signals)
    return BatchResult(
        {k: np.concatenate([r.metrics[k] for r in parts]) for k in METRIC_KEYS},
        np.concatenate([r.diverged for r in parts]),
        np.concatenate([r.diverged_step for r in parts]), signals)


def _simulate_chunk(p: Members, duration: float, n_steps: int, cols, progress):
    dt = p.dt
    t_arr = np.array([k * dt for k in range(n_steps)])
    x1, x2 = p.x0[:, 0].copy(), p.x0[:, 1].copy()
    zo, zc = observer_init(p), controller_init(p)
    vp = np.zeros(p.n)
    alive = np.ones(p.n, dtype=bool)
    dstep = np.full(p.n, -1)
    # (steps, N): a step writes one contiguous row per column
    rec = {c: np.empty((n_steps, p.n)) for c in cols}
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
            row = {'t': t, 'x1': x1, 'x2': x2, 'x1hat': est['xh1'],
                   'x2hat': est['xh2'], 'g1': g1, 'g2': g2, 'g1hat': est['g1'],
                   'g2hat': est['g2'], 'g1hat_dot': est['g1d'], 'g2hat_dot': est['g2d'],
                   'g1hat_ddot': est['g1dd'], 'g2hat_ddot': est['g2dd']}
            for i, c in enumerate(('W11', 'W12', 'W13', 'W21', 'W22', 'W23')):
                row[c] = est['W'][i]
            row.update(out)
            for c in cols:
                rec[c][k] = row[c]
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
        # (N, steps) in C order, one column at a time: a member's samples contiguous, so
        # that the sums of compute_metrics do not depend on the neighbours
        for c in cols:
            rec[c] = np.ascontiguousarray(rec[c].T)
        m = compute_metrics(dict(rec, t=t_arr), p.mode, duration=duration,
                            gains={'k': p.k, 'lam': p.lam})
    diverged = dstep >= 0
    metrics = {key: np.where(diverged, np.nan, m[key]) for key in METRIC_KEYS}
    return BatchResult(metrics, diverged, dstep, rec)


def replace_all(seq, **changes):
    """[dataclasses.replace(s, **changes) for s in seq] (a helper for building batches)."""
    return [dataclasses.replace(s, **changes) for s in seq]
