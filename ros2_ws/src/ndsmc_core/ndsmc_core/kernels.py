"""The equations of the loop, written once for floats and for arrays.

Every function here is pure: it takes the values it needs and returns new ones. The
scalar classes (:mod:`.plant`, :mod:`.observer`, :mod:`.controllers`) call them with
Python floats and :data:`SCALAR`; the batch engine (:mod:`.batch`) calls them with
arrays of shape (N,) (one element per member, per-member gains as arrays too) and
:data:`ARRAY`. An ``ops`` namespace gives the few functions whose float and array
forms differ (``tanh``, ``sign``, ``clip``, ``where``, ...); the arithmetic is the same
Python expression either way, so both perform the same floating point operations in
the same order and a batch member equals the scalar loop to rounding
(tests/test_core_batch.py), while the scalar path keeps its speed (no numpy call on a
float, bench/bench_core.py).

What stays with the callers is bookkeeping: the state they keep between steps, the
checks that name a bad input, and, in the batch, which members are still alive.

Equations (docs/method.md): the plant's normal form Eq. 1 and RK4 (the plants' g are
in :mod:`.plants`); the neural observer
Eq. 13-17 in the semi-implicit form of :mod:`.observer`; SMC Eq. 31-39, DSMC Eq. 45-55,
DSMC with the LTRO Eq. 61-77; the reaching laws' switching functions; the anti-windup
under v_max; the plant input of Eq. 4.
"""

from __future__ import annotations

import math
import types

import numpy as np

__all__ = ['SCALAR', 'ARRAY', 'plant_functions', 'rk4', 'sigma', 'ghat', 'model_rate',
           'observer_predict', 'predict_state', 'weight_rate', 'weight_step', 'weight_rate_diff',
           'levant_step', 'ghat_derivatives', 'switch_function', 'smc_law', 'dsmc_law', 'ltro_law',
           'clamp_u', 'freeze_udot', 'plant_input']


# ------------------------------------------------------------------------------- ops

def _sign(s):
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


def _clip(x, lo, hi):
    return hi if x > hi else (lo if x < lo else x)


def _where(cond, a, b):
    return a if cond else b


def _libm_tanh(a):
    """Compute tanh element-wise by ``math.tanh`` (libm), bit-equal to the scalar path.

    numpy's own SIMD tanh differs from libm in the last bit for ~30 % of arguments
    (measured), and one ulp flips sign(s) where the SMC surface s2 sits exactly on 0:
    the runs then part by h2 dt per step. sin, cos and sqrt are bit-equal in both.
    """
    if np.ndim(a) == 0:
        return math.tanh(float(a))
    a = np.asarray(a, dtype=float)
    return np.fromiter(map(math.tanh, a.ravel().tolist()), float,
                       count=a.size).reshape(a.shape)


#: The float form of the ops: Python floats, libm through :mod:`math` (the nodes' fast
#: path). Namespaces, not classes: an instance attribute is found without the descriptor
#: protocol of a class's staticmethod, a few tens of ns on every call of the step.
SCALAR = types.SimpleNamespace(sin=math.sin, cos=math.cos, tanh=math.tanh, sqrt=math.sqrt,
                               sign=_sign, clip=_clip, where=_where)
#: The array form of the ops: numpy arrays (the batch engine); tanh by libm (see
#: :func:`_libm_tanh`).
ARRAY = types.SimpleNamespace(sin=np.sin, cos=np.cos, tanh=_libm_tanh, sqrt=np.sqrt,
                              sign=np.sign, clip=np.clip, where=np.where)


# ----------------------------------------------------------------------------- plant

def plant_functions(g, amp1, amp2):
    """Return the plant's switched g(t, x1, x2) and its f(t, x1, x2, v) of Eq. 1.

    ``g`` is a plant's :meth:`~ndsmc_core.plants.Plant.g`; ``amp1`` / ``amp2`` multiply
    g1 / g2 (``mismatched_scale`` / ``matched_scale``), None switches the term off (an
    exact 0). f is the normal form x1' = x2 + g1, x2' = v + g2; it repeats the switching
    of g inline because :func:`rk4` calls it four times per step on the nodes' path (one
    call less per evaluation).
    """
    def switched(t, x1, x2):
        g1, g2 = g(t, x1, x2)
        return (0.0 if amp1 is None else amp1 * g1, 0.0 if amp2 is None else amp2 * g2)

    def f(t, x1, x2, v):
        g1, g2 = g(t, x1, x2)
        return (x2 + (0.0 if amp1 is None else amp1 * g1),
                v + (0.0 if amp2 is None else amp2 * g2))
    return switched, f


def rk4(f, t, x1, x2, v, dt):
    """One classical RK4 step of x' = f(t, x1, x2, v) with v held: (x1, x2) at t + dt."""
    h2 = 0.5 * dt
    k1a, k1b = f(t, x1, x2, v)
    k2a, k2b = f(t + h2, x1 + h2 * k1a, x2 + h2 * k1b, v)
    k3a, k3b = f(t + h2, x1 + h2 * k2a, x2 + h2 * k2b, v)
    k4a, k4b = f(t + dt, x1 + dt * k3a, x2 + dt * k3b, v)
    w = dt / 6.0
    return (x1 + w * (k1a + 2.0 * k2a + 2.0 * k3a + k4a),
            x2 + w * (k1b + 2.0 * k2b + 2.0 * k3b + k4b))


def plant_input(x1, x2, u, a1, a2):
    """Return the plant input of Eq. 4: v = -a1 x1 - a2 x2 + u."""
    return -a1 * x1 - a2 * x2 + u


# -------------------------------------------------------------------------- observer

def sigma(x1, x2, t, ops):
    """Return the regressor tanh(xbar), xbar = [x1, x2, t] (Eq. 10): three values."""
    return ops.tanh(x1), ops.tanh(x2), ops.tanh(t)


def ghat(W, s0, s1, s2):
    """Return ghat = W sigma (Eq. 13), W row-major as 6 values: (ghat1, ghat2)."""
    return W[0] * s0 + W[1] * s1 + W[2] * s2, W[3] * s0 + W[4] * s1 + W[5] * s2


def model_rate(x1, x2, u, g1, g2, a1, a2):
    """Return the observer's model x' = A x + B u + ghat (Eq. 13): two values."""
    return x2 + g1, -a1 * x1 - a2 * x2 + u + g2


def observer_predict(xh1, xh2, W, sig, u, h, a1, a2, inj=None, xp1=None, xp2=None):
    """Predict xhat over h by forward Euler: xhat' = A xhat + B u + W sigma (Eq. 13).

    ``sig`` and ``W`` are those of the previous stamp, u the input held. With the output
    injection gain ``inj`` (None: off) the term l (x_prev - xhat) is added.
    """
    g1, g2 = ghat(W, *sig)
    d1, d2 = model_rate(xh1, xh2, u, g1, g2, a1, a2)
    if inj is None:
        return xh1 + h * d1, xh2 + h * d2
    return (xh1 + h * (d1 + inj * (xp1 - xh1)),
            xh2 + h * (d2 + inj * (xp2 - xh2)))


def predict_state(x1, x2, v, g1, g2, tau, n, a1, a2):
    """Return (x1, x2) predicted tau ahead under the command v in force (docs/method.md).

    The observer's model :func:`model_rate` with ghat held at its last estimate and the
    plant input v held (u = v + a1 x1 + a2 x2, Eq. 4), integrated by ``n`` forward Euler
    sub-steps of tau / n: the controllers' latency predictor (``predict.model``).
    """
    h = tau / n
    for _ in range(n):
        d1, d2 = model_rate(x1, x2, v + a1 * x1 + a2 * x2, g1, g2, a1, a2)
        x1, x2 = x1 + h * d1, x2 + h * d2
    return x1, x2


def weight_rate(e1, e2, sig, W, K, rho, ops):
    """Return W' = m sigma^T - rho |xtil| W with m = K xtil (Eq. 7, 17): 6 values.

    K is the law's 2x2 gain row-major (``observer.law_gain``).
    """
    s0, s1, s2 = sig
    rn = rho * ops.sqrt(e1 * e1 + e2 * e2)
    m1, m2 = K[0] * e1 + K[1] * e2, K[2] * e1 + K[3] * e2
    return [m1 * s0 - rn * W[0], m1 * s1 - rn * W[1], m1 * s2 - rn * W[2],
            m2 * s0 - rn * W[3], m2 * s1 - rn * W[4], m2 * s2 - rn * W[5]]


def weight_step(W, Wd, h, w_max, ops):
    """Return W + h W', projected onto ||W||_F <= w_max (None: no projection)."""
    # six explicit terms, no comprehension: one frame less per step on the scalar path
    W = [W[0] + h * Wd[0], W[1] + h * Wd[1], W[2] + h * Wd[2],
         W[3] + h * Wd[3], W[4] + h * Wd[4], W[5] + h * Wd[5]]
    if w_max is None:
        return W
    wn = ops.sqrt(((((W[0] * W[0] + W[1] * W[1]) + W[2] * W[2]) + W[3] * W[3])
                   + W[4] * W[4]) + W[5] * W[5])
    on = (w_max > 0.0) & (wn > w_max)
    c = w_max / ops.where(on, wn, 1.0)
    return [ops.where(on, w * c, w) for w in W]


def weight_rate_diff(Wd, Wd_prev, h):
    """Return W'' as the one-step difference (W'_k - W'_{k-1}) / h (observer.py)."""
    return [(Wd[0] - Wd_prev[0]) / h, (Wd[1] - Wd_prev[1]) / h, (Wd[2] - Wd_prev[2]) / h,
            (Wd[3] - Wd_prev[3]) / h, (Wd[4] - Wd_prev[4]) / h, (Wd[5] - Wd_prev[5]) / h]


#: Levant's gains of the first-order robust exact differentiator (Levant 2003, n = 1).
LEVANT_LAM0, LEVANT_LAM1 = 1.1, 1.5


def levant_step(z0, z1, f, h, L, ops):
    """Return (z0, z1) after one implicit step of Levant's differentiator of f (method.md).

    Continuous: z0' = -lam1 L^(1/2) |e|^(1/2) sign(e) + z1, z1' = -lam0 L Sign(e),
    e = z0 - f, with the Lipschitz bound L of f''. Implicit (backward) Euler over the
    measured step h with the sign set-valued, solved in closed form: p = z0 + h z1 - f_k
    is the predicted error; if |p| <= b = h^2 lam0 L, then e = 0 and z1 = z1 - p / h
    (the backward difference of the sliding phase, exact on a line); else e has the sign
    of p with |e|^(1/2) = r, r^2 + a r = |p| - b (a = h lam1 L^(1/2)) and z1 changes by
    -h lam0 L sign(p). Works on floats and arrays (``ops``, the same arithmetic).
    """
    p = z0 + h * z1 - f
    b = h * h * LEVANT_LAM0 * L
    a = h * LEVANT_LAM1 * ops.sqrt(L)
    ap = abs(p)
    inside = ap <= b
    d = ops.where(inside, 0.0, ap - b)
    r = 2.0 * d / (ops.sqrt(a * a + 4.0 * d) + a)   # the root of r^2 + a r = d, >= 0
    sg = ops.sign(p)
    z1n = ops.where(inside, z1 - p / h, z1 - h * LEVANT_LAM0 * L * sg)
    return f + sg * r * r, z1n


def ghat_derivatives(W, Wd, Wdd, sig, x2, vp, vdot):
    """Return ghat, ghat' and ghat'' at a stamp (docs/method.md, "Estimated uncertainty").

    x' = [x2 + ghat1, v + ghat2] from the model with the measured state and the held
    command v = ``vp``, sigma' = (1 - sigma^2) xbar', sigma'' = -2 sigma sigma' xbar' +
    (1 - sigma^2) xbar'' with x'' = [x2' + ghat1', v' + ghat2'] (v' = ``vdot``).

    Returns
    -------
    tuple
        (g1, g2, g1', g2', g1'', g2'').
    """
    s0, s1, s2 = sig
    g1, g2 = ghat(W, s0, s1, s2)
    z0, z1 = x2 + g1, vp + g2
    c0, c1, c2 = 1.0 - s0 * s0, 1.0 - s1 * s1, 1.0 - s2 * s2
    sd0, sd1, sd2 = c0 * z0, c1 * z1, c2
    g1d = (Wd[0] * s0 + Wd[1] * s1 + Wd[2] * s2) + (W[0] * sd0 + W[1] * sd1 + W[2] * sd2)
    g2d = (Wd[3] * s0 + Wd[4] * s1 + Wd[5] * s2) + (W[3] * sd0 + W[4] * sd1 + W[5] * sd2)
    zz0, zz1 = z1 + g1d, vdot + g2d
    sdd0 = -2.0 * s0 * sd0 * z0 + c0 * zz0
    sdd1 = -2.0 * s1 * sd1 * z1 + c1 * zz1
    sdd2 = -2.0 * s2 * sd2  # xbar3'' = 0
    g1dd = (Wdd[0] * s0 + Wdd[1] * s1 + Wdd[2] * s2
            + 2.0 * (Wd[0] * sd0 + Wd[1] * sd1 + Wd[2] * sd2)
            + W[0] * sdd0 + W[1] * sdd1 + W[2] * sdd2)
    g2dd = (Wdd[3] * s0 + Wdd[4] * s1 + Wdd[5] * s2
            + 2.0 * (Wd[3] * sd0 + Wd[4] * sd1 + Wd[5] * sd2)
            + W[3] * sdd0 + W[4] * sdd1 + W[5] * sdd2)
    return g1, g2, g1d, g2d, g1dd, g2dd


# ------------------------------------------------------------------------ controllers

def switch_function(kind, width, ops):
    """Return sw(s) of the reaching laws: sign(s), sat(s / width) or tanh(s / width)."""
    if kind == 'sign':
        return ops.sign
    if kind == 'sat':
        clip = ops.clip

        def sat(s):
            return clip(s / width, -1.0, 1.0)
        return sat
    tanh = ops.tanh

    def smooth(s):
        return tanh(s / width)
    return smooth


def smc_law(xh1, xh2, g1, g2, g1d, xd2, k1, k2, lam1, h1, h2, a1, a2, sw):
    """SMC with x2 as virtual input (Eq. 31-39): (s1, x_d2', s2, u).

    ::

        s1 = k1 xhat1 + k2 (x_d2 + ghat1)                                   (Eq. 31)
        x_d2' = -ghat1' - (k1/k2)(x_d2 + ghat1) - (h1/k2) s1 - (h2/k2) sw(s1)  (Eq. 33)
        s2 = lam1 (xhat2 - x_d2)                                            (Eq. 35)
        u = -(ghat2 - a1 xhat1 - a2 xhat2 - x_d2') - (h1/lam1) s2 - (h2/lam1) sw(s2)
    """
    s1 = k1 * xh1 + k2 * (xd2 + g1)
    xd2_dot = -g1d - (k1 / k2) * (xd2 + g1) - (h1 / k2) * s1 - (h2 / k2) * sw(s1)
    s2 = lam1 * (xh2 - xd2)
    u = -(g2 - a1 * xh1 - a2 * xh2 - xd2_dot) - (h1 / lam1) * s2 - (h2 / lam1) * sw(s2)
    return s1, xd2_dot, s2, u


def dsmc_law(xh1, xh2, g1, g2, g1d, g2d, g1dd, xd2, xd2d, u, k1, k2, k3, lam1, lam2, h1,
             h2, a1, a2, sw):
    """DSMC (Eq. 45-55): (xhat2', s1, x_d2'', s2, u').

    ::

        xhat2' = u + ghat2 - a1 xhat1 - a2 xhat2
        s1 = k1 xhat1 + k2 (x_d2 + ghat1) + k3 (x_d2' + ghat1')               (Eq. 45)
        x_d2'' = -ghat1'' - (k1/k3)(x_d2 + ghat1) - (k2/k3)(x_d2' + ghat1')
                 - (h1/k3) s1 - (h2/k3) sw(s1)                               (Eq. 49)
        s2 = lam1 (xhat2 - x_d2) + lam2 (xhat2' - x_d2')                     (Eq. 51)
        u' = -(lam1/lam2)(xhat2' - x_d2') - (ghat2' - a1 (x_d2 + ghat1)
             - a2 xhat2' - x_d2'') - (h1/lam2) s2 - (h2/lam2) sw(s2)           (Eq. 55)
    """
    xh2d = u + g2 - a1 * xh1 - a2 * xh2
    s1 = k1 * xh1 + k2 * (xd2 + g1) + k3 * (xd2d + g1d)
    xd2dd = (-g1dd - (k1 / k3) * (xd2 + g1) - (k2 / k3) * (xd2d + g1d)
             - (h1 / k3) * s1 - (h2 / k3) * sw(s1))
    s2 = lam1 * (xh2 - xd2) + lam2 * (xh2d - xd2d)
    udot = (-(lam1 / lam2) * (xh2d - xd2d) - (g2d - a1 * (xd2 + g1) - a2 * xh2d - xd2dd)
            - (h1 / lam2) * s2 - (h2 / lam2) * sw(s2))
    return xh2d, s1, xd2dd, s2, udot


def ltro_law(x1, x2, X1, X2, xd2, xd2d, u, k1, k2, k3, lam1, lam2, L1, L2, h1, h2, a1,
             a2, sw):
    """DSMC with the LTRO (Eq. 61-77): (s1, x_d2'', s2, u', X1hat', X2hat').

    ::

        known = a1 a2 x1 - a1 x2 + a2^2 x2 - a2 u
        s1 = k X1hat                                                          (Eq. 70)
        x_d2'' = -(k E1 X1hat + k L1 (x1 - G1 X1hat) + h1 s1 + h2 sw(s1)) / k3
        s2 = lam (X2hat - [x_d2, x_d2'])                                      (Eq. 73)
        u' = -known - (lam E2 X2hat + lam L2 (x2 - G2 X2hat)
                       - lam [x_d2', x_d2''] + h1 s2 + h2 sw(s2)) / lam2
        X1hat' = E1 X1hat + H1 x_d2'' + L1 (x1 - G1 X1hat)                    (Eq. 63)
        X2hat' = E2 X2hat + H2 (known + u') + L2 (x2 - G2 X2hat)

    X1 = (X1hat0, X1hat1, X1hat2), X2 = (X2hat0, X2hat1); L1, L2 the LTRO gains.
    """
    X10, X11, X12 = X1
    X20, X21 = X2
    L10, L11, L12 = L1
    L20, L21 = L2
    known = a1 * a2 * x1 - a1 * x2 + a2 * a2 * x2 - a2 * u
    r1 = x1 - X10
    r2 = x2 - X20
    s1 = k1 * X10 + k2 * X11 + k3 * X12
    # k E1 X1hat = k1 X11 + k2 X12; k L1 r1
    kE1X = k1 * X11 + k2 * X12
    kL1 = k1 * L10 + k2 * L11 + k3 * L12
    xd2dd = -(kE1X + kL1 * r1 + h1 * s1 + h2 * sw(s1)) / k3
    s2 = lam1 * (X20 - xd2) + lam2 * (X21 - xd2d)
    lamE2X = lam1 * X21
    lamL2 = lam1 * L20 + lam2 * L21
    udot = -known - (lamE2X + lamL2 * r2 - (lam1 * xd2d + lam2 * xd2dd)
                     + h1 * s2 + h2 * sw(s2)) / lam2
    X1d = (X11 + L10 * r1, X12 + L11 * r1, xd2dd + L12 * r1)
    X2d = (X21 + L20 * r2, known + udot + L21 * r2)
    return s1, xd2dd, s2, udot, X1d, X2d


def clamp_u(u, x1, x2, a1, a2, v_max, ops):
    """Anti-windup, part 1: u clamped to the band where |v| <= v_max: (u, u_hi, u_lo).

    Right after u is integrated (dsmc, dsmc_ltro), beyond the band u only winds up: the
    saturated v = -a1 x1 - a2 x2 + u does not change. For v_max > 0 (callers skip it
    where the saturation is off).
    """
    base = a1 * x1 + a2 * x2
    u_hi, u_lo = base + v_max, base - v_max
    return ops.clip(u, u_lo, u_hi), u_hi, u_lo


def freeze_udot(u, udot, u_hi, u_lo, ops):
    """Anti-windup, part 2: at the band's edge u' stops integrating outwards."""
    return ops.where(((u >= u_hi) & (udot > 0.0)) | ((u <= u_lo) & (udot < 0.0)), 0.0, udot)
