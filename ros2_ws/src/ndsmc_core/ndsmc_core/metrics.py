"""Run metrics: the one implementation of docs/metrics.md.

:func:`compute_metrics` returns exactly the keys of the contract (:data:`KEYS`), JSON
safe: plain floats and ints, ``None`` where a number cannot be computed (never NaN).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Mapping, Optional

import numpy as np

__all__ = ['KEYS', 'OFFLINE_KEYS', 'REACH_BAND', 'compute_metrics', 'reach_time', 'true_surfaces',
           'surface_gains', 'segments', 'loop_latency_ms']

KEYS = (
    'mode', 'duration_s', 'samples', 'y_tail_max', 'y_iae', 's1_tail_max', 's2_tail_max',
    'reach_time_s1', 'reach_time_s2', 's1_true_tail_max', 's2_true_tail_max', 'v_tail_tv',
    'u_tail_tv', 'v_max_abs', 'obs_err_tail_max', 'ghat_err_tail_rms', 'loop_latency_ms_p50',
    'loop_latency_ms_p99', 'loop_latency_ms_max', 'period_jitter_ms_p99', 'deadline_misses',
    'messages_expected', 'messages_recorded',
)

#: The keys of a ROS run only: timing and message counts (None offline).
_RUN_KEYS = ('loop_latency_ms_p50', 'loop_latency_ms_p99', 'loop_latency_ms_max',
             'period_jitter_ms_p99', 'deadline_misses', 'messages_expected',
             'messages_recorded')

#: The offline keys: what a simulated run (the batch engine's) has.
OFFLINE_KEYS = tuple(k for k in KEYS if k not in _RUN_KEYS and k != 'mode')

#: |s| band of reach_time_s1/s2.
REACH_BAND = 0.05


def _num(x) -> Optional[float]:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _int(x) -> Optional[int]:
    return None if x is None else int(x)


def _reach(t: np.ndarray, s: np.ndarray, band: float) -> np.ndarray:
    """Return reach times along the last axis of s (NaN where the last sample is out)."""
    out = ~(np.abs(s) <= band)
    n = t.size
    last = n - 1 - np.argmax(out[..., ::-1], axis=-1)     # the last sample out
    any_out = out.any(axis=-1)
    r = np.where(any_out, t[np.minimum(last + 1, n - 1)], t[0])
    return np.where(any_out & (last + 1 >= n), np.nan, r)


def reach_time(t: np.ndarray, s: np.ndarray, band: float = REACH_BAND) -> Optional[float]:
    """First t after which |s| <= band holds to the end; None if the last sample is out."""
    t = np.asarray(t, dtype=float).reshape(-1)
    if not t.size:
        return None
    return _num(_reach(t, np.asarray(s, dtype=float).reshape(-1), band))


def surface_gains(controller_params) -> Dict[str, tuple]:
    """``{'k': ..., 'lam': ...}`` of a ControllerParams' mode (smc.k / dsmc.k, ...)."""
    smc = controller_params.mode == 'smc'
    return {'k': tuple(controller_params.smc_k if smc else controller_params.dsmc_k),
            'lam': tuple(controller_params.smc_lam if smc else controller_params.dsmc_lam)}


def true_surfaces(mode: str, k, lam, x1, x2, g1, g2, g1d, v, xd2, xd2_dot):
    """Return the controller's surfaces evaluated on the plant's true state and derivatives.

    With the recorded ground truth g (plant_sim's /plant/uncertainty), x1' = x2 + g1,
    x2' = v + g2 (v held over the step) and x1'' = x2' + g1'::

        smc:          s1 = k1 x1 + k2 x1',  s2 = lam1 (x2 - x_d2)              (Eq. 31, 35)
        dsmc, ltro:   s1 = k1 x1 + k2 x1' + k3 x1''                            (Eq. 45, 70)
                      s2 = lam1 (x2 - x_d2) + lam2 (x2' - x_d2')               (Eq. 51, 73)

    ``k`` and ``lam`` are gain vectors, or (N, n) arrays for a batch of N runs.
    """
    k = np.asarray(k, dtype=float)
    lam = np.asarray(lam, dtype=float)
    kk = [k[..., i] for i in range(k.shape[-1])]
    ll = [lam[..., i] for i in range(lam.shape[-1])]
    x1d = x2 + g1
    x2d = v + g2
    if mode == 'smc':
        return kk[0] * x1 + kk[1] * x1d, ll[0] * (x2 - xd2)
    x1dd = x2d + g1d
    return (kk[0] * x1 + kk[1] * x1d + kk[2] * x1dd,
            ll[0] * (x2 - xd2) + ll[1] * (x2d - xd2_dot))


def _nominal_dt(t: np.ndarray) -> Optional[float]:
    if t.size < 2:
        return None
    return float(np.median(np.diff(t)))


def compute_metrics(signals: Mapping[str, Any], mode: str, *, duration: Optional[float] = None,
                    t_tail: Optional[float] = None, timing: Optional[Mapping[str, Any]] = None,
                    messages_expected: Optional[int] = None,
                    messages_recorded: Optional[int] = None,
                    gains: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Every key of metrics.md from the sampled signals of one run, or of N runs at once.

    Parameters
    ----------
    signals : mapping of column name -> array
        The samples.csv columns: needs ``t, x1, s1, s2, u, v``; ``x1hat, x2hat`` (or in
        dsmc_ltro ``X1hat0, X2hat0``) for the observer error, ``g1, g2`` and
        ``g1hat, g2hat`` (dsmc_ltro: ``X1hat1, X2hat1``) for the ghat error. A key whose
        inputs are missing is None. One run: 1-D columns. N runs on the same stamps
        (the batch engine): ``t`` 1-D and the other columns (N, samples); the metrics
        are then computed along the last axis, every numeric key is an array (N,) with
        NaN where a number cannot be computed, and the timing keys are None.
    mode : str
        ``smc``, ``dsmc`` or ``dsmc_ltro``. In dsmc_ltro the observer the controller used
        is the LTRO: obs error from X1hat0, X2hat0 and ghat from it as
        g1hat = X1hat1 - x2 (X1hat1 estimates x1' = x2 + g1) and g2hat = X2hat1 - v
        (X2hat1 estimates x2' = v + g2).
    duration : float, optional
        T [s]; default t[-1] - t[0] + dt with dt the median sample interval.
    t_tail : float, optional
        Start of the tail [s]; default t[0] + T/2.
    timing : mapping, optional
        ROS runs: arrays ``t``, ``state_pub_wall``, ``command_arrival_wall`` [s, wall
        clock; NaN (or a negative value) where the command never arrived] and the nominal
        ``dt``. None (offline): latency, jitter and deadline keys are None.
    messages_expected, messages_recorded : int, optional
        Per-run totals over all recorded topics (ROS runs), passed through.
    gains : mapping, optional
        ``{'k': ..., 'lam': ...}`` of the controller's surfaces (:func:`surface_gains`).
        With it and the ground truth ``g1, g2`` plus ``x2, v, xd2, xd2_dot`` the true
        surfaces (:func:`true_surfaces`; g1' = numpy.gradient(g1, t)) give
        ``s1_true_tail_max`` and ``s2_true_tail_max``; otherwise they are None.

    Returns
    -------
    dict
        Exactly :data:`KEYS`.
    """
    t = signals.get('t') if hasattr(signals, 'get') else None
    if t is None:
        raise KeyError('compute_metrics: signals need a "t" column')
    t = np.asarray(t, dtype=float).reshape(-1)
    n = int(t.size)
    rows = ()       # the batch shape: () for one run, (N,) for N runs

    def col(name):
        nonlocal rows
        v = signals.get(name)
        if v is None:
            return None
        a = np.asarray(v, dtype=float)
        if a.ndim == 2 and a.shape[1] == n:     # N runs
            rows = a.shape[:1]
            return a
        return a.reshape(n)

    cols = {name: col(name) for name in (
        'x1', 'x2', 's1', 's2', 'u', 'v', 'x1hat', 'x2hat', 'X1hat0', 'X2hat0', 'X1hat1',
        'X2hat1', 'g1', 'g2', 'g1hat', 'g2hat', 'xd2', 'xd2_dot')}
    batch = bool(rows)
    if batch and timing is not None:
        raise ValueError('compute_metrics: timing metrics are per run (1-D columns)')
    dt = _nominal_dt(t)
    if duration is None:
        duration = (float(t[-1] - t[0]) + dt) if dt is not None else (0.0 if n else None)
    if t_tail is None:
        t_tail = (float(t[0]) + 0.5 * duration) if n else 0.0
    tail = t >= t_tail
    in_tail = bool(np.any(tail))
    nan = np.full(rows, np.nan)

    def in_tail_of(a):
        # C order: a boolean index on the last axis may return another memory layout,
        # and a sum's rounding depends on the layout (a run's metrics must not depend
        # on the runs beside it)
        return np.ascontiguousarray(a[..., tail])

    def tail_max_abs(a):
        if a is None or not in_tail:
            return nan
        return np.max(np.abs(in_tail_of(a)), axis=-1)

    def tail_tv(a):
        if a is None or np.count_nonzero(tail) < 2:
            return nan
        return np.sum(np.abs(np.diff(in_tail_of(a), axis=-1)), axis=-1)

    x1, x2, s1, s2, u, v = (cols[c] for c in ('x1', 'x2', 's1', 's2', 'u', 'v'))
    m: Dict[str, Any] = {k: nan for k in KEYS}
    m['y_tail_max'] = tail_max_abs(x1)
    if x1 is not None and n:
        # left Riemann sum of the held samples: interval k is t_{k+1} - t_k, the last
        # one reaches t[0] + T
        edges = np.append(t, t[0] + duration)
        m['y_iae'] = np.sum(np.abs(x1) * np.diff(edges), axis=-1)
    m['s1_tail_max'] = tail_max_abs(s1)
    m['s2_tail_max'] = tail_max_abs(s2)
    if n:
        m['reach_time_s1'] = _reach(t, s1, REACH_BAND) if s1 is not None else nan
        m['reach_time_s2'] = _reach(t, s2, REACH_BAND) if s2 is not None else nan
    m['v_tail_tv'] = tail_tv(v)
    m['u_tail_tv'] = tail_tv(u)
    if v is not None and n:
        m['v_max_abs'] = np.max(np.abs(v), axis=-1)

    ltro = mode == 'dsmc_ltro'
    xh1, xh2 = ((cols['X1hat0'], cols['X2hat0']) if ltro
                else (cols['x1hat'], cols['x2hat']))
    if x1 is not None and x2 is not None and xh1 is not None and xh2 is not None:
        m['obs_err_tail_max'] = tail_max_abs(np.maximum(np.abs(x1 - xh1), np.abs(x2 - xh2)))
    g1, g2 = cols['g1'], cols['g2']
    if ltro:
        X11, X21 = cols['X1hat1'], cols['X2hat1']
        gh1 = X11 - x2 if X11 is not None and x2 is not None else None
        gh2 = X21 - v if X21 is not None and v is not None else None
    else:
        gh1, gh2 = cols['g1hat'], cols['g2hat']
    if g1 is not None and g2 is not None and gh1 is not None and gh2 is not None and in_tail:
        e = np.concatenate([in_tail_of(g1 - gh1), in_tail_of(g2 - gh2)], axis=-1)
        m['ghat_err_tail_rms'] = np.sqrt(np.mean(e * e, axis=-1))

    xd2, xd2d = cols['xd2'], cols['xd2_dot']
    if (gains is not None and n >= 2 and all(a is not None for a in (x2, g1, g2, v, xd2, xd2d))
            and in_tail):
        k = np.asarray(gains['k'], dtype=float)
        lam = np.asarray(gains['lam'], dtype=float)
        if batch:   # per-run gains (N, n_k) against (N, samples) columns
            k = k.reshape(rows + (1, -1)) if k.ndim == 2 else k
            lam = lam.reshape(rows + (1, -1)) if lam.ndim == 2 else lam
        st1, st2 = true_surfaces(mode, k, lam, x1, x2, g1, g2, np.gradient(g1, t, axis=-1),
                                 v, xd2, xd2d)
        m['s1_true_tail_max'] = tail_max_abs(st1)
        m['s2_true_tail_max'] = tail_max_abs(st2)

    m['mode'] = mode
    for key in _RUN_KEYS:
        m[key] = None
    if batch:
        # arrays (N,), NaN where a number cannot be computed
        m['duration_s'] = np.full(rows, np.nan if duration is None else float(duration))
        m['samples'] = np.full(rows, float(n))
        return m
    out = {key: (_num(val) if isinstance(val, (np.ndarray, np.generic)) else val)
           for key, val in m.items()}
    out['duration_s'] = _num(duration)
    out['samples'] = n
    if timing is not None:
        out.update(_timing_metrics(timing))
    out['messages_expected'] = _int(messages_expected)
    out['messages_recorded'] = _int(messages_recorded)
    return out


def loop_latency_ms(state_pub_wall, command_arrival_wall) -> np.ndarray:
    """Per step: state publication to the arrival of its own command [ms].

    NaN where the step's command did not arrive (``command_arrival_wall`` -1 or NaN:
    the plant held another command, or none). The ``loop_latency_ms_*`` metrics are
    its percentiles over the steps whose command arrived.
    """
    pub = np.asarray(state_pub_wall, dtype=float).reshape(-1)
    arr = np.asarray(command_arrival_wall, dtype=float).reshape(-1)
    arrived = np.isfinite(arr) & (arr >= 0.0)
    return np.where(arrived, (arr - pub) * 1e3, np.nan)


def _timing_metrics(timing: Mapping[str, Any]) -> Dict[str, Any]:
    pub = np.asarray(timing['state_pub_wall'], dtype=float).reshape(-1)
    arr = np.asarray(timing['command_arrival_wall'], dtype=float).reshape(-1)
    dt = float(timing['dt'])
    arrived = np.isfinite(arr) & (arr >= 0.0)
    out: Dict[str, Any] = {}
    lat = loop_latency_ms(pub, arr)[arrived]
    if lat.size:
        out['loop_latency_ms_p50'] = float(np.percentile(lat, 50))
        out['loop_latency_ms_p99'] = float(np.percentile(lat, 99))
        out['loop_latency_ms_max'] = float(np.max(lat))
    else:
        out['loop_latency_ms_p50'] = out['loop_latency_ms_p99'] = None
        out['loop_latency_ms_max'] = None
    if pub.size >= 2:
        jit = np.abs(np.diff(pub) - dt) * 1e3
        out['period_jitter_ms_p99'] = float(np.percentile(jit, 99))
    else:
        out['period_jitter_ms_p99'] = None
    # a command is late when it had not arrived before the next state was published;
    # the last step has no next state: late only if it never arrived
    late = ~arrived
    if pub.size >= 2:
        late[:-1] |= arrived[:-1] & (arr[:-1] >= pub[1:])
    out['deadline_misses'] = int(np.count_nonzero(late))
    return out


def segments(signals: Mapping[str, Any], events, initial_mode: str, *,
             duration: Optional[float] = None, controller=None) -> list:
    """Metrics per segment between the applied changes of a run (the ``segments`` entry).

    Parameters
    ----------
    signals : mapping of column -> 1-D array
        As for :func:`compute_metrics`, the whole run.
    events : sequence of dict
        Applied changes in time order, each with ``t`` [s] and ``changes`` (name ->
        value); switches also carry ``from_mode``, ``to_mode``, ``jump`` (v_new - v_old
        at the switch stamp) and ``jump_bound`` (``controllers.switch_jump_bound``).
        ``loop.ClosedLoop.events`` and the analysis of a bag's change log give them.
    initial_mode : str
        The controller mode at the start of the run.
    duration : float, optional
        Run length T [s] (default as in :func:`compute_metrics`).
    controller : params.ControllerParams, optional
        The controller's parameters at the start of the run. With them each segment's
        surface gains are those in force in it (the start's, with every change of
        ``smc.k``, ``smc.lam``, ``dsmc.k``, ``dsmc.lam`` up to the segment applied, for
        the segment's mode), which gives ``s1_true_tail_max`` and ``s2_true_tail_max``
        per segment; without them (or when a change does not validate) they are None.

    Returns
    -------
    list of dict
        One per segment, in order: ``index``, ``t_start``, ``t_end``, ``mode``,
        ``changes`` (what was applied at ``t_start``: a list of name -> value dicts,
        empty for the first segment), ``switch`` (from_mode, to_mode, jump, jump_bound
        and ``dv`` = v_k - v_{k-1} at the switch step; None without a mode switch) and
        ``metrics``: :func:`compute_metrics` of the segment's samples in its mode (tail =
        its second half).
    """
    t = np.asarray(signals['t'], dtype=float).reshape(-1)
    if not t.size:
        return []
    t0 = float(t[0])
    if duration is None:
        duration = float(t[-1] - t0) + (_nominal_dt(t) or 0.0)
    end = t0 + duration
    bounds = [t0] + sorted({float(e['t']) for e in events if float(e['t']) > t0})
    mode = initial_mode
    ctrl = controller
    out = []
    v = np.asarray(signals['v'], dtype=float).reshape(-1) if 'v' in signals else None
    for i, start in enumerate(bounds):
        stop = bounds[i + 1] if i + 1 < len(bounds) else end
        at = [e for e in events if (float(e['t']) <= start if i == 0
                                    else float(e['t']) == start)]
        switch = None
        for e in at:
            if e.get('to_mode') and e.get('to_mode') != e.get('from_mode'):
                mode = e['to_mode']
                switch = {k: e.get(k) for k in ('from_mode', 'to_mode', 'jump', 'jump_bound')}
        sel = (t >= start - 1e-9) & (t < stop - 1e-9)
        if switch is not None and v is not None:
            k = int(np.argmax(sel)) if np.any(sel) else None
            switch['dv'] = float(v[k] - v[k - 1]) if k else None
        seg = {k: np.asarray(a)[sel] for k, a in signals.items()
               if np.ndim(a) == 1 and np.size(a) == t.size}
        ctrl = _segment_controller(ctrl, at)
        gains = None if ctrl is None else surface_gains(dataclasses.replace(ctrl, mode=mode))
        m = (compute_metrics(seg, mode, duration=stop - start, gains=gains)
             if np.any(sel) else None)
        out.append({'index': i, 't_start': start, 't_end': stop, 'mode': mode,
                    'changes': [dict(e.get('changes', {})) for e in at],
                    'switch': switch, 'metrics': m})
    return out


#: The controller parameters that set the surfaces (``surface_gains``).
_SURFACE_PARAMS = ('smc.k', 'smc.lam', 'dsmc.k', 'dsmc.lam')


def _segment_controller(ctrl, at):
    """Return ``ctrl`` with the surface-gain changes of the events ``at`` applied.

    None if ``ctrl`` is None or a change does not validate (the gains are then unknown).
    """
    if ctrl is None:
        return None
    from . import params
    for e in at:
        changes = {n: v for n, v in (e.get('changes') or {}).items() if n in _SURFACE_PARAMS}
        if not changes:
            continue
        try:
            ctrl = params.apply_changes(ctrl, changes, 'change log')
        except params.ParameterError:
            return None
    return ctrl
