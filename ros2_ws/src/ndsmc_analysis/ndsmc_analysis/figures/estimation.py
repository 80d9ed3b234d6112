"""Extras: estimation errors of the neural observer and of the LTRO.

Extras: estimation errors of the neural observer (x - xhat, and g - ghat where the
true g is recorded) and of the LTRO (dsmc_ltro: x1 - X1hat0, x2 - X2hat0 and the
derivative estimates against the true x1' = x2 + g1, x2' = v + g2, x1'' by differences).
"""

from __future__ import annotations

from .common import ALT_C, EST_C, heading, legend, mark_tail, new_figure, symlog_for_tail, TRUE_C
from .plant import true_derivative

__all__ = ['observer_errors', 'ltro_errors']


def observer_errors(run, number, metrics=None):
    """Extra: x - xhat (and g - ghat) of the neural observer."""
    s = run.record
    if 'x1hat' not in s:
        return None
    t = s['t']
    truth = 'g1' in s and 'g1hat' in s
    fig, axes = new_figure(2 if truth else 1, 1, height=2.8, squeeze=False)
    axes = axes[:, 0]
    ax = axes[0]
    mark_tail(ax, t)
    ax.plot(t, s['x1'] - s['x1hat'], color=TRUE_C, lw=0.9, label='x1 - x1hat')
    ax.plot(t, s['x2'] - s['x2hat'], color=EST_C, lw=0.9, label='x2 - x2hat')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set_ylabel('state error [-]')
    legend(ax, loc='upper right')
    if truth:
        ax = axes[1]
        mark_tail(ax, t)
        ax.plot(t, s['g1'] - s['g1hat'], color=TRUE_C, lw=0.9, label='g1 - g1hat')
        ax.plot(t, s['g2'] - s['g2hat'], color=EST_C, lw=0.9, label='g2 - g2hat')
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_ylabel('uncertainty error [-]')
        legend(ax, loc='upper right')
    axes[-1].set_xlabel('t [s]')
    used = '' if run.mode != 'dsmc_ltro' else ' (not used by the dsmc_ltro controller)'
    heading(fig, None, 'neural observer estimation errors' + used, run.name, run.mode)
    return fig


def ltro_errors(run, number, metrics=None):
    """Extra: LTRO estimation errors (dsmc_ltro only)."""
    s = run.record
    if 'X1hat0' not in s:
        return None
    t = s['t']
    truth = 'g1' in s
    fig, axes = new_figure(2 if truth else 1, 1, height=2.8, squeeze=False)
    axes = axes[:, 0]
    ax = axes[0]
    mark_tail(ax, t)
    ax.plot(t, s['x1'] - s['X1hat0'], color=TRUE_C, lw=0.9, label='x1 - X1hat[0]')
    ax.plot(t, s['x2'] - s['X2hat0'], color=EST_C, lw=0.9, label='x2 - X2hat[0]')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set_ylabel('state error [-]')
    legend(ax, loc='upper right')
    if truth:
        x1d = s['x2'] + s['g1']
        x2d = s['v'] + s['g2']
        x1dd = true_derivative(t, x1d, 1)
        ax = axes[1]
        mark_tail(ax, t)
        ax.plot(t, x1d - s['X1hat1'], color=TRUE_C, lw=0.9, label="x1' - X1hat[1]")
        ax.plot(t, x2d - s['X2hat1'], color=EST_C, lw=0.9, label="x2' - X2hat[1]")
        ax.plot(t, x1dd - s['X1hat2'], color=ALT_C, lw=0.7, alpha=0.8,
                label="x1'' - X1hat[2] (x1'' by differences)")
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_ylabel('derivative error [1/s, 1/s^2]')
        symlog_for_tail(ax, t, [x1d - s['X1hat1'], x2d - s['X2hat1'], x1dd - s['X1hat2']])
        legend(ax, loc='upper right')
    axes[-1].set_xlabel('t [s]')
    heading(fig, None, 'LTRO estimation errors', run.name, run.mode)
    return fig
