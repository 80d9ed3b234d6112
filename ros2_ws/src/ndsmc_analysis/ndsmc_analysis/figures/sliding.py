"""Figs. 12-17: the sliding variables s1 and s2.

Figs. 12-14 (s1) and 15-17 (s2): the sliding variables, with the band
abs(s) <= 0.05 that defines the reach time (metrics.md) and the reach time marked.
"""

from __future__ import annotations

from .common import heading, inset_zoom, legend, mark_tail, new_figure, tail_start, TRUE_C

__all__ = ['REACH_BAND', 's1', 's2']

#: Band of metrics.md's reach_time_s1/s2.
REACH_BAND = 0.05


def _s_figure(run, number, name: str, metrics):
    s = run.record
    if name not in s:
        return None
    t = s['t']
    fig, ax = new_figure(1, 1, height=3.8)
    mark_tail(ax, t)
    ax.plot(t, s[name], color=TRUE_C, lw=1.0, label=name)
    ax.axhspan(-REACH_BAND, REACH_BAND, color='#2ca02c', alpha=0.15, lw=0,
               label=f'|{name}| <= {REACH_BAND}')
    reach = (metrics or {}).get(f'reach_time_{name}')
    if reach is not None:
        ax.axvline(reach, color='#2ca02c', lw=1.0, ls='--', label=f'reach time {reach:.2f} s')
    ax.set_ylabel(f'{name} [-]')
    ax.set_xlabel('t [s]')
    legend(ax, outside=True)
    inset_zoom(ax, t, [(s[name], {'color': TRUE_C, 'lw': 0.8})], tail_start(t))
    heading(fig, number, f'sliding variable {name}', run.name, run.mode)
    return fig


def s1(run, number, metrics=None):
    """Figs. 12-14: the first sliding variable, Eq. 31 / 47 / 71."""
    return _s_figure(run, number, 's1', metrics)


def s2(run, number, metrics=None):
    """Figs. 15-17: the second sliding variable, Eq. 36 / 52 / 74."""
    return _s_figure(run, number, 's2', metrics)
