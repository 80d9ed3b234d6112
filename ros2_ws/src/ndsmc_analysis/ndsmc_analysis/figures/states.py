"""Figs. 6-11: y = x1, x2 and their estimates.

Figs. 6-8 (output y = x1 and its estimate) and 9-11 (x2 and its estimate), one figure
per mode: SMC, DSMC, DSMC-LTRO. The estimate shown first is the one the controller used
(neural observer in smc/dsmc, the LTRO's X1hat0/X2hat0 in dsmc_ltro).
"""

from __future__ import annotations

from .common import (ALT_C, EST_C, heading, inset_zoom, legend, mark_tail, new_figure, REF_C,
                     tail_start, TRUE_C)

__all__ = ['used_estimate', 'output_y', 'state_x2']


def used_estimate(run, i: int):
    """(values, label) of the estimate of x_i the controller used, and the other one."""
    s = run.record
    neural = (s.get(f'x{i}hat'), f'x{i}hat, neural observer')
    if run.mode == 'dsmc_ltro':
        ltro = (s.get(f'X{i}hat0'), f'X{i}hat[0], LTRO (used)')
        return ltro, (neural[0], neural[1] + ' (not used)')
    return (neural[0], neural[1] + ' (used)'), (None, '')


def _state_figure(run, number, i: int, what: str, extra=None):
    s = run.record
    t = s['t']
    fig, ax = new_figure(1, 1, height=3.8)
    (est, est_label), (other, other_label) = used_estimate(run, i)
    series = [(s[f'x{i}'], {'color': TRUE_C, 'lw': 1.0})]
    mark_tail(ax, t)
    ax.plot(t, s[f'x{i}'], color=TRUE_C, lw=1.2, label=f'x{i}' + (' = y' if i == 1 else '')
            + ', measured')
    if est is not None:
        ax.plot(t, est, color=EST_C, lw=1.0, ls='--', label=est_label)
        series.append((est, {'color': EST_C, 'lw': 1.0, 'ls': '--'}))
    if other is not None:
        ax.plot(t, other, color=ALT_C, lw=0.8, ls=':', label=other_label)
    if extra is not None:
        y, label = extra
        ax.plot(t, y, color=REF_C, lw=0.9, ls='-.', label=label)
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_ylabel(f'x{i} [-]')
    ax.set_xlabel('t [s]')
    legend(ax, outside=True)
    inset_zoom(ax, t, series, tail_start(t))
    heading(fig, number, what, run.name, run.mode)
    return fig


def output_y(run, number, metrics=None):
    """Figs. 6-8: y = x1 and its estimate."""
    return _state_figure(run, number, 1, 'output y = x1 and its estimate')


def state_x2(run, number, metrics=None):
    """Figs. 9-11: x2, its estimate and the virtual reference x_d2."""
    s = run.record
    extra = (s['xd2'], 'x_d2, virtual reference') if 'xd2' in s else None
    return _state_figure(run, number, 2, 'state x2 and its estimate', extra)
